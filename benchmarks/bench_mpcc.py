"""Time ``global-mpcc`` and ``local-mpcc`` per planner step, lap after lap, on one track.

Each planner races ``--laps`` laps (lap 0 from the start pose, then the run's random starts,
scan noise on) ``--repeats`` times at the paper's friction, with the planner's timers on.
Per run the median and 99th percentile of every section are taken ("perception": the
local map; "planning": the MPCC; "planner_total": the whole ``plan`` call, as
``lmrace profile`` reports it, wall clock), and of the CPU time the process spent in
``plan`` ("planner_cpu": what a step costs, whatever else the machine runs). The table
prints the median over the runs, the ADMM iterations per QP (mean, and the largest), the
fallbacks, the laps completed and the paper's time for the same section (its MPCCs
rebuilt or re-solved an IPOPT NLP every step).

Usage::

    LMRACE_MAPS=<tracks folder> .venv/bin/python -m benchmarks.bench_mpcc [--map esp]
        [--laps 1] [--repeats 3] [--figure mpcc_plan.png]

Targets (this 2-core machine): ``planner_total`` median < 8 ms and p99 < 20 ms for both
planners on esp. The machine is shared: quote medians of repeated runs, and the load
average printed in the header; on a loaded machine the wall-clock tail includes the time
the process waited for a core, which ``planner_cpu`` does not.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import circuit
from lmrace.core.experiment import resolve_config
from lmrace.core.planners.base import build_planner
from lmrace.core.planners.registry import planner_spec
from lmrace.core.report.paper import COMPUTE_MS, REAL_TIME_MS
from lmrace.core.simulator import Simulator, noise_generators, start_positions
from lmrace.core.timing import Timers

PLANNERS = ("global-mpcc", "local-mpcc")
SECTIONS = ("perception", "planning", "planner_total", "planner_cpu")
PAPER_MU = {"global-mpcc": 0.7, "local-mpcc": 0.6}
"""The friction of the paper's runs of each MPCC."""
FIGURE_FRACTION = 0.4
"""Where along lap 0 the ``--figure`` plan is taken (fraction of its steps)."""
NS_PER_MS = 1e6


def one_run(name: str, track: str, laps: int, seed: int, figure: Path | None) -> dict:
    """Race ``name`` and return its per-section (median, p99) in ms and its counters."""
    spec = planner_spec(name)
    cfg = resolve_config(spec, None, [f"planner.mu={PAPER_MU[name]}", f"simulator.seed={seed}"])
    timers = Timers()
    track_circuit = circuit(track)
    sim = Simulator(track_circuit.track, track_circuit.grid, cfg)
    planner = build_planner(
        spec, cfg, track=track_circuit.track, grid=track_circuit.grid, timers=timers
    )
    plan, cpu_ns = planner.plan, []

    def timed_plan(obs):
        start = time.process_time_ns()
        try:
            return plan(obs)
        finally:
            cpu_ns.append(time.process_time_ns() - start)

    planner.plan = timed_plan  # the instance's plan, seen by the race loop
    starts = start_positions(seed, laps, track_circuit.track.length)
    logs = [
        sim.run_lap(planner, float(s0), lap=k, rng=rng, timers=timers, snapshots=figure and k == 0)
        for k, (s0, rng) in enumerate(zip(starts, noise_generators(seed, laps), strict=True))
    ]
    out: dict = {}
    for section in SECTIONS[:-1]:
        us = timers.samples_us(section)
        out[section] = (np.median(us) / 1e3, np.percentile(us, 99) / 1e3) if us.size else None
    cpu = np.asarray(cpu_ns, dtype=float) / NS_PER_MS
    out["planner_cpu"] = (np.median(cpu), np.percentile(cpu, 99))
    out["iterations"] = float(np.mean([log.metrics["qp_iterations_mean"] for log in logs]))
    out["max_iterations"] = max(log.metrics["qp_iterations_max"] for log in logs)
    out["fallbacks"] = sum(log.stats["fallbacks"] for log in logs)
    out["complete"] = sum(log.status == "complete" for log in logs)
    if figure is not None:
        from lmrace.core.report.mpcc import plot_mpcc_plan

        plans = logs[0].snapshots
        plan_k = plans[int(FIGURE_FRACTION * len(plans))]
        grid = track_circuit.grid if spec.needs_map else None
        target = figure.with_name(f"{figure.stem}_{name}{figure.suffix}")
        plot_mpcc_plan(plan_k, target, grid=grid, title=f"{name} on {track}: one plan")
        out["figure"] = target
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="esp")
    parser.add_argument("--laps", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--planner", choices=PLANNERS, action="append")
    parser.add_argument("--figure", type=Path, help="also draw one plan of each planner")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"MPCC step times on {args.map}: {args.laps} lap(s) x {args.repeats} runs, "
          f"load average {load:.1f} on {os.cpu_count()} cores (ms per planner step)\n")  # fmt: skip
    header = ("planner", "section", "median", "p99", "paper", "ADMM it/QP (max)", "fallbacks",
              "laps")  # fmt: skip
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in args.planner or PLANNERS:
        runs = [
            one_run(name, args.map, args.laps, args.seed, args.figure if r == 0 else None)
            for r in range(args.repeats)
        ]
        perception, planning = COMPUTE_MS[name]
        paper = {"perception": perception, "planning": planning}
        for section in SECTIONS:
            values = [r[section] for r in runs if r[section] is not None]
            if not values:
                continue
            ref = paper.get(section)
            cells = [
                name, section,
                f"{np.median([v[0] for v in values]):.2f}",
                f"{np.median([v[1] for v in values]):.2f}",
                f"{ref:.1f}" if ref else "-",
                f"{np.median([r['iterations'] for r in runs]):.0f} "
                f"({max(r['max_iterations'] for r in runs):.0f})",
                str(sum(r["fallbacks"] for r in runs)),
                f"{sum(r['complete'] for r in runs)}/{args.laps * args.repeats}",
            ]  # fmt: skip
            print("| " + " | ".join(cells) + " |")
        for r in runs:
            if "figure" in r:
                print(f"  figure: {r['figure']}", file=sys.stderr)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nload average at the end {load:.1f}; real-time budget at 25 Hz: "
          f"{REAL_TIME_MS:.0f} ms; paper: the author's machine, cProfile (global-mpcc's "
          "perception there is its particle filter; here the true pose)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
