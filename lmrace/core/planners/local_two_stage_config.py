"""The parameters of ``local-two-stage`` (:mod:`lmrace.core.planners.local_two_stage`,
whose module docstring explains each of lmrace's choices), defined once: the planner, its
tracking step (:mod:`lmrace.core.planners.local_tracking`) and the configuration loader
read them from here."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from lmrace.core.config import PlannerConfig
from lmrace.core.localmap import LocalMapParams
from lmrace.core.speed import SteerCapLimits

__all__ = ["PLANNER_LOCALMAP", "LocalTwoStageConfig"]


PLANNER_LOCALMAP = LocalMapParams(w_max=3.0, width_source="measured")
"""The planner's local-map thresholds: Algorithm 1's defaults except that the unseen wall
is projected at the width measured in the scan, and pairs up to 3 m wide are visible
track. The public F1TENTH tracks are ~2.45 m wide between their walls, right at the
author's ``w_max`` of 2.5 m: pairs then flicker between visible and not from one scan to
the next, the visible part of the map collapses to a metre in every other scan, and the
nominal 1.8 m projection moves the centre line sideways each time."""


@dataclass(frozen=True)
class LocalTwoStageConfig(SteerCapLimits, PlannerConfig):
    """Parameters of ``local-two-stage``: the paper author's values with his bugs fixed,
    and lmrace's choices for smooth commands (each marked with the author's value;
    ``configs/author.yaml`` restores them)."""

    kappa_bound: float = 0.8
    """Curvature bound of the QP (1/m)."""
    qp_ridge: float = 0.01
    """Tikhonov weight on |alpha|^2 in the QP (1/m^4): makes the solution unique on
    straights and conditions the problem for the first-order solver."""
    qp_solver: Literal["daqp", "osqp"] = "daqp"
    """Solver of the per-step QP: DAQP's dual active set (exact, flat time per step) or
    the cached, warm-started OSQP with its exact active-set step (see
    :mod:`lmrace.core.mincurv.solvers`)."""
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
    lookahead_const: float = 0.6
    """Constant part l_c of the pure-pursuit lookahead (m; the author's 0.3)."""
    lookahead_speed: float = 0.15
    """Speed gain l_s of the lookahead (s; the author's 1.6 v / 8 = 0.2). A path planned on
    a fresh local map moves a little every scan; pure pursuit's gain on that motion falls
    with the square of the lookahead, so a longer one steers more smoothly."""
    wheelbase: float = 0.33
    """Wheelbase of the pure-pursuit geometry (m)."""
    max_steer: float = 0.4
    """Steering command limit (rad)."""
    preview_const: float = 0.0
    """The speed command is the profile preview_const + preview_speed * v ahead of the car (m)."""
    preview_speed: float = 0.0
    """Speed gain of the speed-command preview distance (s)."""
    start_anchor: Literal["car", "car_position", "centreline"] = "car"
    """Where the path starts: at the car along its heading (``car``); at the car with the
    heading of the chord to the next node (``car_position``: pure pursuit then drives a
    tighter arc than the path has, which the profile does not see); or pinned to the first
    local centre point with the centre line's heading, ~1 m behind the car
    (``centreline``, the author's). The car pursues the path from wherever it is."""
    anchor_gap: float = 1.0
    """Centre-line nodes closer than this ahead of the car are dropped when the car is
    prepended, leaving the path room to turn from the car's heading (m)."""
    steer_cap_accel: float = 9.5
    """Lateral acceleration of the steering speed cap v <= sqrt(a L / tan|delta|) when
    ``steer_cap_share`` is None (m/s^2; 0 = off). The car may be off the path (joining
    it, or on the far side of a hairpin) and must be able to drive the arc pure pursuit
    commands. The arc is the kinematic one; the car understeers, so the lateral
    acceleration it really reaches at the cap is lower (the author's global planner:
    1.2 g = 11.77)."""
    steer_cap_share: float | None = 1.6
    """The steering cap's lateral acceleration as a share of the grip the profile assumes,
    share · mu · ay_max (-; None: ``steer_cap_accel``): 9.52 m/s² at mu 0.7, 8.16 at 0.6, so
    a planner told the road is slipperier also steers its arcs slower."""
    steer_cap_unclipped: bool = True
    """Cap on the steering pure pursuit asks for before the ``max_steer`` clip: where the
    path turns tighter than the car can steer, it slows until the arc it can steer is the
    one it needs (False: on the clipped command)."""
    speed_filter: float = 0.2
    """Time constant τ of the first-order filter on the speed command,
    v_k = v_k-1 + Δt / (τ + Δt) (v_raw - v_k-1) (s; 0 = off, the author's): it removes the
    scan-to-scan replanning from the command (see the module docstring)."""
    speed_filter_rise: float | None = 0.0
    """Time constant of the filter while the raw command is above the filtered one, when
    ``speed_filter`` > 0 (s; None: ``speed_filter``; 0: a rising command passes at once,
    within the headroom). A filtered rise delays every corner exit by about τ;
    ``benchmarks/local_planner_options.py`` ("speed_filter on rises too") races it."""
    headroom_grip: float | None = None
    """Lateral grip a_g of the headroom (m/s²; None: the steering cap's lateral
    acceleration, so none when the cap is off; 0: off): its acceleration is what the turn
    leaves of it, a_machine max(1 - v_0² tan|δ| / (L a_g), 0) on the arc the car steers
    (the profile's diamond, with a_g for the grip), instead of a_machine, so the car
    accelerates out of a corner as it unwinds the steering."""
    speed_headroom: float = 0.21
    """The speed command is at most v_0 + a_h * speed_headroom, v_0 the measured speed and
    a_h a_machine on a straight (``headroom_grip``) (s; 0 = off, the author's). The
    simulator's speed loop accelerates at
    k_p (v_cmd - v) with 1/k_p ≈ 0.21 s, so this headroom still asks for the motor's full
    acceleration, but a command that cannot be reached within a step (the free profile's
    v_max on a straight, a steering cap relaxing as the wheel straightens) no longer jumps
    ahead of the car and back."""
    curvature_window: float = 1.5
    """Chord window of the numerical curvature that feeds the speed profile (m; the global
    raceline's 2 flattens a hairpin near the end of a local map, see the module
    docstring)."""
    profile_curvature: Literal["numerical", "spline", "max"] = "numerical"
    """Curvature the speed profile brakes for: the path's ``numerical`` chord curvature
    over ``curvature_window`` (smooth, but it flattens a sharp bend near the car, where
    the path turns from the car's heading onto the racing line, and pure pursuit then
    drives an arc much tighter than the profile assumed); the QP's exact ``spline``
    curvature at the nodes; or the larger of the two at every node (``max``)."""
    min_fallback_length: float = 1.0
    """Shortest remainder of the previous plan that may still be followed (m)."""
    qp_retries: int = 2
    """Repairs of a failed QP before it counts as a failure (-; 0: none, the author's):
    a pinned heading freed, crossing corridor segments cut short on the inside of the bend
    (``LocalTwoStage._solve``)."""
    consistency_weight: float = 3.0
    """Weight w_c of the consistency term that keeps the new path near the previous one,
    moved by odometry (:mod:`lmrace.core.mincurv.prior`) (1/m⁴; 0 = off, the author's).
    A 1 cm move of a node then costs 3e-4, as much as a curvature of 0.017 1/m at it, so
    the path still follows a new map where its shape asks for it but no longer twitches
    by centimetres with each scan."""
    map_memory: bool = True
    """Extend each new local map with the part of the previous one beyond its end, moved
    by odometry, when the two agree (:mod:`lmrace.core.localmap_fusion`; False: every
    step plans on its own scan alone, the author's)."""
    width_memory: bool = True
    """Where a scan shows too little of both walls to measure the track's width (the
    entry of a hairpin), project the unseen wall at the width the last scan that could
    measured, instead of the nominal ``localmap.track_width`` (False: the nominal): the
    nominal 1.8 m on a 2.4 m track moved the centre line 0.3 m towards the outer wall for
    that one scan, and the path with it."""
    memory_tolerance: float = 0.4
    """Largest distance between the new map and the moved previous one where they
    overlap, beyond which the previous map is dropped (m)."""
    memory_max_heading: float = 0.5
    """Largest angle between their directions where the new map ends (rad)."""
    memory_max_length: float = 20.0
    """The extended centre line is cut at this length (m): ~50 QP nodes."""
    hidden_corner: float = 2.0
    """Length of the corner assumed beyond the map's end where the map ends turning, an
    arc of curvature ``end_kappa`` appended to the reference the QP plans on
    (:mod:`lmrace.core.localmap_horizon`) (m; 0 = off, the author's; ``lmrace frontier``
    uses 4 m on saturating tyres)."""
    hidden_corner_turn: float = 0.1
    """Heading change over the map's last ``TURN_WINDOW`` (2 m, in :mod:`.local_two_stage`)
    that says the map ends turning (rad)."""
    clearance_reach: float = 4.0
    """Nodes up to this far along the reference have their half-widths capped by the
    lateral distance of the scan points beside them, so the corridor stays clear of a
    wall's tip that the nodes' normals miss (:mod:`lmrace.core.localmap_clearance`) (m;
    0 = off, the author's)."""
    clearance_band: float = 0.3
    """A scan point is beside a node when it lies within this distance of the node along
    the reference (m)."""
    clearance_distance: float = 0.4
    """Lateral distance from a scan point beside a node that the path is kept at, at that
    node (m). The corridor's exclusion keeps ``path_exclusion`` / 2 from the walls the map
    measured, so the cap binds only where the scan shows a wall closer than the map's
    widths by more than the difference."""
    odometry: Literal["yaw_rate", "steer"] = "yaw_rate"
    """How the previous plan is moved into the new vehicle frame: by the measured yaw rate
    (the IMU) or by the kinematic bicycle on the last steering command."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "kappa_bound": (0.01, 10.0), "qp_ridge": (0.0, 100.0), "path_exclusion": (0.0, 5.0),
        "end_kappa": (0.01, 10.0), "lookahead_const": (0.01, 20.0),
        "lookahead_speed": (0.0, 5.0), "wheelbase": (0.05, 5.0), "max_steer": (0.01, 1.5),
        "preview_const": (0.0, 20.0), "preview_speed": (0.0, 5.0), "anchor_gap": (0.0, 10.0),
        "steer_cap_accel": (0.0, 100.0), "curvature_window": (0.1, 50.0),
        "min_fallback_length": (0.0, 50.0), "consistency_weight": (0.0, 100.0),
        "speed_headroom": (0.0, 10.0), "speed_filter": (0.0, 10.0),
        "speed_filter_rise": (0.0, 10.0), "headroom_grip": (0.0, 100.0),
        "memory_tolerance": (0.01, 10.0), "hidden_corner": (0.0, 20.0),
        "hidden_corner_turn": (0.0, 3.1), "clearance_reach": (0.0, 50.0),
        "clearance_band": (0.01, 5.0), "clearance_distance": (0.0, 2.5),
        "memory_max_heading": (0.01, 3.1), "memory_max_length": (1.0, 100.0),
        "qp_retries": (0, 10),
    }  # fmt: skip
    """Sensible ranges (checked by the configuration loader)."""
    localmap: LocalMapParams = field(default_factory=lambda: PLANNER_LOCALMAP)
    """Parameters of the local-map extraction (:data:`PLANNER_LOCALMAP`)."""

    def __post_init__(self) -> None:
        positive = (
            "kappa_bound",
            "end_kappa",
            "lookahead_const",
            "wheelbase",
            "max_steer",
            "curvature_window",
            "clearance_band",
        )
        bad = self.check_limits()
        bad += [f"{name} must be > 0" for name in positive if not getattr(self, name) > 0]
        non_negative = ("path_exclusion", "preview_const", "preview_speed", "qp_ridge",
                        "anchor_gap", "lookahead_speed", "steer_cap_accel",
                        "min_fallback_length", "consistency_weight",
                        "speed_headroom", "speed_filter", "clearance_reach",
                        "clearance_distance", "speed_filter_rise", "headroom_grip")  # fmt: skip
        bad += [f"{name} must be >= 0" for name in non_negative  # the last two may be None
                if getattr(self, name) is not None and not getattr(self, name) >= 0]  # fmt: skip
        if bad:
            raise ValueError("; ".join(bad))
        if self.start_speed == "measured" and self.preview_const <= 0:
            raise ValueError(
                "start_speed=measured needs preview_const > 0: the profile at the car is the "
                "measured speed, so a command read there never leaves a standstill"
            )
