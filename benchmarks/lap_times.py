"""The lap-time grid: planners x tracks x friction, 5 laps each (the paper's Table II).

    LMRACE_MAPS=<tracks folder> python benchmarks/lap_times.py --out results/lap_times

Runs the experiment definition (default ``configs/experiments/table2.yaml``) with the core's
grid runner, one run folder per (planner, mu, track) under ``--out``, and prints the mean
lap time of the completed laps of each, with its completion, the lateral acceleration p99
that bought it and the planner's median compute per step, beside the paper's time for the
same planner at the same mu.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, track_folders
from lmrace.core.report.paper import paper_lap_time
from lmrace.core.results import read_run
from lmrace.core.sweep import RunRequest, load_experiment, run_grid


def summary(folders: list[Path]) -> list[str]:
    """One Markdown row per run folder."""
    lines = [
        "| planner | mu | map | lap time (s) | done | a_y p99 (m/s^2) | ms/step | paper (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for folder in folders:
        run = read_run(folder)
        laps = run.laps
        done = laps[laps["status"] == "complete"]
        mu = run.param("planner.mu")
        mean = f"{done['lap_time_s'].mean():.2f}" if len(done) else "-"
        paper = paper_lap_time(run.planner, mu, run.map_name)
        cells = [
            run.planner,
            "-" if mu is None else f"{mu:g}",
            run.map_name,
            mean,
            f"{len(done)}/{len(laps)}",
            f"{np.median(laps['lat_acc_p99_mps2']):.1f}",
            f"{np.median(laps['compute_median_ms']):.2f}",
            "-" if paper is None else f"{paper:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/lap_times"))
    parser.add_argument(
        "--experiment", type=Path, default=ROOT / "configs" / "experiments" / "table2.yaml"
    )
    parser.add_argument("--maps", default=None, help="replace the experiment's tracks")
    parser.add_argument("--laps", type=int, default=None, help="replace its lap count")
    parser.add_argument("--seed", type=int, default=None, help="replace its seed")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    experiment = load_experiment(args.experiment)
    requests: list[RunRequest] = []
    seen = set()
    for r in experiment.requests:
        maps = args.maps.split(",") if args.maps else [r.map]
        for m in maps:
            key = (r.planner, r.overrides, m)
            if key in seen:
                continue
            seen.add(key)
            requests.append(
                RunRequest(
                    planner=r.planner,
                    map=m,
                    laps=args.laps or r.laps,
                    seed=r.seed if args.seed is None else args.seed,
                    overrides=r.overrides,
                    config_file=r.config_file,
                )
            )
    records = run_grid(
        requests, track_folders(), args.out, jobs=args.jobs, command=sys.argv
    )
    print("\n".join(summary([r.folder for r in records])))


if __name__ == "__main__":
    main()
