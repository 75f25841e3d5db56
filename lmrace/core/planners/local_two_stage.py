r"""Planner ``local-two-stage``: the paper's headline method, racing from the LiDAR alone.

Every planner step (25 Hz), with only the scan and the odometry (speed v_0, yaw rate r):

1. **Local map** (perception). Algorithm 1 (:func:`lmrace.core.localmap.extract`) turns the
   scan into a centre line with widths [w_r, w_l], in the vehicle frame (x forward), with
   :data:`PLANNER_LOCALMAP`'s thresholds. With ``map_memory`` the part of the previous
   step's map beyond the new map's end, moved by odometry (an arc at v_0 with yaw rate r
   over one period), is appended when the two agree
   (:mod:`lmrace.core.localmap_fusion`): the end of what the planner knows then only moves
   forward, instead of jumping back and forth with the visible range. With
   ``width_memory`` a scan too short to measure the track's width projects its unseen
   wall at the width the last one measured.
2. **Minimum-curvature path.** The car is prepended to the centre line as node 0
   (:func:`anchor_reference`, nodes behind it dropped) and the open minimum-curvature QP
   (:class:`MinCurvSolver`, DAQP's dense active set by default) is solved with the start
   pinned to the car along its heading (``start_anchor``); the corridor is the widths,
   capped near the car by the scan points beside them (below), minus ``path_exclusion`` / 2
   on each side, and |κ| ≤ ``kappa_bound``. The consistency
   term w_c Σ (α_i - ᾱ_i)² (``consistency_weight``, :mod:`lmrace.core.mincurv.prior`)
   keeps the path near the previous one, moved by odometry, so that it does not twitch
   with every new scan.
3. **Speed profile.** Forward-backward (:func:`speed_profile`) on the path's curvature
   with friction ``mu``, ending at the **end speed** of the map (below).
4. **Pure pursuit** on the path from the car, lookahead l_d = l_c + l_s v_0, and the
   speed command: the profile a preview distance ahead of the car, capped by the steering
   speed cap √(a L / tan|δ|), filtered when it falls (below) and held within a headroom of
   the measured speed that the turn shrinks (:mod:`lmrace.core.planners.local_tracking`).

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

Hidden corner beyond the map (``hidden_corner``)
------------------------------------------------
The end speed bounds how fast the car reaches the map's end, not the line it takes there:
a path planned on the visible part alone straightens out of the corridor's open end,
cutting the inside of a bend that leads into a corner the car will see only a few metres
at a time. Where the map ends turning, the corner it turns into, an arc of curvature
``end_kappa`` of length ``hidden_corner``, is appended to the reference
(:mod:`lmrace.core.localmap_horizon`): the QP then takes the wide entry a corner asks for,
and the profile brakes for the arc: the car brakes before the bend rather than in it, and
reaches a lower lateral acceleration there (``python -m benchmarks.all_tracks`` measures it
against the global planner on every track). On saturating tyres, braking in the bend
spins the car; ``lmrace frontier`` uses 4 m there.

Corridor clear of what the scan shows (``clearance_reach``)
-----------------------------------------------------------
The widths are measured along the centre nodes' normals, which pass beside the tip of a
thin divider that a hairpin turns around: the corridor there is wider than the track. The
mapped nodes up to ``clearance_reach`` ahead have their widths capped by the lateral
distance of the scan points beside them (:mod:`lmrace.core.localmap_clearance`), so at
those nodes the path keeps ``clearance_distance`` from such a tip, unless the corridor
left would be narrower than the QP needs (:func:`clear_corridor`).

Why the commands were restless, and what each option does about it
-------------------------------------------------------------------
Measured per step with :meth:`LocalTwoStage.snapshot` (``benchmarks/local_planner_options.py``
races the options one by one and prints lap time, lateral acceleration and the mean
command change per step):

* the walls of the public F1TENTH tracks are ~2.45 m apart, at the author's ``w_max``
  of 2.5 m, so the visible part of the map collapsed in every other scan and the map was
  projected at the nominal 1.8 m: :data:`PLANNER_LOCALMAP` (measured projection width,
  ``w_max`` 3 m);
* each new map moved the path by centimetres: ``consistency_weight``;
* the path started at the car but along the chord to the next node, not the car's
  heading, so pure pursuit drove a tighter arc than the profile braked for and only the
  steering cap kept the car on the track (``start_anchor="car"`` puts the join in the
  path, where the profile sees it);
* a short lookahead amplified the path's motion into steering: ``lookahead_*``;
* the end of the map jumped back and forth with the visible range: ``map_memory``;
* where a scan saw too little of both walls to measure the track's width (the entry of
  a hairpin, the inner wall hidden behind its tip), the unseen wall was projected at
  the nominal width for that one scan, the centre line stepped towards the outer wall and
  the path with it, steering the car the wrong way just before it turned in:
  ``width_memory``;
* the free profile's v_max and a steering cap relaxing out of a corner asked for speeds
  the car could not reach within a step: ``speed_headroom``;
* what remains is the scan-to-scan replanning itself, at 25 Hz, far above the 0.21 s lag
  of the car's speed loop, which cannot follow it anyway: ``speed_filter`` removes it
  from the command (a first-order filter; it delays a braking command by about its time
  constant, which the profile's braking at μ a_x,max, well below the tyres' limit, covers).
  A rising command passes at once (``speed_filter_rise``: filtered, it delayed every
  corner exit), held by a headroom the turn shrinks (``headroom_grip``).

Curvature for the speed profile
-------------------------------
The profile reads the path's curvature from chords over ``curvature_window`` (1.5 m): it
smooths the curvature noise of a path planned on a fresh local map, so the profile does
not brake for kinks that pure pursuit with its lookahead never drives
(``profile_curvature`` can use the QP's exact spline curvature instead, which brakes for
every one of them). The global planner's raceline uses 2 m; on a local path that window
flattens a hairpin seen only a few metres ahead, and the car then took it on the steering
cap alone, at a higher lateral acceleration than the global planner
(``benchmarks/local_planner_options.py`` races the 2 m window).
``laps.csv`` records the lateral acceleration each lap really reached, so the comparison
with the global planner shows the aggressiveness as well as the lap time.

Failures
--------
A failed QP (infeasible, too narrow, crossed normals, solver failure) is counted
(``qp_failures``) and the step falls back, in this order, to (a) the previous path and
speed profile moved into the new vehicle frame by odometry, if at least
``min_fallback_length`` of it remains ahead of the car; (b) the local centre line with its
own speed profile; (c) a straight stop command when the map is empty. Each fallback is
counted per lap (``fallback_previous``, ``fallback_centreline``, ``fallback_stop``; their
sum is ``fallbacks``), so none is hidden; so are the steps whose map the memory extended
(``memory_extended``) and those whose map contradicted it (``memory_rejected``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from lmrace.core.localmap import LocalMap, extract
from lmrace.core.localmap_clearance import clear_corridor
from lmrace.core.localmap_fusion import fuse, move, odometry_motion
from lmrace.core.localmap_geometry import drop_repeated_points, scan_points
from lmrace.core.localmap_horizon import hidden_corner
from lmrace.core.mincurv import (
    CrossedNormalsError,
    InfeasibleError,
    MinCurvParams,
    MinCurvResult,
    MinCurvSolver,
    TrajoptError,
    anchor_reference,
    cut_crossings,
)
from lmrace.core.planners.base import Action, PlannerContext, PlannerSpec, ScanObservation
from lmrace.core.planners.local_tracking import pursue, shape_speed
from lmrace.core.planners.local_two_stage_config import LocalTwoStageConfig
from lmrace.core.speed import speed_profile
from lmrace.core.timing import Timers
from lmrace.core.trajopt import numerical_heading_curvature

MIN_PATH_POINTS = 3
"""Fewest path nodes a plan can be built on (-)."""

TURN_WINDOW = 2.0
"""Length of the map's end over which its turn is measured for the hidden corner (m)."""

