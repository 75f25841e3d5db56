"""Local against global two-stage on every track: lap times, gaps, smoothness, aggressiveness.

    LMRACE_MAPS=<tracks folder> python -m benchmarks.all_tracks [--out results/all_tracks]

Races ``configs/experiments/all_tracks.yaml`` (both planners at mu 0.6 and 0.7 on the 23
tracks, 5 laps each) with the core's grid runner, one run folder per (planner, mu, track)
under ``--out`` (a folder with the same parameters is reused: delete ``--out`` to race
again after a code change), then prints one row per (track, mu), over the laps of every
seed the experiment races:

* the mean lap time of each planner over its completed laps, and the local planner's gap
  to the global one (%, positive = slower);
* completed laps of each;
* the lateral acceleration p99 of each (median over the laps, m/s^2), the measure of how
  hard the lap was driven;
* the local planner's mean steering and speed command change per step, as a ratio to the
  global planner's (1.0 = as smooth; both values where the global's is 0);
* the local planner's compute per step (planner_total, median over the laps, ms).

and a summary: the worst gap, and on how many (track, mu) each target is missed (gap
> 2 %, a_y p99 above the global's, a command change above 1.5x the global's).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.common import ROOT, track_folders
from lmrace.core.results import read_run
from lmrace.core.sweep import RunRequest, load_experiment, run_grid

GAP_TARGET = 2.0
"""Largest lap-time gap of the local planner to the global one (%)."""
SMOOTHNESS_TARGET = 1.5
"""Largest ratio of the local planner's mean command change per step to the global's."""


def lap_summary(folders: Path | list[Path]) -> dict[str, float]:
    """Numbers of one (planner, track, mu) over the laps of every seed's run folder: mean
    completed lap time, completed and raced laps, medians over the laps."""
    runs = [read_run(f) for f in ([folders] if isinstance(folders, Path) else folders)]
    laps = pd.concat([run.laps for run in runs], ignore_index=True)
    done = laps[laps["status"] == "complete"]
    return {
        "time": float(done["lap_time_s"].mean()) if len(done) else float("nan"),
        "done": float(len(done)),
        "laps": float(len(laps)),
        "ay": float(np.median(laps["lat_acc_p99_mps2"])),
        "steer": float(np.median(laps["steer_change_mean_rad"])),
        "speed": float(np.median(laps["speed_change_mean_mps"])),
        "ms": float(np.median(laps["compute_median_ms"])),
    }


def ratio(a: float, b: float) -> str:
    """a / b as text; the two values when b is 0 (a global planner at a constant command)."""
    return f"{a / b:.2f}" if b > 0 else f"{a:.3f} / 0"


def table(records: dict[tuple[str, str, float], dict[str, float]], maps: list[str]) -> list[str]:
    """The Markdown table and its summary lines."""
    lines = [
        "| track | mu | local (s) | global (s) | gap % | done L/G | a_y p99 L/G (m/s^2) "
        "| steer chg L/G | speed chg L/G | local ms/step |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    gaps, unmatched = [], []
    misses = {"gap": 0, "a_y": 0, "steer": 0, "speed": 0, "incomplete": 0}
    for mu in sorted({k[2] for k in records}):
        for m in maps:
            loc = records.get(("local-two-stage", m, mu))
            glo = records.get(("global-two-stage", m, mu))
            if loc is None or glo is None:
                continue
            gap = 100.0 * (loc["time"] / glo["time"] - 1.0)
            steer, speed = ratio(loc["steer"], glo["steer"]), ratio(loc["speed"], glo["speed"])
            if np.isfinite(gap):
                gaps.append((gap, m, mu))
                misses["gap"] += gap > GAP_TARGET
            else:
                unmatched.append(f"{m} mu {mu:g}")
            misses["a_y"] += loc["ay"] > glo["ay"]
            misses["steer"] += loc["steer"] > SMOOTHNESS_TARGET * glo["steer"]
            misses["speed"] += loc["speed"] > SMOOTHNESS_TARGET * glo["speed"]
            misses["incomplete"] += loc["done"] < loc["laps"]
            lines.append(
                f"| {m} | {mu:g} | {loc['time']:.2f} | {glo['time']:.2f} | {gap:+.2f} "
                f"| {loc['done']:.0f}/{glo['done']:.0f} of {loc['laps']:.0f} "
                f"| {loc['ay']:.1f} / {glo['ay']:.1f} | {steer} | {speed} "
                f"| {loc['ms']:.2f} |"
            )
    gaps.sort(reverse=True)
    lines.append("")
    worst = ", ".join(f"{m} mu {mu:g} {g:+.2f} %" for g, m, mu in gaps[:5])
    lines.append(f"worst gaps (local vs global): {worst}")
    if unmatched:
        lines.append(f"no completed global lap to compare with: {', '.join(unmatched)}")
    lines.append(
        f"of {len(gaps) + len(unmatched)} (track, mu): gap > {GAP_TARGET:g} % on "
        f"{misses['gap']}, a_y p99 above "
        f"the global's on {misses['a_y']}, steering change > {SMOOTHNESS_TARGET:g}x on "
        f"{misses['steer']}, speed change > {SMOOTHNESS_TARGET:g}x on {misses['speed']}, "
        f"local laps not all complete on {misses['incomplete']}"
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/all_tracks"))
    parser.add_argument(
        "--experiment", type=Path, default=ROOT / "configs" / "experiments" / "all_tracks.yaml"
    )
    parser.add_argument("--maps", default=None, help="only these tracks (comma-separated)")
    parser.add_argument("--laps", type=int, default=None, help="replace the lap count")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    experiment = load_experiment(args.experiment)
    wanted = args.maps.split(",") if args.maps else None
    requests = [
        RunRequest(
            planner=r.planner,
            map=r.map,
            laps=args.laps or r.laps,
            seed=r.seed,
            overrides=r.overrides,
            config_file=r.config_file,
        )  # fmt: skip
        for r in experiment.requests
        if wanted is None or r.map in wanted
    ]
    done = run_grid(requests, track_folders(), args.out, jobs=args.jobs, command=sys.argv)
    folders: dict[tuple[str, str, float], list[Path]] = {}
    for rec in done:
        if rec.error:
            print(f"{rec.request.planner} {rec.request.map}: {rec.error}", file=sys.stderr)
            continue
        mu = float(read_run(rec.folder).param("planner.mu"))
        folders.setdefault((rec.request.planner, rec.request.map, mu), []).append(rec.folder)
    records = {key: lap_summary(paths) for key, paths in folders.items()}
    maps = list(dict.fromkeys(r.map for r in requests))
    print("\n".join(table(records, maps)))


if __name__ == "__main__":
    main()
