"""Best safe settings on physical friction: ``lmrace frontier``.

With the saturating tyres (``vehicle.tyre: saturating``) the road's friction
(``vehicle.mu``) is a physical limit: a planner that drives harder than the road allows
slides off. Every planner has its own aggressiveness knob (:data:`KNOBS`: the friction its
speed profile assumes, the lateral acceleration of FTG's speed rule, a speed scale of a
learned policy). For each road friction, :func:`frontier_requests` sweeps that knob over
tracks x seeds x laps (:mod:`lmrace.core.sweep`) and :func:`best_settings` picks, per
planner and track, the fastest setting that completes *every* lap: the planner's best safe
lap time, with the lateral acceleration it drove at.

:func:`physical_limit` is the reference: a flying lap of the minimum-curvature raceline of
the track, its speed profile planned at the road's friction (tyre limits mu g each way):
the time the track allows a car that plans perfectly on that path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lmrace.core.sweep import RunRequest, sweep_requests, sweep_seeds

SATURATING = ("vehicle.tyre=saturating",)
"""The override every frontier run carries."""


@dataclass(frozen=True)
class Knob:
    """A planner's aggressiveness parameter and the values a frontier tries by default.

    Attributes:
        key: the dotted parameter (``planner.mu``).
        values: the default settings, as ``--set`` right-hand sides, mildest first.
        fixed: overrides every run of the planner's frontier carries (``--set`` form,
            before the user's own): what the planner needs on tyres that saturate, where
            its defaults are tuned for the paper's linear tyres.
        variant: a second parameter swept with every setting, (key, values): the best safe
            setting is the fastest over both, so a planner whose best compromise differs
            from track to track is not held to one (None: none).
    """

    key: str
    values: tuple[str, ...]
    fixed: tuple[str, ...] = ()
    variant: tuple[str, tuple[str, ...]] | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept parameters: the knob, then the variant's."""
        return (self.key,) if self.variant is None else (self.key, self.variant[0])


TWO_STAGE_ON_GRIP = ("planner.steer_cap_share=0.75",)
"""The two-stage planners on saturating tyres: arcs pure pursuit steers tighter than the
path (joining it, correcting an error) are driven at 0.75 of the assumed lateral grip,
measured on the kinematic arc (the car understeers, so it really drives them gentler).
The local planner's speed headroom takes the same grip (``headroom_grip`` None): it
accelerates with what a turn leaves of it."""

LOCAL_ON_GRIP = (*TWO_STAGE_ON_GRIP, "planner.hidden_corner=4.0", "planner.curvature_window=2.0")
"""The local planner on saturating tyres also plans its line as if the corner its map
ends turning into continued for 4 m (:mod:`lmrace.core.localmap_horizon`): a line cut to
the inside of the visible bend makes it brake while turning into a corner it sees late,
and braking there spins the car (``--set planner.hidden_corner=0`` measures the frontier
without it). Its speed profile reads the path's curvature over the raceline's 2 m, not
the 1.5 m that lets it see a hairpin sooner on the linear tyre: the shorter window
follows the curvature's peaks, whose braking points move from scan to scan, and on tyres
that saturate the car turns in while braking and spins (esp, assumed mu 0.8: 4 of 25
laps finished with 1.5 m, 25 of 25 with 2 m)."""

TWO_STAGE_BRAKING = ("planner.ax_max", ("4.0", "5.0"))
"""The two-stage planners' planned braking and acceleration, swept beside mu (m/s^2 at
mu = 1; the default 8.5 spins the car): braking at the grip moves load off the rear axle
(h / L = 0.22), whose share of the cornering force then saturates first, and the car
spins when it turns in while braking. Which of the two is faster depends on the track
and the planner (the local planner replans its braking from a short horizon and often
needs the gentler one), so both are tried and the best safe one kept."""

TWO_STAGE_VALUES = ("0.6", "0.65", "0.7", "0.725", "0.75", "0.775", "0.8", "0.85", "0.9")
"""The two-stage planners' assumed frictions tried by default: their lateral limit is
mu * 8.5 m/s^2, so 0.8 plans for the grip of a road at 0.7 (0.7 g = 6.87 m/s^2) and 0.9
for 11 % more than it has."""

FTG_ON_GRIP = ("planner.fast_speed=3.5",)
"""FTG on saturating tyres: a reactive planner sees a corner late and may steer to full
lock at its top speed: the kinematic arc needs 3.3 g at 5 m/s and 1.6 g at 3.5 m/s; the
slower car slides less far in the few hundredths of a second before the gap is ahead."""


KNOBS: dict[str, Knob] = {
    "local-two-stage": Knob("planner.mu", TWO_STAGE_VALUES, LOCAL_ON_GRIP, TWO_STAGE_BRAKING),
    "global-two-stage": Knob("planner.mu", TWO_STAGE_VALUES, TWO_STAGE_ON_GRIP, TWO_STAGE_BRAKING),
    "local-mpcc": Knob("planner.mu", ("0.4", "0.5", "0.6", "0.7", "0.8", "0.9")),
    "global-mpcc": Knob("planner.mu", ("0.4", "0.5", "0.6", "0.7", "0.8", "0.9")),
    "ftg": Knob("planner.lateral_accel", ("3.0", "3.5", "4.0", "4.5", "5.0", "6.0"), FTG_ON_GRIP),
    "td3": Knob("planner.speed_factor", ("0.6", "0.7", "0.8", "0.9", "1.0")),
    "sac": Knob("planner.speed_factor", ("0.6", "0.7", "0.8", "0.9", "1.0")),
}
"""Each planner's aggressiveness knob."""


