"""Follow-The-Gap (``ftg``): a mapless, reactive planner that sees only the scan and speed.

Derivation
----------
Sezer & Gokasan's Follow the Gap Method ("A novel obstacle avoidance algorithm: 'Follow
the Gap Method'", Robotics and Autonomous Systems, 2012; ``sezer2012novel`` in the paper)
steers a robot into the *free space between obstacles* instead of pushing it away from
obstacles with artificial potentials. From the robot, every obstacle blocks a cone of
headings; what is left over are *gaps*, cones of headings along which the robot can
drive. The method picks the largest gap, aims inside it (the original at the gap's
centre, blended with a goal direction; a racing car has no goal point, so the F1TENTH
variant aims at the deepest direction instead) and steers towards that heading. The
F1TENTH variant used by the paper's author (and re-built here) works directly on the
beams of a 2D LiDAR:

1. **Field of view.** Keep the beams whose true angle θ_i (``LidarConfig.angles()``: 1080
   beams over 4.7 rad, beam 0 rightmost at -2.35 rad) satisfies |θ_i| <= ``view_half_angle``.
   The rear-facing beams can never be driven towards. The default 1.762 rad keeps beams
   135..944, i.e. exactly the author's "discard 135 beams at each end".
2. **Pre-processing.** Non-finite ranges are sanitised (NaN and +inf mean "no return" and
   become ``max_range``; -inf and negatives become 0). Ranges are clipped to
   [0, ``max_range``] and smoothed with a centred moving average of ``smoothing_beams``
   beams, computed with cumulative sums and normalised by the number of beams actually in
   the window (so the end beams are not biased towards 0). The author smooths first and
   clips second, which lets a 30 m "no hit" inflate its neighbours; we clip first.
3. **Safety bubble.** The nearest processed point c (distance d) is the most urgent
   obstacle. All beams within a half-width of ``n_b`` beams of c are set to "obstacle",
   with ``n_b`` = round(max(``bubble_angle``, asin(min(1, ``bubble_radius`` / d))) / Δ), Δ
   the *true* beam increment (4.7 / 1079 rad). ``bubble_angle`` is the author's fixed
   width (160 beams = 0.697 rad); ``bubble_radius`` > 0 adds a disc of that radius in metres
   around the nearest point: asin(R/d) is the half-angle of the cone of rays passing within
   R of it, so the bubble grows as the car nears the obstacle (the whole half-plane at
   d <= R) and shrinks when it is far. The default keeps the author's fixed width
   (``bubble_radius`` = 0); the author's bubble is also one beam lopsided ([c-160, c+160)),
   ours is symmetric.
4. **Gaps.** A beam is free if its processed range exceeds ``obstacle_range`` and it is
   outside the bubble (Sezer & Gokasan's obstacle threshold; the author used 0, so only
   the bubble made obstacles and an all-close scan had "gaps" of 0.2 m). Gaps are the
   maximal runs of free beams, found in one pass with ``np.diff`` on the padded mask; runs
   narrower than ``min_gap_angle`` are discarded.
5. **Best gap.** ⚠ The author scanned the gaps from the leftmost and took the first wide
   enough one, so the car always passed the nearest obstacle on its left when it could,
   even when the track continued to the right. We pick the gap with the largest free
   *area*, Σ r_i² Δ/2 (the area of the fan of its beams' sectors): a wide, deep opening beats a
   narrow one or a wide but shallow one (a wall receding sideways). ``gap_rule`` can also
   be ``widest`` (most beams), ``deepest`` (largest single range) or ``leftmost`` (the
   author's behaviour, for comparison).
6. **Target point.** Inside the chosen gap, take a moving average of ``best_point_window``
   (0.35 rad, the author's 80 beams) with the beams outside the gap counting as 0, and aim
   at its maximum: the deepest direction, pulled away from the gap's edges. ⚠ The author
   convolved the gap in numpy's ``same`` mode, which returns max(len(gap), 80) values, so
   for a gap shorter than 80 beams the target could fall outside the gap (into the
   bubble); our argmax runs over the gap's own beams only. When several windows tie (a
   plateau of clipped ``max_range`` beams in open space), we aim at the centre of the
   first tied run instead of its rightmost end, which would bias the car to the right.
7. **Steering.** δ = clip(``steering_gain`` · θ_b, ±``max_steer``) with θ_b the *true*
   angle of the target beam. ⚠ The author computed the bearing as (b - 405)·2π/1080 —
   the increment of a 360° scan, 1.336× the true 0.004356 rad — and halved it. We use the
   true angle and fold the factor into the gain: 0.5 · (2π/1080) / (4.7/1079) = 0.6678,
   which reproduces the author's steering (his thresholds on δ keep their meaning) except
   for a 0.0015 rad offset: his zero bearing, kept beam 405, is really at +0.0022 rad.
8. **Speed.** From the steering. Default (``lateral_accel`` > 0): the speed at which the
   commanded arc (curvature tan|δ|/L) has the lateral acceleration a, v = sqrt(a L/tan|δ|),
   clipped to [v_floor, ``fast_speed``]; a = 11.53 m/s² is the author's corner
   speed (3 m/s) at full lock (0.4 rad), so this is his rule made continuous. The floor
   scales with the knob, v_floor = ``corner_speed`` · sqrt(min(a / 11.53, 1)): the same
   arc at the lower lateral acceleration, so a gentler setting is gentler in the tightest
   turns too (a fixed 3 m/s floor is 11.5 m/s² at full lock, beyond a real road's grip). With
   ``lateral_accel: 0``, the author's steps: ``corner_speed`` (3 m/s) when
   |δ| > ``corner_steer_angle`` (0.174 rad), ``fast_speed`` when |δ| <= ``fast_steer_angle``,
   ``straight_speed`` (5 m/s) otherwise (the author's fast and straight speeds are both
   5 m/s, so his middle threshold does nothing by default).
9. **No gap.** ⚠ The author's gap search returned nothing and the planner crashed. We
   treat the whole view as one gap (step 6 without bubble or obstacle threshold, so the
   car aims at the most open direction; straight ahead for a uniform scan), drive at
   ``no_gap_speed`` and count the step in ``stats()["no_gap_steps"]``.

The work per step is a fixed number of vectorised numpy calls on ~810 beams (no Python
loop over beams or gaps); see ``benchmarks/bench_ftg.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from lmrace.core.config import PlannerConfig
from lmrace.core.control import steer_speed_cap
from lmrace.core.planners.base import Action, PlannerContext, PlannerSpec, ScanObservation
from lmrace.core.timing import NULL_TIMERS, Timers

GapRule = Literal["area", "widest", "deepest", "leftmost"]

AUTHOR_CORNER_ACCEL = 11.53
"""Lateral acceleration of the author's corner speed at full lock, 3**2 tan(0.4) / 0.33
(m/s^2): the ``lateral_accel`` at which the ``corner_speed`` floor is the author's."""


