"""Cost of the end-to-end agents: a policy step (target < 0.2 ms; paper ~1.2 ms), an
environment step, and training throughput.

Run: ``LMRACE_MAPS=<tracks> .venv/bin/python -m benchmarks.bench_rl [--model P] [--train-steps N]``.

* **policy step**: ``plan()`` of the ``td3`` planner (observation + network + action
  mapping) on scans taken along gbr's centre line at 5 m/s, timed with ``perf_counter_ns``
  around each decision: the call that asks the network and the ``repeat - 1`` calls that
  hold its command (``env.action.repeat``), as the simulator sees them; also the network alone
  (:meth:`LoadedPolicy.act`) and SB3's public ``model.predict`` for comparison. Without
  ``--model`` an untrained TD3 policy is used (same network, same cost).
* **env step**: ``RaceEnv.step`` on gbr with the TAL expert (simulator + expert + reward +
  observation) under random actions, episodes restarted as they end.
* **training**: wall time per environment step of ``train`` (TD3, TAL, gbr), incl. the SB3
  updates; x 60,000 gives the ``lmrace train`` estimate.

* **laps** (``--laps N``, with ``--model``): the policy races N laps on each of the paper's
  tracks as ``lmrace race -p ALGO -m M -n N --set planner.model=P`` does (default seed),
  beside the paper's TD3 time, with the 99th-percentile lateral acceleration and the mean
  steering change per planner period, the same for the TAL expert (``global-two-stage``):
  how hard and how smoothly the agent drives compared with the expert it learned from.

The load average is printed: the machine is shared, so compare medians of repeated runs.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import circuit as load_track
from lmrace.core.config import RunConfig
from lmrace.core.lidar import ScanSimulator
from lmrace.core.planners.base import ScanObservation
from lmrace.core.planners.learned import LearnedPlanner
from lmrace.core.report.paper import COMPUTE_MS
from lmrace.core.rl.policy import load_policy

MAP = "gbr"
SCAN_SPEED = 5.0
"""Speed of the observations along the centre line (m/s)."""
PAPER_POLICY_MS = 1.2
"""The paper's end-to-end computation per step (ms; its notebook measured 1.818)."""
TARGET_MS = 0.2


def _stats(ns: np.ndarray) -> str:
    us = ns / 1e3
    return f"median {np.median(us):7.1f} us  p95 {np.percentile(us, 95):7.1f}  " \
        f"p99 {np.percentile(us, 99):7.1f}"  # fmt: skip


