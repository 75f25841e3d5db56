"""Simulator cost on esp with centreline-pp at 4 m/s, and the batch API's gain.

Prints:

* the simulator's own cost per planner step (median, p95: "sim_step", with its "physics"
  and "scan" parts) and the planner's, from one timed lap;
* the wall time of a whole 60 s lap (``run_race``, one lap, timing off), min and median,
  and its CPU time (which a shared machine inflates less);
* the time of one step of 8 cars with one :class:`BatchSimulator` (1 and 2 worker threads)
  against 8 :class:`Simulator` objects, the cars driven by centreline-pp from 8 starts for
  400 steps (only the stepping is timed; the mean step of each repeat, since the batch
  draws its noise every 32nd step), and the ratio;
* the time a fresh ``lmrace race`` process needs to reach its first simulated step (warm
  numba cache).

The machine may be shared: every figure is a median over repeats, the batch ratio is taken
pair by pair (separate, batch, separate, batch, ...).

    LMRACE_MAPS=<tracks folder> python benchmarks/bench_simulator.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from benchmarks.common import circuit as load_track  # noqa: E402
from lmrace.core.batch import BatchSimulator  # noqa: E402
from lmrace.core.experiment import resolve_config, run_race  # noqa: E402
from lmrace.core.planners.base import Action, MapObservation, build_planner  # noqa: E402
from lmrace.core.planners.registry import planner_spec  # noqa: E402
from lmrace.core.simulator import Simulator  # noqa: E402
from lmrace.core.timing import NULL_TIMERS, Timers  # noqa: E402

MAP = "esp"
PLANNER = "centreline-pp"
SPEED = "planner.speed=4"
CARS = 8
BATCH_STEPS = 400
P95 = 95


def first_step() -> None:
    """Load the track and race until the first planner step (a 0.05 s time limit)."""
    spec = planner_spec(PLANNER)
    cfg = resolve_config(spec, None, ["simulator.time_limit=0.05"])
    run_race(load_track(MAP), spec, cfg, 1)


def lap_costs(circuit, spec, cfg, repeats: int) -> None:
    """Per-step costs of one timed lap, then whole-lap wall times with timing off."""
    run_race(circuit, spec, cfg, laps=1)  # warm-up (compilation, caches)
    timers = Timers()
    result = run_race(circuit, spec, cfg, laps=1, timers=timers, sim_timers=timers)
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run_race(circuit, spec, cfg, laps=1, timers=NULL_TIMERS)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    lap = result.laps[0]
    step = timers.samples_us("sim_step")
    print(f"lap: {lap.status} {lap.lap_time:.2f} s simulated, {lap.steps} planner steps")
    print(
        f"simulator cost per planner step: median {np.median(step):.1f} us, "
        f"p95 {np.percentile(step, P95):.1f} us"
    )
    for name in ("physics", "scan", "planner_total"):
        us = timers.samples_us(name)
        print(f"  {name:14s} median {np.median(us):7.1f} us  ({us.size} calls)")
    print(f"whole lap wall time: min {min(walls):.3f} s, median {np.median(walls):.3f} s")
    print(
        f"whole lap CPU time (this process, less sensitive to a loaded machine): "
        f"min {min(cpus):.3f} s, median {np.median(cpus):.3f} s"
    )


def _drivers(circuit, spec, cfg):
    return [build_planner(spec, cfg, track=circuit.track, grid=circuit.grid) for _ in range(CARS)]


def _plan(driver, obs, pose) -> tuple[float, float]:
    seen = MapObservation(obs.scan, obs.speed, obs.yaw_rate, obs.steer_cmd, obs.speed_cmd,
                          pose=pose)  # fmt: skip
    action = driver.plan(seen)
    return action.steer, action.speed


def separate_seconds(circuit, cfg, drivers, starts) -> np.ndarray:
    """(BATCH_STEPS,) time of each step of CARS Simulators (s; planning not counted)."""
    sims = [Simulator(circuit.track, circuit.grid, cfg) for _ in range(CARS)]
    obs = [
        sim.reset(s, np.random.default_rng(i))
        for i, (sim, s) in enumerate(zip(sims, starts, strict=True))
    ]
    for d in drivers:
        d.reset()
    spent = np.empty(BATCH_STEPS)
    for k in range(BATCH_STEPS):
        actions = [_plan(d, o, sim.pose) for d, o, sim in zip(drivers, obs, sims, strict=True)]
        t0 = time.perf_counter()
        steps = [sim.step(Action(*a)) for sim, a in zip(sims, actions, strict=True)]
        spent[k] = time.perf_counter() - t0
        obs = [st.obs for st in steps]
    return spent


def batch_seconds(batch, circuit, drivers, starts) -> np.ndarray:
    """(BATCH_STEPS,) time of each step of one BatchSimulator of CARS cars (s)."""
    obs = batch.reset(starts, [np.random.default_rng(i) for i in range(CARS)])
    poses = np.array([circuit.track.pose_at(s) for s in starts])
    for d in drivers:
        d.reset()
    spent = np.empty(BATCH_STEPS)
    for k in range(BATCH_STEPS):
        actions = np.array([_plan(d, obs.car(i), poses[i]) for i, d in enumerate(drivers)])
        t0 = time.perf_counter()
        step = batch.step(actions)
        spent[k] = time.perf_counter() - t0
        obs, poses = step.obs, step.pose
    return spent


def batch_gain(circuit, spec, cfg, repeats: int) -> None:
    """Separate simulators against the batch, pair by pair."""
    drivers = _drivers(circuit, spec, cfg)
    starts = np.linspace(0.0, circuit.track.length, CARS, endpoint=False)
    batches = {w: BatchSimulator(circuit.track, circuit.grid, cfg, CARS, workers=w) for w in (1, 2)}
    separate_seconds(circuit, cfg, drivers, starts)  # warm-up
    for b in batches.values():
        batch_seconds(b, circuit, drivers, starts)
    times: dict[object, list[float]] = {"separate": [], **{w: [] for w in batches}}
    for _ in range(repeats):  # each figure: the mean step of a repeat, noise blocks included
        times["separate"].append(float(np.mean(separate_seconds(circuit, cfg, drivers, starts))))
        for w, b in batches.items():
            times[w].append(float(np.mean(batch_seconds(b, circuit, drivers, starts))))
    sep = np.array(times["separate"])
    print(f"{CARS} cars x {BATCH_STEPS} steps, mean step of all cars (planning not timed):")
    print(f"  {CARS} Simulators                 {np.median(sep) * 1e6:7.1f} us")
    for w in batches:
        t = np.array(times[w])
        print(
            f"  BatchSimulator, {w} thread{'s' if w > 1 else ' '}  {np.median(t) * 1e6:7.1f} us, "
            f"{np.median(sep / t):.2f}x faster (pairwise median over repeats)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    circuit = load_track(MAP)
    spec = planner_spec(PLANNER)
    cfg = resolve_config(spec, None, [SPEED])
    lap_costs(circuit, spec, cfg, args.repeats)
    batch_gain(circuit, spec, cfg, args.repeats)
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
