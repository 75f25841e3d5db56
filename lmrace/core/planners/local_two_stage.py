r"""Planner ``local-two-stage``: the paper's headline method, racing from the LiDAR alone.

Every planner step (25 Hz), with only the scan and the measured speed v_0:

1. **Local map** (perception). Algorithm 1 (:func:`lmrace.core.localmap.extract`) turns the
   scan into a centre line c_j with widths [w_r, w_l], in the vehicle frame (x forward).
2. **Minimum-curvature path.** The car is prepended to the centre line as node 0
   (:func:`anchor_reference`, nodes behind it dropped) and the open minimum-curvature QP
   (:class:`MinCurvSolver`, the cached OSQP fast path) is solved with the start pinned to
   the car, (0, 0), along its heading 0; the corridor is the local widths minus
   ``path_exclusion`` / 2 on each side and |κ| ≤ ``kappa_bound``.
3. **Speed profile.** Forward-backward (:func:`speed_profile`) on the path's numerical
   curvature with friction ``mu``, starting at the measured speed, v(0) ≤ v_0, and ending
   at the **end speed** of the visible map (below).
4. **Pure pursuit** on the path from the car, lookahead l_d = l_c + l_s v_0; the speed
   command is the profile a preview distance l_p + t_p v_0 ahead of the car (the
   simulator's speed controller lags by 1/k_p ≈ 0.2 s, so a command read at the car arrives
   late, and at a standstill the profile at the car is the measured 0 m/s).

End speed of the visible map (``end_speed``)
--------------------------------------------
The track beyond the end of the local map is unknown. The author assumed it could be
driven at v_max (8 m/s): unsafe, a hairpin may start right there. Requiring a stop at the
end (v_end = 0) is safe but slow, since the map is only ~10 m long. lmrace's default,
``corner``, is the weakest condition that still keeps the car able to take *whatever may
come after it*: the hidden track cannot bend more sharply than the path is allowed to
(|κ| ≤ ``end_kappa``, by default the QP's own bound), and a curve of curvature κ can be
entered at v = √(μ a_y / κ). So the car must arrive at the end of the visible map no
faster than

    v_end = min(v_max, √(μ a_y,max / end_kappa)),                 (end-speed condition)

and, because it replans 25 times a second while the horizon moves forward, it only ever
brakes for corners it can see, or for the possibility of one just beyond what it sees.
The alternatives are configurable (``free``: v_max, the author's, which assumes a
straight beyond every horizon; ``stop``: 0). ``benchmarks/local_planner_options.py``
races each choice and prints its lap times.

Curvature for the speed profile
-------------------------------
The profile reads the path's curvature from chords over ``curvature_window`` (3 m; the
global planner's raceline uses 2 m on its 0.2 m spacing): a wider window smooths the
curvature noise of a path planned on a fresh, noisy local map, so the profile does not
brake for kinks that pure pursuit with its lookahead never drives. ``laps.csv`` records the
lateral acceleration each lap really reached, so the comparison with the global planner
shows the aggressiveness as well as the lap time.

Failures
--------
A failed QP (infeasible, too narrow, crossed normals, solver failure) is counted
(``qp_failures``) and the step falls back, in this order, to (a) the previous path and
speed profile moved into the new vehicle frame by dead reckoning (kinematic bicycle with
the last command and the measured speed over one planner period), if at least
``min_fallback_length`` of it remains ahead of the car; (b) the local centre line with its
own speed profile; (c) a straight stop command when the map is empty. Each fallback is
counted per lap (``fallback_previous``, ``fallback_centreline``, ``fallback_stop``; their
sum is ``fallbacks``), so none is hidden.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar, Literal

import numpy as np

from lmrace.core.config import PlannerConfig
from lmrace.core.control import nearest_point, pursuit_steer, steer_speed_cap
from lmrace.core.localmap import LocalMap, LocalMapParams, extract
from lmrace.core.mincurv import MinCurvParams, MinCurvSolver, TrajoptError, anchor_reference
from lmrace.core.planners.base import Action, PlannerContext, PlannerSpec, ScanObservation
from lmrace.core.speed import SpeedLimits, speed_profile
from lmrace.core.timing import Timers
from lmrace.core.trajopt import numerical_heading_curvature

MIN_PATH_POINTS = 3
"""Fewest path nodes a plan can be built on (-)."""


@dataclass(frozen=True)
class LocalTwoStageConfig(SpeedLimits, PlannerConfig):
    """Parameters of ``local-two-stage`` (defaults: the paper author's, bugs fixed)."""

    kappa_bound: float = 0.8
    """Curvature bound of the QP (1/m)."""
    qp_ridge: float = 0.01
    """Tikhonov weight on |alpha|^2 in the QP (1/m^4): makes the solution unique on
    straights and conditions the problem for the first-order solver."""
    path_exclusion: float = 1.0
    """Corridor width excluded from the local widths, half on each side (m)."""
    end_speed: Literal["corner", "stop", "free"] = "corner"
    """End-speed condition at the end of the visible map (see the module docstring)."""
    start_speed: Literal["free", "measured"] = "free"
    """``measured``: the profile starts at the measured speed (it then plans the car's
    acceleration at mu * ax_max); ``free``: no start condition, so the profile is the
    envelope of speeds the car may have at each point (friction, braking for what is seen,
    the end condition) and the car accelerates as fast as its own controller allows."""
    end_kappa: float = 0.8
    """Sharpest curvature assumed possible beyond the visible map, for ``corner`` (1/m)."""
    lookahead_const: float = 0.3
    """Constant part l_c of the pure-pursuit lookahead (m)."""
    lookahead_speed: float = 0.2
    """Speed gain l_s of the lookahead (s); the author's 1.6 v / 8."""
    wheelbase: float = 0.33
    """Wheelbase of the pure-pursuit geometry (m)."""
    max_steer: float = 0.4
    """Steering command limit (rad)."""
    preview_const: float = 0.0
    """The speed command is the profile preview_const + preview_speed * v ahead of the car (m)."""
    preview_speed: float = 0.0
    """Speed gain of the speed-command preview distance (s)."""
    start_anchor: Literal["car", "car_position", "centreline"] = "car_position"
    """Where the path starts: at the car along its heading (``car``); at the car with the
    heading of the chord to the next node (``car_position``); or pinned to the first local
    centre point with the centre line's heading, ~1 m behind the car (``centreline``, the
    author's). The car pursues the path from wherever it is."""
    anchor_gap: float = 1.0
    """Centre-line nodes closer than this ahead of the car are dropped when the car is
    prepended, leaving the path room to turn from the car's heading (m)."""
    steer_cap_accel: float = 11.772
    """Lateral acceleration of the steering speed cap v <= sqrt(a L / tan|delta|) (m/s^2;
    0 = off). The car may be off the path (joining it, or on the far side of a hairpin)
    and must be able to drive the arc pure pursuit commands; the default is the author's
    global planner's 1.2 g."""
    curvature_window: float = 3.0
    """Chord window of the numerical curvature that feeds the speed profile (m)."""
    min_fallback_length: float = 1.0
    """Shortest remainder of the previous plan that may still be followed (m)."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "kappa_bound": (0.01, 10.0), "qp_ridge": (0.0, 100.0), "path_exclusion": (0.0, 5.0),
        "end_kappa": (0.01, 10.0), "lookahead_const": (0.01, 20.0),
        "lookahead_speed": (0.0, 5.0), "wheelbase": (0.05, 5.0), "max_steer": (0.01, 1.5),
        "preview_const": (0.0, 20.0), "preview_speed": (0.0, 5.0), "anchor_gap": (0.0, 10.0),
        "steer_cap_accel": (0.0, 100.0), "curvature_window": (0.1, 50.0),
        "min_fallback_length": (0.0, 50.0),
    }  # fmt: skip
    """Sensible ranges (checked by the configuration loader)."""
    localmap: LocalMapParams = field(default_factory=LocalMapParams)
    """Parameters of the local-map extraction."""

    def __post_init__(self) -> None:
        positive = (
            "kappa_bound",
            "end_kappa",
            "lookahead_const",
            "wheelbase",
            "max_steer",
            "curvature_window",
        )
        bad = self.check_limits()
        bad += [f"{name} must be > 0" for name in positive if not getattr(self, name) > 0]
        non_negative = ("path_exclusion", "preview_const", "preview_speed", "qp_ridge",
                        "anchor_gap", "lookahead_speed", "steer_cap_accel",
                        "min_fallback_length")  # fmt: skip
        bad += [f"{name} must be >= 0" for name in non_negative if not getattr(self, name) >= 0]
        if bad:
            raise ValueError("; ".join(bad))
        if self.start_speed == "measured" and self.preview_const <= 0:
            raise ValueError(
                "start_speed=measured needs preview_const > 0: the profile at the car is the "
                "measured speed, so a command read there never leaves a standstill"
            )


@dataclass(frozen=True)
class LocalPlan:
    """One planning step's result, in the vehicle frame (for tracking, plots and tests).

    Attributes:
        local_map: the extracted local map.
        path: (n, 2) the path tracked (racing line, or a fallback) (m).
        speeds: (n,) its speed profile (m/s).
        source: ``raceline``, ``previous``, ``centreline`` or ``stop``.
        planned_time: profile time along the path (s).
    """

    local_map: LocalMap
    path: np.ndarray
    speeds: np.ndarray
    source: str
    planned_time: float = 0.0


class LocalTwoStage:
    """Local-map two-stage planner: scan + speed in, (steer, speed) out. Never sees the map."""

    needs_map: ClassVar[bool] = False
    COUNTERS: ClassVar[tuple[str, ...]] = (
        "qp_failures",
        "fallbacks",
        "fallback_previous",
        "fallback_centreline",
        "fallback_stop",
    )

    def __init__(
        self,
        config: LocalTwoStageConfig,
        angles: np.ndarray,
        timers: Timers,
        period: float = 0.04,
    ) -> None:
        """Args: the planner's parameters, the beam angles (rad), timers, and the time
        between planner calls (s), used to dead-reckon the previous plan."""
        self.config = config
        self.angles = np.asarray(angles, dtype=float)
        self.period = float(period)
        self.timers = timers
        self.mincurv_params = MinCurvParams(
            vehicle_width=config.path_exclusion,
            kappa_bound=config.kappa_bound,
            ridge=config.qp_ridge,
        )
        self.speed_params = config.speed_params()
        if config.end_speed == "corner":
            self.v_end: float | None = min(
                config.v_max, math.sqrt(config.mu * config.ay_max / config.end_kappa)
            )
        else:
            self.v_end = 0.0 if config.end_speed == "stop" else None
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self) -> None:
        """Forget the lap: counters, the previous plan and the QP solver's warm starts, so
        that a lap's result does not depend on the laps before it."""
        self.mincurv = MinCurvSolver(self.mincurv_params)
        self.counts = dict.fromkeys(self.COUNTERS, 0)
        self._previous: LocalPlan | None = None
        self._last_action = Action(0.0, 0.0)

    def stats(self) -> dict[str, int]:
        return dict(self.counts)

    def plan(self, obs: ScanObservation) -> Action:
        with self.timers.section("perception"):
            local_map = extract(obs.scan, self.angles, self.config.localmap)
        with self.timers.section("planning"):
            plan = self.plan_on(local_map, obs.speed)
            action = self.track(plan, obs.speed)
        self._previous = plan
        self._last_action = action
        return action

    def snapshot(self) -> LocalPlan | None:
        """The plan made at the last step (local map, path, speeds), for figures."""
        return self._previous

    # ------------------------------------------------------------------ stages
    def plan_on(self, local_map: LocalMap, speed: float) -> LocalPlan:
        """Racing line and speed profile on ``local_map`` (with the fallback chain)."""
        cfg = self.config
        if local_map.n >= MIN_PATH_POINTS:
            try:
                if cfg.start_anchor in ("car", "car_position"):
                    points, widths = anchor_reference(
                        local_map.centre, local_map.widths, min_gap=cfg.anchor_gap
                    )
                    heading: float | None = 0.0 if cfg.start_anchor == "car" else None
                else:
                    points, widths, heading = local_map.centre, local_map.widths, None
                if points.shape[0] < MIN_PATH_POINTS:
                    raise TrajoptError("local map ends at the car")
                result = self.mincurv.solve(
                    points, widths, closed=False, start_heading=heading, pin_start=True
                )
                speeds, t_plan = self._profile(result.points, speed)
                return LocalPlan(local_map, result.points, speeds, "raceline", t_plan)
            except TrajoptError:
                self.counts["qp_failures"] += 1
        previous = self._shifted_previous(speed)
        if previous is not None:
            self._count("fallback_previous")
            return LocalPlan(local_map, previous.path, previous.speeds, "previous")
        if local_map.n >= MIN_PATH_POINTS:
            try:
                speeds, t_plan = self._profile(local_map.centre, speed)
                self._count("fallback_centreline")
                return LocalPlan(local_map, local_map.centre, speeds, "centreline", t_plan)
            except TrajoptError:
                pass
        self._count("fallback_stop")
        stop = np.array([[0.0, 0.0], [cfg.min_fallback_length, 0.0]])
        return LocalPlan(local_map, stop, np.zeros(2), "stop")

    def _count(self, name: str) -> None:
        self.counts[name] += 1
        self.counts["fallbacks"] += 1

    def _profile(self, path: np.ndarray, speed: float) -> tuple[np.ndarray, float]:
        """Open forward-backward profile on ``path`` from the measured ``speed``."""
        seg = np.diff(path, axis=0)
        ds = np.hypot(seg[:, 0], seg[:, 1])
        keep = np.concatenate([[True], ds > 1e-6])
        path, ds = path[keep], ds[ds > 1e-6]
        if path.shape[0] < 2:
            raise TrajoptError("path too short for a speed profile")
        _, kappa = numerical_heading_curvature(
            path,
            closed=False,
            psi_window=self.config.curvature_window / 2.0,
            kappa_window=self.config.curvature_window,
        )
        prof = speed_profile(
            kappa,
            ds,
            self.speed_params,
            closed=False,
            v_start=max(float(speed), 0.0) if self.config.start_speed == "measured" else None,
            v_end=self.v_end,
        )
        speeds = np.zeros(keep.size)
        speeds[keep] = prof.v
        speeds[~keep] = prof.v[np.cumsum(keep)[~keep] - 1]
        return speeds, prof.lap_time

    def _shifted_previous(self, speed: float) -> LocalPlan | None:
        """The previous plan moved into the current vehicle frame (kinematic dead reckoning)."""
        prev = self._previous
        if prev is None or prev.source == "stop":
            return None
        cfg = self.config
        dt = self.period
        v = max(float(speed), 0.0)
        dyaw = v * math.tan(self._last_action.steer) / cfg.wheelbase * dt
        dx, dy = v * dt * math.cos(dyaw / 2), v * dt * math.sin(dyaw / 2)
        c, s = math.cos(dyaw), math.sin(dyaw)
        rel = prev.path - np.array([dx, dy])
        path = np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
        ahead = path[:, 0] > 0.0
        if not ahead.any():
            return None
        first = max(int(np.argmax(ahead)) - 1, 0)
        path, speeds = path[first:], prev.speeds[first:]
        seg = np.diff(path, axis=0)
        if path.shape[0] < 2 or np.hypot(seg[:, 0], seg[:, 1]).sum() < cfg.min_fallback_length:
            return None
        return LocalPlan(prev.local_map, path, speeds, "previous")

    def track(self, plan: LocalPlan, speed: float) -> Action:
        """Pure pursuit on ``plan`` from the car at the origin of the vehicle frame."""
        cfg = self.config
        if plan.source == "stop":
            return Action(0.0, 0.0)
        car = np.zeros(3)
        i, t, _ = nearest_point(plan.path, car[:2], closed=False)
        l_d = cfg.lookahead_const + cfg.lookahead_speed * max(float(speed), 0.0)
        steer, _ = pursuit_steer(plan.path, car, False, (i, t), l_d, cfg.wheelbase, cfg.max_steer)
        v_cmd = self._speed_command(plan, i, t, speed)
        if cfg.steer_cap_accel > 0:
            v_cmd = min(v_cmd, steer_speed_cap(steer, cfg.steer_cap_accel, cfg.wheelbase))
        return Action(steer, v_cmd)

    def _speed_command(self, plan: LocalPlan, i: int, t: float, speed: float) -> float:
        """Profile speed ``preview_const + preview_speed * v`` metres ahead of the car."""
        seg = np.diff(plan.path, axis=0)
        ds = np.hypot(seg[:, 0], seg[:, 1])
        s_nodes = np.concatenate([[0.0], np.cumsum(ds)])
        s_car = s_nodes[i] + t * ds[i]
        cfg = self.config
        s_cmd = s_car + cfg.preview_const + cfg.preview_speed * max(float(speed), 0.0)
        return float(np.interp(s_cmd, s_nodes, plan.speeds))


def _factory(ctx: PlannerContext) -> LocalTwoStage:
    """Build from the run: the sensor's range and the planner period come from the run's
    lidar and simulator sections, so the local map reads "no return" where the LiDAR does."""
    cfg: LocalTwoStageConfig = ctx.config.planner  # type: ignore[assignment]
    cfg = replace(cfg, localmap=replace(cfg.localmap, max_range=ctx.config.lidar.max_range))
    return LocalTwoStage(cfg, ctx.beam_angles, ctx.timers, ctx.period)


SPEC = PlannerSpec(
    name="local-two-stage",
    planner_cls=LocalTwoStage,
    config_cls=LocalTwoStageConfig,
    factory=_factory,
    summary="Local map -> minimum-curvature path + speed profile -> pure pursuit",
)