def _timed(fn, items, calls: int) -> np.ndarray:
    for x in items[:100]:  # warm-up
        fn(x)
    ns = np.empty(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(calls):
        x = items[i % len(items)]
        t0 = clock()
        fn(x)
        ns[i] = clock() - t0
    return ns


def untrained_policy(folder: Path) -> Path:
    """A 1-step TD3 run's policy (no update yet) written into ``folder``."""
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
    from lmrace.core.rl.train import POLICY_FILE, load_settings, train, write_training

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    settings = load_settings("td3", 1, 0, overrides=["env.reward.kind=progress", "select.every=0"])
    write_training(train(circuit, settings), folder, figures=False)
    return folder / POLICY_FILE


def bench_policy(model: Path, calls: int) -> None:
    import torch

    torch.set_num_threads(1)
    circuit = load_track(MAP)
    config = RunConfig()
    scanner = ScanSimulator(circuit.grid, config.lidar)
    rng = np.random.default_rng(0)
    s = np.arange(0.0, circuit.track.length, SCAN_SPEED * 0.04)
    observations = []
    for si in s:
        scan = scanner.scan(circuit.track.pose_at(float(si)), rng)
        scan.flags.writeable = False
        observations.append(ScanObservation(scan=scan, speed=SCAN_SPEED))
    policy = load_policy(model)
    planner = LearnedPlanner(policy, config.lidar.num_beams)
    planner.reset()
    repeat = policy.action.repeat  # one decision, then repeat - 1 held periods
    cycles = [observations[i : i + repeat] for i in range(0, len(observations) - repeat, repeat)]
    plan_ns = _timed(lambda cycle: [planner.plan(o) for o in cycle], cycles, calls)
    x = [planner._observe(o.scan, o.speed) for o in observations]
    act_ns = _timed(policy.act, x, calls)
    sb3 = policy._policy
    predict_ns = _timed(lambda o: sb3.predict(o, deterministic=True), x, calls // 4)
    print(f"policy step on {MAP} ({calls} calls, {policy.algo}, torch threads 1)")
    print(f"  planner plan() x {repeat}    {_stats(plan_ns)}  (one decision + held periods)")
    print(f"  network act()         {_stats(act_ns)}")
    print(f"  SB3 model.predict     {_stats(predict_ns)}")
    median_ms = float(np.median(plan_ns)) / 1e6
    verdict = "OK" if median_ms < TARGET_MS else "SLOWER THAN TARGET"
    print(
        f"  decision median {median_ms:.3f} ms; target < {TARGET_MS} ms, paper ~{PAPER_POLICY_MS}"
        f" ms (notebook {COMPUTE_MS['td3'][1]} ms): {verdict}"
    )


def bench_env(steps: int) -> None:
    from lmrace.core.rl.env import RaceEnv

    env = RaceEnv(load_track(MAP))
    rng = np.random.default_rng(1)
    env.reset(seed=1)
    actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
    actions[:, 0] *= 0.3
    ns = np.empty(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(steps):
        t0 = clock()
        _, _, terminated, truncated, _ = env.step(actions[i])
        ns[i] = clock() - t0
        if terminated or truncated:
            env.reset()
    print(f"env step on {MAP}, TAL reward ({steps} steps): {_stats(ns)}")


def bench_training(steps: int) -> None:
    from lmrace.core.rl.train import load_settings, train

    circuit = load_track(MAP)
    result = train(circuit, load_settings("td3", steps, 1))
    per_step = result.wall_s / steps
    print(
        f"training td3 on {MAP}: {steps} steps in {result.wall_s:.1f} s = "
        f"{per_step * 1e3:.2f} ms/step -> 60,000 steps ~ {per_step * 60_000 / 60:.1f} min"
    )


def _race_row(spec_name: str, map_name: str, laps: int, overrides: list[str]) -> str:
    """Completed laps, mean lap time, median lat-acc p99 and steering change of one race."""
    from lmrace.core.experiment import resolve_config, run_race
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.results import lap_metrics

    spec = planner_spec(spec_name)
    config = resolve_config(spec, None, overrides)
    race = run_race(load_track(map_name), spec, config, laps=laps)
    metrics = [lap_metrics(lap.trace, race.period) for lap in race.laps]
    done = [lap.lap_time for lap in race.laps if lap.status == "complete"]
    time = f"{np.mean(done):6.2f} s" if done else "     - "
    a_y = np.median([m["lat_acc_p99_mps2"] for m in metrics])
    steer = np.median([m["steer_change_mean_rad"] for m in metrics])
    return f"{len(done)}/{laps}  {time}  a_y p99 {a_y:5.1f} m/s^2  |d steer| {steer:.3f} rad"


def bench_laps(model: Path, laps: int) -> None:
    from lmrace.core.report.paper import PAPER_MAPS, paper_lap_time

    policy = load_policy(model)
    print(f"{policy.algo} {model} ({laps} laps per track, decisions every "
          f"{policy.action.repeat} planner periods)")  # fmt: skip
    for name in PAPER_MAPS:
        paper = paper_lap_time("td3", None, name)
        agent = _race_row(policy.algo, name, laps, [f"planner.model={model}"])
        expert = _race_row("global-two-stage", name, laps, [])
        print(f"  {name}  agent  {agent}  (paper TD3 {paper:.2f} s)")
        print(f"  {name}  expert {expert}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="policy.zip to time (default: untrained TD3)")
    ap.add_argument("--calls", type=int, default=5000, help="timed plan() calls")
    ap.add_argument("--env-steps", type=int, default=3000)
    ap.add_argument("--train-steps", type=int, default=0, help="0: skip the training bench")
    ap.add_argument("--laps", type=int, default=0, help="race --model N laps per paper track")
    args = ap.parse_args()
    if args.laps and not args.model:
        ap.error("--laps races a trained policy: give it with --model")
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        model = args.model or untrained_policy(Path(tmp))
        bench_policy(model, args.calls)
    bench_env(args.env_steps)
    if args.train_steps:
        bench_training(args.train_steps)
    if args.laps:
        bench_laps(args.model, args.laps)
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
