"""Simulator cost on esp with centreline-pp at 4 m/s (issue: simulator benchmark).

Prints the median/p95 of the simulator's own cost per planner step (scan + dynamics +
collision checks + progress), the wall time of a whole lap, and the time a fresh
``lmrace race`` process needs to reach its first simulated step (warm numba cache).

    LMRACE_MAPS=<tracks folder> python benchmarks/bench_simulator.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import circuit as load_track
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.planners.registry import planner_spec
from lmrace.core.timing import NULL_TIMERS, Timers

MAP = "esp"
ROOT = Path(__file__).resolve().parent.parent


def _circuit():
    return load_track(MAP)


def first_step() -> None:
    """Load the track and race until the first planner step (a 0.05 s time limit)."""
    spec = planner_spec("centreline-pp")
    cfg = resolve_config(spec, None, ["simulator.time_limit=0.05"])
    run_race(_circuit(), spec, cfg, 1)


def main() -> None:
    circuit = _circuit()
    spec = planner_spec("centreline-pp")
    cfg = resolve_config(spec, None, ["planner.speed=4"])
    run_race(circuit, spec, cfg, laps=1)  # warm-up (compilation, caches)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        result = run_race(circuit, spec, cfg, laps=1, timers=NULL_TIMERS)
        walls.append(time.perf_counter() - t0)
    timers = Timers()
    run_race(circuit, spec, cfg, laps=1, timers=timers, sim_timers=timers)
    step = timers.samples_us("sim_step")
    print(f"lap: {result.laps[0].status} {result.laps[0].lap_time:.2f} s simulated")
    print(f"whole lap wall time: min {min(walls):.3f} s, median {np.median(walls):.3f} s")
    print(
        f"simulator cost per planner step: median {np.median(step):.1f} us, "
        f"p95 {np.percentile(step, 95):.1f} us"
    )
    for name in ("scan", "dynamics", "collision", "progress", "planner_total"):
        us = timers.samples_us(name)
        print(f"  {name:14s} median {np.median(us):7.1f} us  ({us.size} calls)")
    code = (
        "import time; t0 = time.perf_counter()\n"
        "from benchmarks.bench_simulator import first_step\n"
        "first_step(); print(time.perf_counter() - t0)"
    )
    starts = [
        float(subprocess.check_output([sys.executable, "-c", code], cwd=ROOT).decode())
        for _ in range(3)
    ]
    print(f"fresh process to first step (warm cache): median {np.median(starts):.2f} s")


if __name__ == "__main__":
    main()
