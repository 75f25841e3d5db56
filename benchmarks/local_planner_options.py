"""The local planner's options, each switched off or changed alone, raced on a few tracks.

    LMRACE_MAPS=<tracks folder> python -m benchmarks.local_planner_options [--maps aut,esp,gbr]

Lap 0 of ``local-two-stage`` at mu 0.6 (``--mu``) with lmrace's defaults, then with one
option changed at a time (the end-speed condition, the start anchor, the consistency
term, the map memory, the hidden corner, the corridor's scan clearance, the planner's
local-map thresholds, the speed-command filter and headroom, the steering cap, the QP's
repairs, the lookahead, the curvature the profile brakes for) and with every author
switch of ``configs/author.yaml``. Prints, per track: lap time (s), status, lateral
acceleration p99 (m/s^2), and the mean steering (mrad) and speed (m/s) command change per
step: what each choice buys and what it costs.
"""

from __future__ import annotations

import argparse

from benchmarks.common import ROOT, circuit
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.planners.registry import planner_spec
from lmrace.core.results import lap_metrics

VARIANTS = {
    "defaults": [],
    "end_speed free (author)": ["planner.end_speed=free"],
    "end_speed stop": ["planner.end_speed=stop"],
    "start_anchor car_position": ["planner.start_anchor=car_position"],
    "consistency_weight 0": ["planner.consistency_weight=0"],
    "map_memory off": ["planner.map_memory=false"],
    "hidden_corner 0 (author)": ["planner.hidden_corner=0"],
    "hidden_corner 4 m": ["planner.hidden_corner=4"],
    "clearance_reach 0 (author)": ["planner.clearance_reach=0"],
    "w_max 2.5, nominal width": [
        "planner.localmap.w_max=2.5", "planner.localmap.width_source=nominal",
    ],
    "speed_filter 0": ["planner.speed_filter=0"],
    "speed_filter on rises too": ["planner.speed_filter_rise=null"],
    "speed_headroom 0": ["planner.speed_headroom=0"],
    "headroom_grip 0 (full power)": ["planner.headroom_grip=0"],
    "steering cap on clipped": ["planner.steer_cap_unclipped=false"],
    "steering cap 9.5 at any mu": ["planner.steer_cap_share=null"],
    "qp_retries 0": ["planner.qp_retries=0"],
    "lookahead 0.3 + 0.2 v (author)": [
        "planner.lookahead_const=0.3", "planner.lookahead_speed=0.2",
    ],
    "profile_curvature spline": ["planner.profile_curvature=spline"],
    "curvature_window 2 m (the raceline's)": ["planner.curvature_window=2.0"],
    "width_memory off": ["planner.width_memory=false"],
    "qp_solver osqp": ["planner.qp_solver=osqp"],
}  # fmt: skip
AUTHOR = "configs/author.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", default="aut,esp,gbr")
    parser.add_argument("--mu", type=float, default=0.6)
    args = parser.parse_args()
    spec = planner_spec("local-two-stage")
    maps = args.maps.split(",")
    print(
        f"local-two-stage, lap 0, mu {args.mu:g}: lap time (s) status / a_y p99 (m/s^2) / "
        "steer change (mrad) / speed change (m/s) per step"
    )
    print(f"{'variant':32s}" + "".join(f"{m:>36s}" for m in maps))
    variants = {**{k: (None, v) for k, v in VARIANTS.items()}, AUTHOR: (ROOT / AUTHOR, [])}
    for name, (config_file, sets) in variants.items():
        cells = []
        for m in maps:
            cfg = resolve_config(spec, config_file, [f"planner.mu={args.mu}", *sets])
            result = run_race(circuit(m), spec, cfg, 1)
            log = result.laps[0]
            met = lap_metrics(log.trace, result.period)
            cells.append(
                f"{log.lap_time:6.2f} {log.status:>8s} {met['lat_acc_p99_mps2']:5.1f} "
                f"{1e3 * met['steer_change_mean_rad']:5.1f} {met['speed_change_mean_mps']:5.3f}"
            )
        print(f"{name:32s}" + "".join(f"{c:>36s}" for c in cells))


if __name__ == "__main__":
    main()