REPAIR_MARGIN = 0.05
"""A corridor narrowed by a repair keeps at least this half-width beyond the exclusion (m)."""

REPAIR_SHARE = 0.8
"""Crossed corridor segments are cut to this share of their offset to the crossing (-)."""

REPEAT_DISTANCE = 1e-6
"""Path nodes closer than this to the one before are dropped for the speed profile (m)."""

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
    reference: np.ndarray | None = None
    """(m, 2) the centre line planned on: the local map's, extended by the memory."""
    reference_widths: np.ndarray | None = None
    """(m, 2) its half-widths [right, left] (m)."""


class LocalTwoStage:
    """Local-map two-stage planner: scan + speed in, (steer, speed) out. Never sees the map."""

    needs_map: ClassVar[bool] = False
    COUNTERS: ClassVar[tuple[str, ...]] = (
        "qp_failures",
        "fallbacks",
        "fallback_previous",
        "fallback_centreline",
        "fallback_stop",
        "qp_repairs",
        "memory_extended",
        "memory_rejected",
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
            backend=config.qp_solver,
            exact_curvature=config.profile_curvature != "numerical",
        )
        self.speed_params = config.speed_params()
        self.steer_cap = config.steer_cap_of(config.steer_cap_accel)
        """Lateral acceleration of the steering speed cap (m/s²; 0: off)."""
        grip = config.headroom_grip
        self.headroom_grip = self.steer_cap if grip is None else grip
        """Grip a_g of the speed headroom (m/s²; 0: the full a_machine)."""
        self._beam_cos, self._beam_sin = np.cos(self.angles), np.sin(self.angles)
        lm = config.localmap
        self._obstacle_range = min(
            config.clearance_reach + math.hypot(config.clearance_band, lm.w_max),
            lm.max_range - lm.max_range_margin,
        )
        """Returns beyond this are no return, or too far to be beside a node within the
        reach and closer to it than a half-width can be (m)."""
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
        self._motion = (0.0, 0.0, 0.0)
        """Motion (dx, dy, dyaw) of the car since the previous plan, in its frame then."""
        self._memory: tuple[np.ndarray, np.ndarray] | None = None
        """The previous step's reference (centre, widths), in its vehicle frame."""
        self._width: float | None = None
        """The track width the last scan that could measure it measured (m)."""

    def stats(self) -> dict[str, int]:
        return dict(self.counts)

    def plan(self, obs: ScanObservation) -> Action:
        with self.timers.section("perception"):
            local_map = extract(obs.scan, self.angles, self.config.localmap, self._width)
            if self.config.width_memory and not math.isnan(local_map.measured_width):
                self._width = local_map.measured_width
        with self.timers.section("planning"):
            self._motion = self._odometry(obs)
            plan = self.plan_on(local_map, obs.speed, self._obstacles(obs.scan))
            action = self.track(plan, obs.speed)
        self._previous = plan
        self._last_action = action
        return action

    def snapshot(self) -> LocalPlan | None:
        """The plan made at the last step (local map, path, speeds), for figures."""
        return self._previous

    # ------------------------------------------------------------------ stages
    def _reference(self, local_map: LocalMap) -> tuple[np.ndarray, np.ndarray]:
        """The centre line and widths to plan on: the local map's, extended by the moved
        memory of the previous step (``map_memory``), and remembered for the next."""
        cfg = self.config
        memory = self._memory
        self._memory = None
        if local_map.n < 2:
            return local_map.centre, local_map.widths
        centre, widths = local_map.centre, local_map.widths
        if cfg.map_memory:
            moved = None if memory is None else (self._moved(memory[0]), memory[1])
            fused = fuse(
                centre,
                widths,
                moved,
                tolerance=cfg.memory_tolerance,
                max_heading=cfg.memory_max_heading,
                spacing=cfg.localmap.centre_spacing,
                max_length=cfg.memory_max_length,
            )
            if fused.appended:
                self.counts["memory_extended"] += 1
            if not fused.consistent:
                self.counts["memory_rejected"] += 1
            centre, widths = fused.centre, fused.widths
            self._memory = (centre, widths)
        return centre, widths

    def _obstacles(self, scan: np.ndarray) -> np.ndarray | None:
        """(p, 2) scan points near enough to cap the corridor, or None when ``clearance_reach``
        is 0."""
        if self.config.clearance_reach <= 0:
            return None
        return scan_points(
            np.asarray(scan, dtype=np.float64), self._beam_cos, self._beam_sin,
            self.config.localmap.min_range, self._obstacle_range,
        )  # fmt: skip

    def plan_on(
        self, local_map: LocalMap, speed: float, obstacles: np.ndarray | None = None
    ) -> LocalPlan:
        """Racing line and speed profile on ``local_map`` (with the fallback chain);
        ``obstacles``: (p, 2) scan points the corridor is held clear of (vehicle frame, m)."""
        cfg = self.config
        centre, ref_widths = self._reference(local_map)
        if centre.shape[0] >= MIN_PATH_POINTS:
            seen = centre.shape[0]
            if cfg.hidden_corner > 0:
                centre, ref_widths = hidden_corner(
                    centre, ref_widths, cfg.end_kappa, cfg.hidden_corner,
                    cfg.localmap.centre_spacing, cfg.hidden_corner_turn, TURN_WINDOW,
                )  # fmt: skip
            assumed = centre.shape[0] - seen
            try:
                if cfg.start_anchor in ("car", "car_position"):
                    points, widths = anchor_reference(centre, ref_widths, min_gap=cfg.anchor_gap)
                    heading: float | None = 0.0 if cfg.start_anchor == "car" else None
                else:
                    points, widths, heading = centre, ref_widths, None
                if points.shape[0] < MIN_PATH_POINTS:
                    raise TrajoptError("local map ends at the car")
                if obstacles is not None:
                    widths = clear_corridor(
                        points, widths, obstacles, points.shape[0] - assumed,
                        cfg.clearance_reach, cfg.clearance_band,
                        0.5 * cfg.path_exclusion - cfg.clearance_distance,
                        cfg.path_exclusion + 2.0 * REPAIR_MARGIN,
                    )  # fmt: skip
                result = self._solve(points, widths, heading)
                speeds, t_plan = self._profile(result.points, speed, result.kappa)
                return LocalPlan(
                    local_map, result.points, speeds, "raceline", t_plan, centre, ref_widths
                )
            except TrajoptError:
                self.counts["qp_failures"] += 1
        previous = self._shifted_previous()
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

    def _solve(
        self, points: np.ndarray, widths: np.ndarray, heading: float | None
    ) -> MinCurvResult:
        """The QP on the anchored reference, with up to ``qp_retries`` repairs.

        A pinned start heading the curvature bound cannot turn from (the car well off the
        racing line in a hairpin) makes the QP infeasible: the retry frees the heading (the
        path then starts along the chord to the next node). Corridor segments that cross
        (a corridor wider than a tight bend's radius) are cut short of where they cross,
        on the inside of the bend only (:func:`cut_crossings`): the outside, where the
        racing line goes wide, keeps its width. Each repair is counted (``qp_repairs``);
        only a QP that still fails is a failure.
        """
        cfg = self.config
        prior = self._moved_previous_path() if cfg.consistency_weight > 0 else None
        widths = widths.copy()
        for attempt in range(cfg.qp_retries + 1):
            try:
                return self.mincurv.solve(
                    points,
                    widths,
                    closed=False,
                    start_heading=heading,
                    pin_start=True,
                    prior_path=prior,
                    prior_weight=cfg.consistency_weight,
                )
            except InfeasibleError:
                if attempt == cfg.qp_retries or heading is None:
                    raise
                heading = None
            except CrossedNormalsError as err:
                if attempt == cfg.qp_retries:
                    raise
                floor = 0.5 * cfg.path_exclusion + REPAIR_MARGIN
                widths = cut_crossings(widths, err, cfg.path_exclusion, REPAIR_SHARE, floor)
            self.counts["qp_repairs"] += 1
        raise AssertionError("unreachable")  # pragma: no cover

    def _count(self, name: str) -> None:
        self.counts[name] += 1
        self.counts["fallbacks"] += 1

    def _profile(
        self, path: np.ndarray, speed: float, kappa_spline: np.ndarray | None = None
    ) -> tuple[np.ndarray, float]:
        """Open forward-backward profile on ``path`` from the measured ``speed``;
        ``kappa_spline`` (n,): the QP's exact curvature at the nodes, if there is one."""
        path, ds, keep = drop_repeated_points(np.ascontiguousarray(path), REPEAT_DISTANCE)
        if path.shape[0] < 2:
            raise TrajoptError("path too short for a speed profile")
        _, kappa = numerical_heading_curvature(
            path,
            closed=False,
            psi_window=self.config.curvature_window / 2.0,
            kappa_window=self.config.curvature_window,
        )
        mode = self.config.profile_curvature
        if kappa_spline is not None and mode != "numerical":
            exact = np.abs(kappa_spline[keep])
            kappa = exact if mode == "spline" else np.maximum(np.abs(kappa), exact)
        prof = speed_profile(
            kappa,
            ds,
            self.speed_params,
            closed=False,
            v_start=max(float(speed), 0.0) if self.config.start_speed == "measured" else None,
            v_end=self.v_end,
        )
        if keep.all():
            return prof.v, prof.lap_time
        speeds = np.zeros(keep.size)  # a dropped point takes the speed of the one before
        speeds[keep] = prof.v
        speeds[~keep] = prof.v[np.cumsum(keep)[~keep] - 1]
        return speeds, prof.lap_time

    def _odometry(self, obs: ScanObservation) -> tuple[float, float, float]:
        """Motion (dx, dy, dyaw) (m, m, rad) of the car over one planner period, in its
        frame at the previous step: an arc at the measured speed with the measured yaw
        rate (``odometry="yaw_rate"``) or the kinematic bicycle's on the last command."""
        v = max(float(obs.speed), 0.0)
        if self.config.odometry == "yaw_rate":
            rate = float(obs.yaw_rate)
        else:
            rate = v * math.tan(self._last_action.steer) / self.config.wheelbase
        return odometry_motion(v, rate, self.period)

    def _moved(self, path: np.ndarray) -> np.ndarray:
        """(n, 2) points of the previous vehicle frame in the current one (odometry)."""
        return move(path, self._motion)

    def _moved_previous_path(self) -> np.ndarray | None:
        """The previous racing line in the current vehicle frame, or None."""
        prev = self._previous
        if prev is None or prev.source != "raceline":
            return None
        return self._moved(prev.path)

    def _shifted_previous(self) -> LocalPlan | None:
        """The previous plan moved into the current vehicle frame (dead reckoning)."""
        prev = self._previous
        if prev is None or prev.source == "stop":
            return None
        cfg = self.config
        path = self._moved(prev.path)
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
        """Pure pursuit and the speed command on ``plan`` from the car at the origin of
        the vehicle frame (:mod:`lmrace.core.planners.local_tracking`)."""
        if plan.source == "stop":
            return Action(0.0, 0.0)
        steer, v_raw = pursue(plan.path, plan.speeds, speed, self.config, self.steer_cap)
        before = self._last_action.speed if self._previous is not None else None
        v_cmd = shape_speed(v_raw, speed, steer, before, self.period, self.config,
                            self.headroom_grip)  # fmt: skip
        return Action(steer, v_cmd)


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
