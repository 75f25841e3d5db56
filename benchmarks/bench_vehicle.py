"""Time the vehicle model: one ``Vehicle.step`` call and one replay of reference trace B.

Run: ``python benchmarks/bench_vehicle.py [--reference DIR]``. Prints medians over repeats
(the first call, which compiles or loads the numba cache, is excluded). Without the reference
trace, B's commands are rebuilt from their description in ``ref_open_loop_meta.json``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from lmrace.core.config import VehicleParams
from lmrace.core.vehicle import Vehicle, replay


def trace_b_commands(reference: Path) -> np.ndarray:
    """(200, 2) commands of trace B, from the reference file or its description."""
    path = reference / "ref_open_loop_B_commands.csv"
    if path.is_file():
        data = np.genfromtxt(path, delimiter=",", names=True)
        return np.column_stack([data["steer_cmd"], data["speed_cmd"]])
    rows = []
    for k in range(200):
        t = 0.04 * k
        if t < 1.5:
            rows.append((0.0, 7.0))
        elif t < 5.5:
            rows.append((0.4 * math.sin(2 * math.pi * (t - 1.5) / 1.2), 7.0))
        elif t < 6.5:
            rows.append((0.45, 7.0))
        else:
            rows.append((-0.3, 1.0))
    return np.array(rows)


def bench_step(params: VehicleParams, integrator: str, calls: int, repeats: int) -> float:
    """Median time of one Vehicle.step call (us), over ``repeats`` batches of ``calls``."""
    car = Vehicle(params, 0.01, integrator)
    step = car.step
    batches = []
    for _ in range(repeats):
        car.reset(np.zeros(3))
        start = time.perf_counter_ns()
        for i in range(calls):
            step(0.2 if i % 100 < 50 else -0.2, 5.0)
        batches.append((time.perf_counter_ns() - start) / calls)
    return float(np.median(batches)) / 1e3


def bench_replay(
    commands: np.ndarray, params: VehicleParams, integrator: str, repeats: int
) -> float:
    """Median time of one replay of ``commands`` (us)."""
    replay(commands, np.zeros(3), params, integrator=integrator)
    times = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        replay(commands, np.zeros(3), params, integrator=integrator)
        times.append(time.perf_counter_ns() - start)
    return float(np.median(times)) / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, default=None)
    parser.add_argument("--calls", type=int, default=20000, help="step calls per batch")
    parser.add_argument("--repeats", type=int, default=25)
    args = parser.parse_args()
    if args.reference is None and "LMRACE_REFERENCE" not in os.environ:
        parser.error("--reference or LMRACE_REFERENCE: the paper simulator's reference data")
    params = VehicleParams()
    commands = trace_b_commands(args.reference or Path(os.environ["LMRACE_REFERENCE"]))
    n_steps = len(commands) * 4
    for integrator in ("euler", "rk4"):
        step_us = bench_step(params, integrator, args.calls, args.repeats)
        replay_us = bench_replay(commands, params, integrator, args.repeats * 8)
        print(
            f"{integrator:5s}  Vehicle.step: {step_us:6.3f} us/call   "
            f"replay B ({n_steps} steps): {replay_us:8.1f} us "
            f"({replay_us / n_steps * 1e3:5.0f} ns/step)"
        )


if __name__ == "__main__":
    main()
