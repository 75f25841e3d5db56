"""The particle filter of the map-based planners: compute per step, motion model, recovery,
and the races it localises.

Usage::

    LMRACE_MAPS=<tracks folder> python benchmarks/bench_localisation.py \\
        [--parts step,motion,search,race] [--track esp] [--laps 5]

* ``step``: ``global-two-stage`` with ``localisation: pf`` races one lap on ``--track``
  for each measurement model (field, beam) and particle count (100, 1000); every filter
  step is timed by the planner's ``localisation`` timer (median, p95, p99 in ms), beside
  its position error over the lap.
* ``motion``: the motion model's error per planner period against the true motion of a
  true-pose lap (along and across the heading, heading), with the yaw rate from the
  commanded steering (the paper author's) and from the IMU.
* ``search``: the global search (the filter's recovery) from a standing car at poses
  spread along each track: how often the most likely pose it returns is the true one
  (within 0.2 m) and how long one search takes.
* ``race``: the paper's global two-stage experiment, ``--laps`` laps on aut, esp and gbr
  at mu 0.6 and 0.7, with the true pose and with the filter: completion, mean lap time,
  its difference, the lateral acceleration p99, the position error (mean, p99, max over
  the laps) and the re-initialisations.

The machine is shared: repeat and quote medians; timings of a loaded machine are longer.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import circuit
from lmrace.core.config import LidarConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.global_search import GlobalSearch
from lmrace.core.lidar import ScanSimulator
from lmrace.core.localisation import ParticleFilterConfig, beam_selection, bicycle_motion
from lmrace.core.particles import wrap_angle
from lmrace.core.planners.registry import planner_spec
from lmrace.core.simulator import T_STEER_CMD, T_V, T_X, T_Y, T_YAW, T_YAW_RATE
from lmrace.core.timing import Timers

PLANNER = "global-two-stage"
TRACKS = ("aut", "esp", "gbr")
FRICTIONS = (0.6, 0.7)
US_PER_MS = 1e3
SEARCH_POSES = 8
"""Standing-car poses per track of the search benchmark."""
SEARCH_REPEATS = 3
"""Searches (scan noise and search seeds) per pose."""
FOUND_DISTANCE = 0.2
"""A search finds the car when its most likely pose is this close (m)."""


def _race(track: str, laps: int, overrides: list[str], timers: Timers | None = None):
    spec = planner_spec(PLANNER)
    cfg = resolve_config(spec, None, overrides)
    return run_race(circuit(track), spec, cfg, laps, timers=timers)


def bench_step(track: str) -> None:
    print(f"\n## filter step: {PLANNER} with localisation=pf, one lap on {track}")
    print("| model | particles | median ms | p95 ms | p99 ms | err mean m | err max m |")
    print("|---|---|---|---|---|---|---|")
    for model in ("field", "beam"):
        for particles in (100, 1000):
            sets = [
                "planner.localisation=pf",
                f"planner.pf.model={model}",
                f"planner.pf.particles={particles}",
            ]
            result = _race(track, 1, sets)
            lap = result.laps[0]
            ms = lap.timings["localisation"] / US_PER_MS
            err = lap.metrics
            print(
                f"| {model} | {particles} | {np.median(ms):.3f} | {np.percentile(ms, 95):.3f} "
                f"| {np.percentile(ms, 99):.3f} | {err['pf_err_mean_m']:.4f} "
                f"| {err['pf_err_max_m']:.3f} |"
            )


def bench_motion() -> None:
    cfg = ParticleFilterConfig()
    print("\n## motion model error per planner period (true-pose lap, mu 0.7)")
    print("| track | yaw rate | rms along m | rms across m | rms heading rad | max heading rad |")
    print("|---|---|---|---|---|---|")
    for track in TRACKS:
        trace = _race(track, 1, ["planner.mu=0.7"]).laps[0].trace
        poses = trace[:, [T_X, T_Y, T_YAW]]
        speed = 0.5 * (trace[:-1, T_V] + trace[1:, T_V])
        rates = {
            "steering": speed * np.tan(trace[:-1, T_STEER_CMD]) / cfg.wheelbase,
            "imu": 0.5 * (trace[:-1, T_YAW_RATE] + trace[1:, T_YAW_RATE]),
        }
        sim = resolve_config(planner_spec(PLANNER)).simulator
        period = sim.dt * sim.substeps
        for name, omega in rates.items():
            err = np.array(
                [
                    bicycle_motion(poses[k : k + 1], speed[k], omega[k], period)[0] - poses[k + 1]
                    for k in range(len(speed))
                ]
            )
            yaw = poses[1:, 2]
            along = err[:, 0] * np.cos(yaw) + err[:, 1] * np.sin(yaw)
            across = -err[:, 0] * np.sin(yaw) + err[:, 1] * np.cos(yaw)
            heading = wrap_angle(err[:, 2])
            rms = [float(np.sqrt(np.mean(np.square(e)))) for e in (along, across, heading)]
            print(
                f"| {track} | {name} | {rms[0]:.4f} | {rms[1]:.4f} | {rms[2]:.4f} "
                f"| {np.abs(heading).max():.3f} |"
            )


def bench_search() -> None:
    lidar = LidarConfig()
    cfg = ParticleFilterConfig()
    print("\n## global search from a standing car (the filter's recovery)")
    print("| track | found | median ms | max ms |")
    print("|---|---|---|---|")
    for track in TRACKS:
        c = circuit(track)
        scanner = ScanSimulator(c.grid, lidar)
        beams, _ = beam_selection(lidar, cfg.beams)
        search = GlobalSearch.for_map(
            c.grid, lidar, beams, cfg.likelihood(lidar.max_range), cfg.reinit_clearance,
            cfg.reinit_density,
        )  # fmt: skip
        found, times = 0, []
        for i, s in enumerate(np.linspace(0.0, c.track.length, SEARCH_POSES, endpoint=False)):
            true = c.track.pose_at(float(s))
            for r in range(SEARCH_REPEATS):
                seed = SEARCH_REPEATS * i + r
                scan = scanner.scan(true, np.random.default_rng(seed))
                t0 = time.perf_counter()
                poses = search.search(scan, np.random.default_rng(seed), cfg.particles)
                times.append(time.perf_counter() - t0)
                loglik = search.rounds[-1].score(poses, scan)[0]
                best = poses[int(np.argmax(loglik))]
                found += bool(np.hypot(*(best[:2] - true[:2])) < FOUND_DISTANCE)
        ms = np.array(times) * US_PER_MS
        print(f"| {track} | {found}/{len(ms)} | {np.median(ms):.0f} | {ms.max():.0f} |")


def bench_race(laps: int) -> None:
    print(f"\n## {PLANNER}, {laps} laps, true pose vs particle filter (default parameters)")
    print(
        "| map | mu | true: done, lap s | pf: done, lap s | diff | a_y p99 true/pf "
        "| err mean m | err p99 m | err max m | reinits | pf ms median |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for track in TRACKS:
        for mu in FRICTIONS:
            true = _race(track, laps, [f"planner.mu={mu}"]).lap_rows()
            pf = _race(track, laps, [f"planner.mu={mu}", "planner.localisation=pf"]).lap_rows()
            t_done = [r["lap_time_s"] for r in true if r["status"] == "complete"]
            p_done = [r["lap_time_s"] for r in pf if r["status"] == "complete"]
            t_mean = float(np.mean(t_done)) if t_done else float("nan")
            p_mean = float(np.mean(p_done)) if p_done else float("nan")
            ay_t = np.mean([r["lat_acc_p99_mps2"] for r in true])
            ay_p = np.mean([r["lat_acc_p99_mps2"] for r in pf])
            print(
                f"| {track} | {mu} | {len(t_done)}/{laps}, {t_mean:.3f} "
                f"| {len(p_done)}/{laps}, {p_mean:.3f} | {100 * (p_mean / t_mean - 1):+.2f} % "
                f"| {ay_t:.1f}/{ay_p:.1f} "
                f"| {np.mean([r['pf_err_mean_m'] for r in pf]):.4f} "
                f"| {max(r['pf_err_p99_m'] for r in pf):.3f} "
                f"| {max(r['pf_err_max_m'] for r in pf):.3f} "
                f"| {sum(r['pf_reinits'] for r in pf)} "
                f"| {np.median([r['localisation_median_ms'] for r in pf]):.3f} |",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", default="step,motion,search,race")
    parser.add_argument("--track", default="esp", help="track of the step timing")
    parser.add_argument("--laps", type=int, default=5, help="laps per race of the race part")
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    if "step" in parts:
        bench_step(args.track)
    if "motion" in parts:
        bench_motion()
    if "search" in parts:
        bench_search()
    if "race" in parts:
        bench_race(args.laps)


if __name__ == "__main__":
    main()