def frontier_requests(
    planner: str,
    maps: Sequence[str],
    road_mu: float,
    values: Sequence[str] | None = None,
    seeds: int = 5,
    laps: int = 5,
    base_seed: int = 12345,
    overrides: Sequence[str] = (),
) -> tuple[tuple[str, ...], list[RunRequest]]:
    """The runs of one planner's frontier at one road friction: (swept keys, requests).

    The knob's settings (``values`` or its own), each with every value of its ``variant``.
    Every run carries the saturating tyres, the road friction, the knob's ``fixed``
    overrides and then ``overrides`` (the user's, so they win)."""
    knob = KNOBS[planner]
    grid = [(knob.key, list(values or knob.values))]
    if knob.variant is not None:
        grid.append((knob.variant[0], list(knob.variant[1])))
    road = (*SATURATING, f"vehicle.mu={road_mu!r}", *knob.fixed, *overrides)
    requests = sweep_requests(planner, maps, grid, sweep_seeds(base_seed, seeds), laps, road)
    return knob.keys, requests


def variant_text(row: Mapping[str, object], keys: Sequence[str]) -> str:
    """``key=value`` of every swept key after the knob (``""`` for a plain knob)."""
    return ", ".join(f"{k}={row[k]}" for k in keys[1:])


def best_settings(
    rows: Sequence[Mapping[str, object]], keys: str | Sequence[str]
) -> list[dict[str, object]]:
    """Per (planner, map): the setting of the swept ``keys`` (the knob, then its variant's)
    with the smallest mean lap time among those whose every run completed every lap
    (``rows``: :func:`lmrace.core.sweep.summary_rows`).

    Returns:
        One row per (planner, map): ``setting`` (the knob's value; None when no setting was
        safe), ``variant`` (:func:`variant_text`), its lap time (mean over the seeds' mean
        lap times), lateral acceleration p99, the laps it drove, and ``at_top``: whether
        the setting is the largest (most aggressive) value of the knob tried, so the
        planner's frontier may lie beyond the grid.
    """
    keys = (keys,) if isinstance(keys, str) else tuple(keys)
    best = []
    groups: dict[tuple[str, str], list[Mapping[str, object]]] = {}
    for row in rows:
        groups.setdefault((str(row["planner"]), str(row["map"])), []).append(row)
    for (planner, map_name), group in sorted(groups.items()):
        settings: dict[tuple[str, ...], list[Mapping[str, object]]] = {}
        for row in group:
            settings.setdefault(tuple(str(row[k]) for k in keys), []).append(row)
        safe = []
        for combo, runs in settings.items():
            laps = sum(int(r["laps"]) for r in runs)  # type: ignore[arg-type]
            done = sum(int(r["completed"]) for r in runs)  # type: ignore[arg-type]
            if laps and done == laps and not any(r["error"] for r in runs):
                time = float(np.mean([float(r["lap_time_s"]) for r in runs]))  # type: ignore[arg-type]
                a_y = float(np.median([float(r["lat_acc_p99_mps2"]) for r in runs]))  # type: ignore[arg-type]
                safe.append((time, combo, a_y, laps))
        if safe:
            time, combo, a_y, laps = min(safe)
            top = max(float(c[0]) for c in settings)
            best.append({"planner": planner, "map": map_name, "setting": combo[0],
                         "variant": variant_text(dict(zip(keys, combo, strict=True)), keys),
                         "lap_time_s": time, "lat_acc_p99_mps2": a_y, "laps": laps,
                         "at_top": float(combo[0]) == top})  # fmt: skip
        else:
            best.append({"planner": planner, "map": map_name, "setting": None, "variant": "",
                         "lap_time_s": math.nan, "lat_acc_p99_mps2": math.nan,
                         "laps": 0, "at_top": False})  # fmt: skip
    return best


def physical_limit(track, road_mu: float, vehicle=None, grid=None) -> float:
    """The flying-lap time of the track's minimum-curvature raceline planned at the road's
    friction: tyre limits a_x = a_y = g at mu = 1, scaled by ``road_mu``; the motor's a_max;
    the planners' speed cap (v_max 8 m/s), so it bounds what they can do (s). ``grid``: the
    track's map, whose walls the raceline keeps its margin from, as the global planner's."""
    from lmrace.core.config import VehicleParams
    from lmrace.core.speed import SpeedParams
    from lmrace.core.trajopt import RacelineParams, compute_raceline

    car = vehicle or VehicleParams()
    speed = SpeedParams(mu=road_mu, ax_max=car.g, ay_max=car.g, a_machine=car.a_max)
    return compute_raceline(track, RacelineParams(speed=speed), grid).lap_time_closed