@dataclass(frozen=True)
class FTGConfig(PlannerConfig):
    """Parameters of Follow-The-Gap. Defaults reproduce the author's ``FollowTheGap.yaml``
    behaviour, with his bugs fixed (see the module docstring); ``configs/author.yaml``
    restores his rules.
    """

    view_half_angle: float = 1.762
    """Keep the beams with |angle| <= this (rad); 1.762 keeps the author's 810 central beams."""
    max_range: float = 10.0
    """Ranges are clipped to [0, max_range] (m); NaN and +inf also become max_range."""
    smoothing_beams: int = 3
    """Width of the centred moving average applied to the ranges (beams, >= 1; 1 = off)."""
    bubble_angle: float = 0.697
    """Half-width of the safety bubble around the nearest point (rad); the author's 160 beams."""
    bubble_radius: float = 0.0
    """Radius of a disc around the nearest point whose cone, asin(R/d), the bubble must cover
    too (m); 0 = off, leaving the fixed ``bubble_angle`` (the author's behaviour)."""
    obstacle_range: float = 0.3
    """Beams with a processed range <= this are obstacles, not gap (m)."""
    min_gap_angle: float = 0.026
    """Gaps narrower than this are ignored (rad); 0.026 = 6 beams, the author's "> 5 beams"."""
    gap_rule: GapRule = "area"
    """Which gap to follow: ``area`` (largest sum of r^2 Δ/2), ``widest`` (most beams),
    ``deepest`` (largest range) or ``leftmost`` (the author's first-from-the-left, a bug)."""
    best_point_window: float = 0.3485
    """Width of the moving average inside the gap whose maximum is the target (rad); 80 beams."""
    max_steer: float = 0.4
    """Steering command limit (rad)."""
    steering_gain: float = 0.6678
    """Steering angle per radian of target bearing (-); 0.6678 = the author's 1/2 times his
    1.336x over-estimated beam increment, so his steering is reproduced with true angles."""
    corner_steer_angle: float = 0.174
    """Above this |steer| the car drives at ``corner_speed`` (rad)."""
    fast_steer_angle: float = 0.0785
    """At or below this |steer| the car drives at ``fast_speed`` (rad)."""
    corner_speed: float = 3.0
    """Speed when |steer| > ``corner_steer_angle`` (m/s)."""
    straight_speed: float = 5.0
    """Speed when ``fast_steer_angle`` < |steer| <= ``corner_steer_angle`` (m/s)."""
    fast_speed: float = 5.0
    """Speed when |steer| <= ``fast_steer_angle`` (m/s)."""
    no_gap_speed: float = 1.0
    """Speed when no gap exists (m/s); the steering then aims at the most open direction."""
    lateral_accel: float = AUTHOR_CORNER_ACCEL
    """If > 0, replaces the three-step speed rule by a continuous one: the speed at which
    the commanded steering arc has this lateral acceleration, v = sqrt(a L / tan|δ|),
    clipped to [corner_speed * sqrt(min(a / 11.53, 1)), fast_speed] (m/s^2; 0 = the
    author's step rule): below the default the floor scales with it. The default
    is the lateral acceleration of the author's own corner speed at full steering lock
    (3 m/s at |δ| = 0.4 rad: 9 tan(0.4) / 0.33 = 11.53 m/s^2), so the car still takes the
    tightest turns at 3 m/s but no longer drops from 5 to 3 m/s at |δ| = 0.174 rad."""
    wheelbase: float = 0.33
    """Wheelbase L of the continuous speed rule (m)."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "view_half_angle": (0.05, math.pi), "max_range": (0.5, 200.0),
        "smoothing_beams": (1, 1000), "bubble_angle": (0.0, math.pi),
        "bubble_radius": (0.0, 10.0), "obstacle_range": (0.0, 200.0),
        "min_gap_angle": (0.0, math.pi), "best_point_window": (0.0, math.pi),
        "max_steer": (0.01, 1.5), "steering_gain": (0.0, 10.0),
        "corner_steer_angle": (0.0, 1.5), "fast_steer_angle": (0.0, 1.5),
        "corner_speed": (0.0, 20.0), "straight_speed": (0.0, 20.0), "fast_speed": (0.0, 20.0),
        "no_gap_speed": (0.0, 20.0), "lateral_accel": (0.0, 100.0), "wheelbase": (0.05, 5.0),
    }  # fmt: skip
    """Sensible ranges (checked by the configuration loader)."""

    def __post_init__(self) -> None:
        positive = ("view_half_angle", "max_range", "max_steer", "best_point_window")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        non_negative = (
            "bubble_angle", "bubble_radius", "obstacle_range", "min_gap_angle",
            "steering_gain", "corner_steer_angle", "fast_steer_angle", "corner_speed",
            "straight_speed", "fast_speed", "no_gap_speed", "lateral_accel", "wheelbase",
        )  # fmt: skip
        for name in non_negative:
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.smoothing_beams < 1:
            raise ValueError(f"smoothing_beams must be >= 1, got {self.smoothing_beams}")
        if self.obstacle_range >= self.max_range:
            raise ValueError("obstacle_range must be < max_range")


class FollowTheGap:
    """The ``ftg`` planner: scan -> (steer, speed). See the module docstring."""

    needs_map: ClassVar[bool] = False

    def __init__(self, cfg: FTGConfig, angles: np.ndarray, timers: Timers = NULL_TIMERS):
        """Precompute everything that depends only on the configuration.

        Args:
            cfg: the planner parameters.
            angles: (num_beams,) true beam angles, rad, beam 0 rightmost.
            timers: ``plan`` is timed under "planning".
        """
        self.cfg = cfg
        self._timers = timers
        angles = np.asarray(angles, dtype=float)
        if angles.ndim != 1 or angles.size < 2:
            raise ValueError("need at least two beam angles")
        self.num_beams = int(angles.size)
        self.increment = float((angles[-1] - angles[0]) / (angles.size - 1))
        keep = np.flatnonzero(np.abs(angles) <= cfg.view_half_angle + 1e-9)
        if keep.size < 2:
            raise ValueError("view_half_angle keeps fewer than two beams")
        self._lo, self._hi = int(keep[0]), int(keep[-1]) + 1
        self.angles = angles[self._lo : self._hi].copy()
        n = self.angles.size
        self._n = n
        inc = self.increment

        # step 2: centred moving average with per-beam normalisation (cumulative sums)
        k = min(cfg.smoothing_beams, n)
        self._smooth = k > 1
        idx = np.arange(n)
        self._sm_lo = np.clip(idx - k // 2, 0, n)
        self._sm_hi = np.clip(idx - k // 2 + k, 0, n)
        self._sm_inv_count = 1.0 / (self._sm_hi - self._sm_lo)
        self._cs = np.zeros(n + 1)
        self._r = np.empty(n)
        self._proc = np.empty(n)

        # steps 3-4: bubble and gaps
        self._bubble_beams = int(round(cfg.bubble_angle / inc))
        self._mask = np.zeros(n + 2, dtype=bool)  # padded with False at both ends
        self._min_gap_beams = max(1, int(round(cfg.min_gap_angle / inc)))

        # step 6: best-point window
        self._bp_k = max(1, int(round(cfg.best_point_window / inc)))
        self._bp_h = self._bp_k // 2

        self._no_gap_steps = 0
        self.last_gap: tuple[int, int] | None = None
        """Kept-beam index range [start, end) of the gap followed at the last step."""
        self.last_target: int = -1
        """Kept-beam index of the last target (``angles[last_target]`` is its bearing)."""

    # ------------------------------------------------------------------ protocol

    def reset(self) -> None:
        """Clear the per-lap counters."""
        self._no_gap_steps = 0
        self.last_gap = None
        self.last_target = -1

    def stats(self) -> dict[str, int]:
        """``{"no_gap_steps": steps of this lap at which no gap existed}``."""
        return {"no_gap_steps": self._no_gap_steps}

    def plan(self, obs: ScanObservation) -> Action:
        """Return the steering and speed command for one scan."""
        with self._timers.section("planning"):
            return self._plan(obs.scan)

    # ------------------------------------------------------------------ algorithm

    def _preprocess(self, scan: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        scan = np.asarray(scan)
        if scan.shape != (self.num_beams,):
            raise ValueError(f"scan has shape {scan.shape}, expected ({self.num_beams},)")
        r = self._r
        # fmin ignores NaN (NaN -> max_range), +inf -> max_range; fmax sends -inf, < 0 to 0
        np.fmin(scan[self._lo : self._hi], cfg.max_range, out=r)
        np.fmax(r, 0.0, out=r)
        if not self._smooth:
            return r
        cs = self._cs
        np.add.accumulate(r, out=cs[1:])
        proc = self._proc
        np.subtract(cs[self._sm_hi], cs[self._sm_lo], out=proc)
        proc *= self._sm_inv_count
        return proc

    def _plan(self, scan: np.ndarray) -> Action:
        cfg = self.cfg
        r = self._preprocess(scan)
        n = self._n

        # 3. safety bubble around the nearest point
        c = int(r.argmin())
        nb = self._bubble_beams
        if cfg.bubble_radius > 0.0:
            d = float(r[c])
            half = math.pi / 2 if d <= cfg.bubble_radius else math.asin(cfg.bubble_radius / d)
            nb = max(nb, int(round(half / self.increment)))

        # 4. gaps: runs of free beams. The edges are np.diff of the False-padded boolean
        # mask, written out as not_equal of its shifted views (np.diff's Python wrapper
        # costs more than the work); they alternate start, end.
        mask = self._mask
        np.greater(r, cfg.obstacle_range, out=mask[1:-1])
        mask[1 + max(0, c - nb) : 2 + min(n - 1, c + nb)] = False
        edges = np.not_equal(mask[1:], mask[:-1]).nonzero()[0]
        starts, ends = edges[0::2], edges[1::2]  # gap = kept beams [start, end)
        widths = ends - starts
        ok = widths >= self._min_gap_beams
        n_ok = int(np.count_nonzero(ok))
        if n_ok == 0:
            return self._no_gap(r)
        if n_ok == 1:  # the usual case: one gap beside the bubble, nothing to choose
            g = int(ok.argmax())
            return self._follow(r, int(starts[g]), int(ends[g]))

        # 5. the best gap
        rule = cfg.gap_rule
        if rule == "area":
            cs = self._cs
            np.add.accumulate(r * r, out=cs[1:])
            score = cs[ends] - cs[starts]
        elif rule == "widest":
            score = widths.astype(float)
        elif rule == "deepest":
            # zero outside the gaps, so the max over [start_i, start_i+1) is gap i's own
            score = np.maximum.reduceat(r * mask[1:-1], starts)
        else:  # leftmost: the author's rule
            g = int(np.flatnonzero(ok)[-1])
            return self._follow(r, int(starts[g]), int(ends[g]))
        score = np.where(ok, score, -1.0)
        g = int(score.argmax())
        return self._follow(r, int(starts[g]), int(ends[g]))

    def _target(self, r: np.ndarray, s: int, e: int) -> int:
        """Step 6: the kept-beam index of the smoothed maximum inside the gap [s, e)."""
        length = e - s
        k, h = self._bp_k, self._bp_h
        # zero-padded moving sum over the gap alone: z[i + k] - z[i] sums gap beams
        # [i - h, i - h + k), beams outside the gap counting as 0
        z = np.zeros(length + k + 1)
        z[h + 1 : h + 1 + length] = r[s:e]
        np.add.accumulate(z, out=z)
        sums = z[k : k + length] - z[:length]
        # windows within 1 um (mean range) of the best tie: aim at the middle of the
        # first run of them, not at its right end
        near = sums >= sums.max() - 1e-6 * k
        i0 = int(near.argmax())
        rest = near[i0:]
        run = int(rest.argmin()) or rest.size  # rest[0] is True: 0 means all are tied
        return s + i0 + (run - 1) // 2

    def _follow(self, r: np.ndarray, s: int, e: int) -> Action:
        """Steps 6-8: aim at the target inside the gap [s, e) and command it."""
        b = self._target(r, s, e)
        self.last_gap = (s, e)
        self.last_target = b
        steer = self._steer(float(self.angles[b]))
        return Action(steer=steer, speed=self._speed(steer))

    def _no_gap(self, r: np.ndarray) -> Action:
        """Step 9: aim at the most open direction of the whole view, slowly."""
        self._no_gap_steps += 1
        b = self._target(r, 0, self._n)
        self.last_gap = None
        self.last_target = b
        steer = self._steer(float(self.angles[b]))
        return Action(steer=steer, speed=float(self.cfg.no_gap_speed))

    def _steer(self, bearing: float) -> float:
        limit = self.cfg.max_steer
        return max(-limit, min(limit, self.cfg.steering_gain * bearing))

    def _speed(self, steer: float) -> float:
        cfg = self.cfg
        a = abs(steer)
        if cfg.lateral_accel > 0.0:
            v = steer_speed_cap(a, cfg.lateral_accel, cfg.wheelbase)
            v = min(max(v, corner_floor(cfg.corner_speed, cfg.lateral_accel)), cfg.fast_speed)
        elif a > cfg.corner_steer_angle:
            v = cfg.corner_speed
        elif a > cfg.fast_steer_angle:
            v = cfg.straight_speed
        else:
            v = cfg.fast_speed
        return float(v)


def corner_floor(corner_speed: float, lateral_accel: float) -> float:
    """Lowest speed of the continuous speed rule (m/s): ``corner_speed`` (m/s) at or above
    :data:`AUTHOR_CORNER_ACCEL`, else scaled by sqrt(lateral_accel / AUTHOR_CORNER_ACCEL)
    (m/s^2), the speed of the same arc at the lower lateral acceleration."""
    if lateral_accel >= AUTHOR_CORNER_ACCEL:
        return corner_speed
    return corner_speed * math.sqrt(lateral_accel / AUTHOR_CORNER_ACCEL)


def _factory(ctx: PlannerContext) -> FollowTheGap:
    """Build from the run configuration's lidar (beam angles) and planner sections."""
    return FollowTheGap(ctx.config.planner, ctx.beam_angles, ctx.timers)  # type: ignore[arg-type]


SPEC = PlannerSpec(
    name="ftg",
    planner_cls=FollowTheGap,
    config_cls=FTGConfig,
    factory=_factory,
    summary="Follow-The-Gap (mapless, reactive)",
)
