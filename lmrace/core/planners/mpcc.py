r"""Planners ``global-mpcc`` and ``local-mpcc``: Model Predictive Contouring Control in real time.

Both drive the car with the real-time-iteration MPCC of :mod:`lmrace.core.mpcc` (state
[X, Y, ψ, s], inputs [δ, v, p], horizon N = 20 × 0.04 s; one OSQP QP per step) and differ
only in their reference and frame:

* ``global-mpcc`` (the paper's Global MPCC, ``needs_map``): the reference is the track's
  centre line, smoothed (:func:`~lmrace.core.mpcc.reference.smooth_track`) and tabled
  once (:meth:`Reference.from_track`); the state is the car's pose in the map frame with
  s its projection on the reference, unwrapped across the start line. The pose comes from
  :meth:`GlobalMpcc.locate`, the one pose source (:mod:`lmrace.core.planners.pose`):
  ``localisation: true``, the simulator's pose, or ``pf``, the particle filter's estimate
  (timed as "localisation"; its error per lap in ``laps.csv``).
* ``local-mpcc`` (the paper's Local MPCC, scan and odometry only): every step the local
  map of the scan (:func:`lmrace.core.localmap.extract`, timed as "perception") becomes
  the reference (:meth:`Reference.from_path`), in the vehicle frame, so x_0 = [0, 0, 0, s_0]
  with s_0 the car's projection on the local centre line. The previous plan is moved
  into the new vehicle frame with the odometry (speed and IMU yaw rate over one period,
  :func:`~lmrace.core.localmap_fusion.odometry_motion`) before it warm-starts the QP, and its
  progress is re-anchored at s_0. Beyond the end of the visible map the reference
  continues straight, and the plan must arrive there no faster than the **end speed**
  (``end_speed="corner"``: √(μ g / κ_end), the speed at which any bend up to κ_end can
  still be entered; ``"stop"``: 0; ``"free"``: no bound, the author's assumption).

Both turn their plans into commands, fall back on failures and count them with
:class:`~lmrace.core.mpcc.driver.MpccDriver` (the command: the first planned steering,
compensated for the car's measured departure from the kinematic yaw rate, and the speed
set-point that inverts the car's speed loop; the fallback chain; the per-lap counters and
ADMM iterations in ``laps.csv``); ``map_failures`` (local) counts the scans that gave no
usable local map.

Fixed against the author's implementation (spec §1): contour and lag errors with the
true tangent angle (not the heading-convention swap), a real acceleration limit coupled to
the measured speed, the previous solution moved into the new vehicle frame, the track slab
at the cross-section through each predicted position, and no per-step problem construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar, Literal

import numpy as np

from lmrace.core.config import VehicleParams
from lmrace.core.localmap import LocalMap, LocalMapParams, extract
from lmrace.core.localmap_fusion import odometry_motion
from lmrace.core.mincurv import TrajoptError
from lmrace.core.mpcc import Reference
from lmrace.core.mpcc.driver import MpccDriver, MpccDriverConfig, MpccPlan
from lmrace.core.mpcc.model import PROGRESS, SPEED, STEER, into_new_frame
from lmrace.core.mpcc.params import STANDARD_GRAVITY
from lmrace.core.mpcc.reference import smooth_track, with_envelope
from lmrace.core.planners.base import (
    Action,
    MapObservation,
    PlannerContext,
    PlannerSpec,
    ScanObservation,
)
from lmrace.core.planners.pose import (
    LocalisationOptions,
    PoseSource,
    TruePose,
    make_pose_source,
)
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.core.track import Track

PROJECTION_WINDOW = 3.0
"""Half-length of the centre line searched around the previous progress (m)."""
MIN_MAP_POINTS = 2
"""Fewest local centre points a reference is built on (-)."""


@dataclass(frozen=True)
class GlobalMpccConfig(LocalisationOptions, MpccDriverConfig):
    """Parameters of ``global-mpcc`` (μ = 0.7, the paper's ``FullStackMPCC3_mu70``); the
    pose source is ``localisation`` (``true`` or ``pf``, with ``pf.*``)."""

    smoothing_band: float = 0.3
    """The reference is the centre line smoothed within ± this (m; 0: the raw centre line,
    the author's), see :func:`~lmrace.core.mpcc.reference.smooth_track`; should the
    smoothing QP fail, the raw centre line is used and ``smoothing_failed`` is 1."""
    smoothing_kappa: float = 1.2
    """Curvature bound of the smoothing (1/m), above the car's 1 / 0.78 m full lock."""
    smoothing_iterations: int = 3
    """Re-linearisations of the smoothing QP (-)."""

    def __post_init__(self) -> None:
        problems = self.check_localisation()
        if self.smoothing_band < 0 or not self.smoothing_kappa > 0 or self.smoothing_iterations < 1:
            problems.append("smoothing_band >= 0, smoothing_kappa > 0, smoothing_iterations >= 1")
        if problems:
            raise ValueError("; ".join(problems))
        super().__post_init__()


@dataclass(frozen=True)
class LocalMpccConfig(MpccDriverConfig):
    """Parameters of ``local-mpcc`` (μ = 0.6, the paper's ``LocalMPCC_mu60``)."""

    mu: float = 0.6
    """Friction coefficient of the lateral-acceleration bound (paper: 0.6) (-)."""
    terminal_window: float = 3.0
    """Arc length the envelope's curvature is averaged over (m): a local map's centre line
    is noisier than the track's (the local two-stage planner's speed profile uses 3 m)."""
    end_speed: Literal["corner", "stop", "free"] = "corner"
    """Speed bound beyond the end of the visible map (module docstring)."""
    end_kappa: float = 0.8
    """Sharpest curvature assumed possible beyond the visible map, for ``corner`` (1/m)."""
    extend_back: float = 2.0
    """Straight continuation of the local centre line behind its first point (m)."""
    extend_front: float = 8.0
    """Straight continuation beyond its last point (m): longer than the horizon."""
    steer_compensation: float = 0.5
    """Gain β of the steering compensation's filter (see the driver's): a faster filter
    than the global planner's (chosen, like it, by racing aut, esp and gbr) (-)."""
    kappa_window: float = 1.0
    """Arc length the local reference's curvature is averaged over (m): the second
    derivative of a spline through a scan's centre line is noisy (0: none)."""
    yaw_source: Literal["imu", "steer"] = "imu"
    """Heading change of the odometry: the IMU's yaw rate, or v tan(δ_cmd) / L."""
    localmap: LocalMapParams = field(default_factory=LocalMapParams)
    """Parameters of the local-map extraction."""

    def __post_init__(self) -> None:
        super().__post_init__()
        lengths = (self.extend_back, self.extend_front, self.kappa_window)
        if not self.end_kappa > 0 or min(lengths) < 0:
            raise ValueError("end_kappa must be > 0; extend_back, extend_front, kappa_window >= 0")

    @property
    def end_speed_value(self) -> float | None:
        """The speed bound beyond the visible map (m/s), None for ``free``."""
        if self.end_speed == "free":
            return None
        if self.end_speed == "stop":
            return 0.0
        return min(self.max_speed, math.sqrt(self.mu * STANDARD_GRAVITY / self.end_kappa))


class GlobalMpcc(MpccDriver):
    """MPCC on the track's centre line with the car's pose (``needs_map``)."""

    needs_map: ClassVar[bool] = True

    def __init__(
        self,
        config: GlobalMpccConfig,
        track: Track,
        vehicle: VehicleParams | None = None,
        period: float = 0.04,
        timers: Timers = NULL_TIMERS,
        localiser: PoseSource | None = None,
    ) -> None:
        super().__init__(config, vehicle or VehicleParams(), period, timers)
        self.localiser: PoseSource = TruePose() if localiser is None else localiser
        self.smoothing_failed = False
        if config.smoothing_band > 0:
            try:
                track = smooth_track(
                    track, config.smoothing_band, config.smoothing_kappa,
                    config.smoothing_iterations,
                )  # fmt: skip
            except TrajoptError:  # the raw centre line then, reported in stats()
                self.smoothing_failed = True
        ref = Reference.from_track(track)
        if config.speed_envelope != "none":
            ref = with_envelope(ref, config.envelope_limits(), config.terminal_window)
        self.reference = ref
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.localiser.reset()
        self._s: float | None = None

    def locate(self, obs: MapObservation) -> np.ndarray:
        """The car's pose (x, y, yaw) the plan starts from: the pose source's (the true pose,
        or the particle filter's estimate, timed as "localisation")."""
        return self.localiser.pose(obs)

    def stats(self) -> dict[str, int]:
        return {
            **self.counts,
            "smoothing_failed": int(self.smoothing_failed),
            **self.localiser.stats(),
        }

    def metrics(self) -> dict[str, float]:
        """Per-lap float metrics for ``laps.csv``: the ADMM iterations and, with ``pf``,
        the localisation error."""
        return {**super().metrics(), **self.localiser.metrics()}

    def plan(self, obs: MapObservation) -> Action:
        pose = self.locate(obs)
        with self.timers.section("planning"):
            ref = self.reference
            s0 = ref.project(pose[:2], self._s, PROJECTION_WINDOW)
            self._s = s0
            x_init = np.array([pose[0], pose[1], pose[2], s0])
            guess = None if self._cold else self.mpcc.shifted()
            sol = self.mpcc.solve(ref, x_init, self.planned_steer(obs), obs.speed, guess)
            if self._after_solve(sol):
                u = sol.inputs[0]
                action, source = self.command(u[STEER], u[SPEED], obs), "mpcc"
            else:
                action, source = self._fallback(ref, pose, s0, obs)
            self._record(sol, pose, ref, source, localisation=self.localiser.snapshot())
        return action


class LocalMpcc(MpccDriver):
    """MPCC on the local map of each scan, in the vehicle frame. Never sees the map."""

    needs_map: ClassVar[bool] = False
    COUNTERS: ClassVar[tuple[str, ...]] = (*MpccDriver.COUNTERS, "map_failures")

    def __init__(
        self,
        config: LocalMpccConfig,
        angles: np.ndarray,
        vehicle: VehicleParams | None = None,
        period: float = 0.04,
        timers: Timers = NULL_TIMERS,
    ) -> None:
        super().__init__(config, vehicle or VehicleParams(), period, timers)
        self.local_config = config
        self.angles = np.asarray(angles, dtype=float)
        self.v_end = config.end_speed_value
        self.envelope_limits = config.envelope_limits()
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._speed = 0.0

    def _motion(self, obs: ScanObservation) -> tuple[float, float, float]:
        """The car's motion since the last step, from the odometry."""
        v = 0.5 * (self._speed + max(obs.speed, 0.0))
        if self.local_config.yaw_source == "imu":
            rate = obs.yaw_rate
        else:
            rate = v * math.tan(obs.steer_cmd) / self.config.wheelbase
        return odometry_motion(v, rate, self.period)

    def _speed_cap(self, ref: Reference, s_next: np.ndarray) -> np.ndarray | None:
        """Per-stage speed bound: the end speed where stage k ends beyond the seen map."""
        if self.v_end is None:
            return None
        return np.where(s_next > ref.s_end, self.v_end, self.config.max_speed)

    def plan(self, obs: ScanObservation) -> Action:
        with self.timers.section("perception"):
            local_map = extract(obs.scan, self.angles, self.local_config.localmap)
        with self.timers.section("planning"):
            action = self.plan_on(local_map, obs)
        self._speed = max(obs.speed, 0.0)
        return action

    def plan_on(self, local_map: LocalMap, obs: ScanObservation) -> Action:
        """Plan on ``local_map`` (vehicle frame) with the odometry of ``obs``."""
        cfg = self.local_config
        pose = np.zeros(3)
        motion = self._motion(obs)
        previous = self.mpcc.shifted()
        if local_map.n < MIN_MAP_POINTS:
            self._count("map_failures")
            self._cold = True
            self._plan = None
            return self._fallback(None, pose, 0.0, obs)[0]
        ref = Reference.from_path(
            local_map.centre,
            local_map.widths,
            cfg.extend_back,
            cfg.extend_front,
            kappa_window=cfg.kappa_window,
        )
        if cfg.speed_envelope != "none":
            ref = with_envelope(ref, self.envelope_limits, cfg.terminal_window, self.v_end)
        s0 = ref.project(pose[:2])
        x_init = np.array([0.0, 0.0, 0.0, s0])
        guess = None
        if not self._cold and previous is not None:
            states, inputs = previous  # its progress is re-anchored at s_0 by the solver
            guess = (into_new_frame(states, motion), inputs)
            s_next = s0 + cfg.dt * np.cumsum(inputs[:, PROGRESS])
        else:
            s_next = s0 + cfg.dt * max(obs.speed, cfg.cold_speed) * np.arange(1, cfg.horizon + 1)
        sol = self.mpcc.solve(
            ref,
            x_init,
            self.planned_steer(obs),
            obs.speed,
            guess,
            self._speed_cap(ref, s_next),
        )
        if self._after_solve(sol):
            u = sol.inputs[0]
            action, source = self.command(u[STEER], u[SPEED], obs), "mpcc"
        else:
            action, source = self._fallback(ref, pose, s0, obs)
        self._record(sol, pose, ref, source, local_map)
        return action


def _global_factory(ctx: PlannerContext) -> GlobalMpcc:
    cfg: GlobalMpccConfig = ctx.config.planner  # type: ignore[assignment]
    localiser = make_pose_source(cfg, ctx)
    return GlobalMpcc(cfg, ctx.track, ctx.config.vehicle, ctx.period, ctx.timers, localiser)


def _local_factory(ctx: PlannerContext) -> LocalMpcc:
    """The sensor's range comes from the run's lidar section, so the local map reads "no
    return" where the LiDAR does."""
    cfg: LocalMpccConfig = ctx.config.planner  # type: ignore[assignment]
    cfg = replace(cfg, localmap=replace(cfg.localmap, max_range=ctx.config.lidar.max_range))
    return LocalMpcc(cfg, ctx.beam_angles, ctx.config.vehicle, ctx.period, ctx.timers)


GLOBAL_SPEC = PlannerSpec(
    name="global-mpcc",
    planner_cls=GlobalMpcc,
    config_cls=GlobalMpccConfig,
    factory=_global_factory,
    summary="MPCC on the centre line, one OSQP QP per step (real-time iteration; true or PF pose)",
)
LOCAL_SPEC = PlannerSpec(
    name="local-mpcc",
    planner_cls=LocalMpcc,
    config_cls=LocalMpccConfig,
    factory=_local_factory,
    summary="Local map -> MPCC on it, one OSQP QP per step (real-time iteration)",
)

__all__ = [
    "GLOBAL_SPEC",
    "LOCAL_SPEC",
    "GlobalMpcc",
    "GlobalMpccConfig",
    "LocalMpcc",
    "LocalMpccConfig",
    "MpccPlan",
]
