"""The paper's published numbers, in one place, for every comparison lmrace prints.

Sources: the paper's Table I and Table II; the normalised lap times and computation times
printed in its notebook, and the absolute times derived from them (normalised time times
the per-map mean over the seven planners). Every lap time is keyed by planner *and* the
friction ``mu`` its speed profile assumed (``None`` for planners without one).
"""

from __future__ import annotations

PAPER_MAPS = ("aut", "esp", "gbr")
"""The paper's tracks, in its order."""

TABLE_I = {
    "aut": (11.05, 4.52, 3.44, 21.35),
    "esp": (11.10, 4.76, 2.57, 25.96),
    "gbr": (11.03, 4.77, 2.64, 25.96),
}
"""Table I: map -> (mean, std, min, max) local-map length (m)."""

LAP_TIMES: dict[tuple[str, float | None], dict[str, float]] = {
    ("local-two-stage", 0.6): {"aut": 18.85, "esp": 40.13, "gbr": 35.42},
    ("global-two-stage", 0.7): {"aut": 18.52, "esp": 38.97, "gbr": 33.58},
    ("ftg", None): {"aut": 19.11, "esp": 45.77, "gbr": 39.31},
    ("td3", None): {"aut": 19.13, "esp": 41.95, "gbr": 36.71},
    ("global-mpcc", 0.7): {"aut": 18.68, "esp": 42.28, "gbr": 38.83},
    ("local-mpcc", 0.6): {"aut": 18.80, "esp": 41.54, "gbr": 37.83},
    ("sac", None): {"aut": 21.68, "esp": 52.84, "gbr": 44.64},
}
"""Lap times (s), mean of the completed laps: (planner, mu) -> map -> time. The first four
rows are Table II; the MPCC and SAC rows are derived from the normalised figure (±0.01 s)."""

DERIVED = frozenset({("global-mpcc", 0.7), ("local-mpcc", 0.6), ("sac", None)})
"""Rows of :data:`LAP_TIMES` read from the normalised figure rather than printed."""

COMPUTE_MS: dict[str, tuple[float, float]] = {
    "ftg": (0.0, 0.207),
    "td3": (0.0, 1.818),
    "global-two-stage": (1.120, 0.214),
    "global-mpcc": (1.179, 44.55),
    "local-two-stage": (11.79, 7.45),
    "local-mpcc": (7.67, 132.9),
}
"""Computation per planner step on esp (notebook, cProfile, the author's machine):
planner -> (perception ms, planning ms); perception is the particle filter for the global
planners and the local map for the local ones."""

REAL_TIME_MS = 40.0
"""The planner period at 25 Hz (ms)."""


def paper_lap_time(planner: str, mu: float | None, map_name: str) -> float | None:
    """The paper's lap time of ``planner`` at ``mu`` on ``map_name``, or None."""
    key = (planner, None if mu is None else round(float(mu), 3))
    return LAP_TIMES.get(key, {}).get(map_name.casefold())
