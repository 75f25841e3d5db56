"""Planner ``centreline-pp``: pure pursuit on the track centre line at a constant speed.

The reference driver of the paper's local-map study: it follows the true centre line with
the true pose at a low constant speed, so that every scan is taken from a typical position
on the track. Steering is pure pursuit (Coulter 1992):

    l_d = l_c + l_s v                     lookahead distance (m)
    p_la = c(s_car + l_d)                 lookahead point on the centre-line spline
    delta = atan(2 L y_la / |p_la|^2)     with (x_la, y_la) = p_la in the vehicle frame

where s_car is the car's arc length on the centre line (followed in O(1) per step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lmrace.core.config import PlannerConfig
from lmrace.core.control import clip_steer, pure_pursuit_steer
from lmrace.core.planners.base import Action, MapObservation, PlannerContext, PlannerSpec
from lmrace.core.timing import Timers
from lmrace.core.track import ProgressTracker, Track


@dataclass(frozen=True)
class CentrelinePPConfig(PlannerConfig):
    """Parameters of ``centreline-pp``."""

    speed: float = 3.0
    """Constant speed command (m/s)."""
    lookahead_const: float = 1.4
    """Constant part l_c of the lookahead distance (m)."""
    lookahead_speed: float = 0.0
    """Speed gain l_s of the lookahead distance (s)."""
    wheelbase: float = 0.33
    """Wheelbase used by the pure-pursuit geometry (m)."""
    max_steer: float = 0.4
    """Steering command limit (rad)."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "speed": (0.0, 20.0), "lookahead_const": (0.05, 20.0), "lookahead_speed": (0.0, 5.0),
        "wheelbase": (0.05, 5.0), "max_steer": (0.01, 1.5),
    }  # fmt: skip
    """Sensible ranges (checked by the configuration loader)."""

    def __post_init__(self) -> None:
        if self.speed < 0 or self.lookahead_const <= 0 or self.wheelbase <= 0:
            raise ValueError("speed must be >= 0, lookahead_const and wheelbase > 0")


class CentrelinePP:
    """Pure pursuit on the true centre line at ``config.speed``; needs the map and pose."""

    needs_map: ClassVar[bool] = True

    def __init__(self, config: CentrelinePPConfig, track: Track, timers: Timers) -> None:
        self.config = config
        self.track = track
        self.tracker = ProgressTracker(track)
        self.timers = timers
        self._fresh = True

    def reset(self) -> None:
        self._fresh = True

    def plan(self, obs: MapObservation) -> Action:
        with self.timers.section("planning"):
            if self._fresh:
                s, _ = self.track.project(obs.pose[:2])
                self.tracker.reset(s)
                self._fresh = False
            s_car = self.tracker.update(obs.pose[:2])
            cfg = self.config
            lookahead = cfg.lookahead_const + cfg.lookahead_speed * max(obs.speed, 0.0)
            point = self.track.at(s_car + lookahead)
            steer = clip_steer(pure_pursuit_steer(obs.pose, point, cfg.wheelbase), cfg.max_steer)
        return Action(steer=steer, speed=cfg.speed)

    def stats(self) -> dict[str, int]:
        return {}


def _factory(ctx: PlannerContext) -> CentrelinePP:
    return CentrelinePP(ctx.config.planner, ctx.track, ctx.timers)  # type: ignore[arg-type]


SPEC = PlannerSpec(
    name="centreline-pp",
    planner_cls=CentrelinePP,
    config_cls=CentrelinePPConfig,
    factory=_factory,
    summary="Pure pursuit on the true centre line at constant speed (reference driver)",
)
