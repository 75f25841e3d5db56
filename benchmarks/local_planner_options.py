"""The local planner's end-speed and start-speed choices, raced on the paper's tracks.

    LMRACE_MAPS=<tracks folder> python benchmarks/local_planner_options.py

Lap 0 of ``local-two-stage`` at mu 0.6 on aut, esp and gbr with each ``end_speed``
(``corner``, lmrace's default; ``free``, the author's v_max at the end of the visible map;
``stop``) and with ``start_speed: measured``; prints lap time, status and the lateral
acceleration p99 each choice drove at.
"""

from __future__ import annotations

import argparse

from benchmarks.common import circuit
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.planners.registry import planner_spec
from lmrace.core.results import lap_metrics

VARIANTS = {
    "end_speed corner (default)": [],
    "end_speed free (author)": ["planner.end_speed=free"],
    "end_speed stop": ["planner.end_speed=stop"],
    "start_speed measured": [
        "planner.start_speed=measured", "planner.preview_const=0.4", "planner.preview_speed=0.1",
    ],
}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", default="aut,esp,gbr")
    parser.add_argument("--mu", type=float, default=0.6)
    args = parser.parse_args()
    spec = planner_spec("local-two-stage")
    maps = args.maps.split(",")
    print(f"local-two-stage, lap 0, mu {args.mu:g}: lap time (s) / status / a_y p99 (m/s^2)")
    print(f"{'variant':30s}" + "".join(f"{m:>24s}" for m in maps))
    for name, sets in VARIANTS.items():
        cells = []
        for m in maps:
            cfg = resolve_config(spec, None, [f"planner.mu={args.mu}", *sets])
            result = run_race(circuit(m), spec, cfg, 1)
            log = result.laps[0]
            a_y = lap_metrics(log.trace, result.period)["lat_acc_p99_mps2"]
            cells.append(f"{log.lap_time:7.2f} {log.status:>8s} {a_y:5.1f}")
        print(f"{name:30s}" + "".join(f"{c:>24s}" for c in cells))


if __name__ == "__main__":
    main()
