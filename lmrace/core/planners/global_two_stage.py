"""Planner ``global-two-stage``: an offline raceline tracked by pure pursuit (the paper's
"global two-stage" planner).

1. **Offline raceline** (once per track and parameter set): the minimum-curvature path and
   its minimum-time speed profile from :func:`lmrace.core.trajopt.compute_raceline`, with
   the author's global settings: centre line smoothed, nominal ±1.0 m corridor shrunk by
   1.1/2 m, κ bound 1.0, 0.2 m spacing, μ = ``mu`` (0.7, the paper's ``mu70`` set), ggv
   a_x = a_y = 8.5 m/s² scaled by μ, motor 8.5 m/s², v_max 8 m/s; the project's consistent
   QP cost and a periodic speed profile. It is cached on disk as ``.npz``, keyed by a
   SHA-256 of the track's points and widths, every raceline parameter and
   :data:`RACELINE_VERSION`, in ``planner.cache_dir`` (default: the user cache folder's
   ``racelines``).
2. **Joining.** Every lap starts at rest on the centre line, up to 0.45 m beside the
   raceline. After a reset the car first tracks an open path from its position that
   blends into the raceline over ``join_distance`` (offset × ½(1 + cos(π d/D)) along the
   raceline), then switches to the raceline.
3. **Localisation** (``localisation``): ``true``, the simulator's pose, or ``pf``, the
   estimate of a particle filter on the scan and odometry (:mod:`lmrace.core.localisation`
   through :mod:`lmrace.core.planners.pose`, parameters in ``planner.pf``), the paper's
   "full stack". The filter is told only each lap's start pose, as the paper's was; it
   runs under the timer section ``localisation``, and each lap reports its position error
   (``pf_err_mean_m``, ``pf_err_p99_m``, ``pf_err_max_m``, through :meth:`metrics`) and
   its re-initialisations (``pf_reinits``).
4. **Tracking** of that pose: pure pursuit (:mod:`lmrace.core.control`) with
   the lookahead l_d = 0.6 + 0.0875 v (the author's ART values 0.6 + 0.7 v/8), steering
   clipped to ±0.4 rad, speed = the profile at the nearest raceline point or, where the
   profile rises, where the car will be ``speed_preview`` seconds later (a feed-forward
   for the lag of the car's speed loop: 1/k_p = v_max / (10 a_max) = 0.21 s in the
   simulator); capped by the steering speed cap √(a L / tan|δ|), by default with the
   author's a = 1.2 g (:func:`lmrace.core.control.steer_speed_cap`; ``steer_cap_share``
   replaces it, ``steer_cap_accel=null`` or 0 turns it off): where the car is off its
   line (the particle filter's error in a chicane) pure pursuit steers an arc far tighter
   than the raceline's, and without the cap the car drives it at the raceline's speed.

If the raceline QP fails on a track (a :class:`~lmrace.core.trajopt.TrajoptError`), the
planner falls back to the centre line (resampled) with its own speed profile and reports
``raceline_fallback = 1`` in its per-lap stats.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from lmrace.core.config import PlannerConfig
from lmrace.core.control import PurePursuit, PurePursuitParams
from lmrace.core.grid import OccupancyGrid
from lmrace.core.paths import user_cache_dir
from lmrace.core.planners.base import Action, MapObservation, PlannerContext, PlannerSpec
from lmrace.core.planners.pose import (
    LocalisationOptions,
    LocalisationSnapshot,
    PoseSource,
    TruePose,
    make_pose_source,
)
from lmrace.core.speed import SteerCapLimits
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.core.track import Track
from lmrace.core.trajopt import (
    MinCurvParams,
    Raceline,
    RacelineParams,
    TrajoptError,
    compute_raceline,
    numerical_heading_curvature,
    speed_profile,
)

RACELINE_VERSION = 2
"""Bumped whenever the raceline pipeline changes its output: old cache files are ignored."""
MAX_WALL_MARGIN = 2.0
"""Largest sensible ``wall_margin`` (m): more than any track's half-width."""
CACHE_SUBDIR = "racelines"
"""Folder of the raceline cache inside the user cache folder."""


@dataclass(frozen=True)
class GlobalTwoStageConfig(SteerCapLimits, LocalisationOptions, PlannerConfig):
    """Parameters of ``global-two-stage`` (the paper author's global values by default)."""

    mu: float = 0.7
    """Friction coefficient the raceline's speed profile assumes (paper: 0.7) (-)."""
    dyn_model_exp: float = 1.0
    """Combined-slip exponent: 1 diamond (author), 2 friction ellipse (-)."""
    vehicle_width: float = 1.1
    """Corridor exclusion, half on each side (author's vehicle_width) (m)."""
    half_width: float | None = 1.0
    """Nominal corridor half-width around the raw centre line (author); None: file widths (m)."""
    wall_margin: float | None = RacelineParams.wall_margin
    """Least distance of the raceline from the map's walls (m; None: widths alone, the
    author's); see :attr:`lmrace.core.trajopt.RacelineParams.wall_margin`."""
    kappa_bound: float | None = 1.0
    """Curvature bound of the raceline QP (1/m)."""
    spacing: float = 0.2
    """Raceline point spacing (m)."""
    smoothing: Literal["mincurv", "none"] = "mincurv"
    """Centre-line smoothing before the raceline QP."""
    smoothing_band: float = 0.2
    """Half-width of the smoothing band around the raw centre line (m)."""
    cost_form: Literal["consistent", "tph"] = "consistent"
    """QP cost: the linearised Σκ² (consistent) or TPH's code (tph)."""
    iterations: int = 1
    """Raceline QP solves with re-linearisation (1: the plain method) (-)."""
    curvature: Literal["numerical", "spline"] = "numerical"
    """Curvature of the speed profile: author's 1 m / 2 m chords, or the exact spline."""
    profile: Literal["closed", "open"] = "closed"
    """Periodic speed profile (closed) or the author's open estimate from v_max."""
    lookahead_const: float = 0.6
    """Constant part l_c of the lookahead (m)."""
    lookahead_speed: float = 0.0875
    """Speed gain l_s of the lookahead, 0.7 / v_max (s)."""
    wheelbase: float = 0.33
    """Wheelbase of the pure-pursuit geometry (m)."""
    max_steer: float = 0.4
    """Steering command clip (rad)."""
    steer_cap_accel: float | None = 11.772
    """Lateral acceleration a of the steering speed cap √(a L / tan|δ|), applied for
    |δ| ≥ 0.03 rad (m/s²; the author's ART value, 1.2 g); None or 0: off."""
    offset_gain: float = 0.0
    """Lookahead at least this times the distance to the raceline (0: the plain law) (-)."""
    join_distance: float = 4.0
    """A lap starts at rest on the centre line, up to 0.45 m beside the raceline; the car
    first tracks a path that blends from its offset into the raceline over this distance
    (cosine weight), then the raceline (0: steer straight onto the raceline, which hits
    the wall on aut's first lap) (m)."""
    join_min_offset: float = 0.05
    """No blend when the car starts closer than this to the raceline (m)."""
    speed_preview: float = 0.21
    """Where the profile rises, command it where the car will be this much later (s):
    the simulator's speed loop lags by 1/k_p = v_max / (10 a_max) = 20 / 95.1 = 0.21 s when
    accelerating, so the car then follows the planned acceleration (author: 0, which
    loses ~4 % against the plan)."""
    cache_dir: str | None = None
    """Raceline cache folder; None: platformdirs.user_cache_dir("lmrace")/racelines."""

    def __post_init__(self) -> None:
        problems = self.check_limits() + self.check_localisation()
        if self.lookahead_const <= 0 or self.wheelbase <= 0:
            problems.append("lookahead_const and wheelbase must be > 0")
        if self.wall_margin is not None and not 0.0 <= self.wall_margin <= MAX_WALL_MARGIN:
            problems.append(f"wall_margin must be in [0, {MAX_WALL_MARGIN}] m or null")
        if self.steer_cap_accel is not None and not 0.0 <= self.steer_cap_accel <= 100.0:
            problems.append("steer_cap_accel must be in [0, 100] m/s^2 (0 or null: off)")
        if problems:
            raise ValueError("; ".join(problems))

    def raceline_params(self) -> RacelineParams:
        """The raceline pipeline parameters these settings select."""
        return RacelineParams(
            spacing=self.spacing,
            smoothing=self.smoothing,
            smoothing_band=self.smoothing_band,
            half_width=self.half_width,
            vehicle_width=self.vehicle_width,
            wall_margin=self.wall_margin,
            kappa_bound=self.kappa_bound,
            mincurv=MinCurvParams(cost_form=self.cost_form, iterations=self.iterations),
            curvature=self.curvature,
            profile=self.profile,
            speed=self.speed_params(exponent=self.dyn_model_exp),
        )

    def pursuit_params(self) -> PurePursuitParams:
        """The pure-pursuit parameters these settings select."""
        return PurePursuitParams(
            l_c=self.lookahead_const,
            l_s=self.lookahead_speed,
            wheelbase=self.wheelbase,
            max_steer=self.max_steer,
            cap_accel=self.steer_cap_of(self.steer_cap_accel) or None,
            offset_gain=self.offset_gain,
            speed_preview=self.speed_preview,
        )


def raceline_key(
    track: Track, params: RacelineParams, grid: OccupancyGrid | None = None
) -> str:
    """SHA-256 (hex) of the track's points and widths, the parameters, the version and,
    when the corridor is cut to it, the grid (its cells, resolution and origin)."""
    digest = hashlib.sha256()
    digest.update(f"lmrace-raceline-v{RACELINE_VERSION}".encode())
    digest.update(np.ascontiguousarray(track.points, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(track.widths, dtype="<f8").tobytes())
    digest.update(json.dumps(asdict(params), sort_keys=True).encode())
    if grid is not None and params.wall_margin is not None:
        digest.update(np.packbits(grid.occupied).tobytes())
        digest.update(np.array([grid.resolution, *grid.origin], dtype="<f8").tobytes())
    return digest.hexdigest()


def _cache_file(
    cache_dir: Path, track: Track, params: RacelineParams, grid: OccupancyGrid | None
) -> Path:
    safe = "".join(c if c.isalnum() else "_" for c in (track.name or "track"))
    return cache_dir / f"{safe}_{raceline_key(track, params, grid)[:20]}.npz"


def _centreline_fallback(track: Track, params: RacelineParams) -> Raceline:
    """The centre line itself with its speed profile (used when the QP fails)."""
    path = track.resample(params.spacing)
    pts = path.points
    psi, kappa = numerical_heading_curvature(pts, True, params.psi_window, params.kappa_window)
    seg = np.diff(np.vstack([pts, pts[:1]]), axis=0)
    ds = np.hypot(seg[:, 0], seg[:, 1])
    prof = speed_profile(kappa, ds, params.speed, closed=True)
    open_prof = speed_profile(
        kappa, ds[:-1], params.speed, closed=False, v_start=params.speed.v_max
    )
    return Raceline(
        s=np.concatenate([[0.0], np.cumsum(ds)])[:-1],
        points=pts,
        psi=psi,
        kappa=kappa,
        v=prof.v,
        a_x=prof.a_x,
        length=float(ds.sum()),
        lap_time=prof.lap_time,
        lap_time_closed=prof.lap_time,
        lap_time_open=open_prof.lap_time,
        speed=params.speed,
    )


def load_or_compute_raceline(
    track: Track,
    params: RacelineParams,
    cache_dir: Path | None,
    grid: OccupancyGrid | None = None,
) -> tuple[Raceline, bool, bool]:
    """The raceline of ``track``, from the cache when possible.

    Args:
        track: the track.
        params: the pipeline parameters.
        cache_dir: cache folder, or None for no caching.
        grid: the track's map, to which the corridor is cut (``params.wall_margin``).

    Returns:
        (raceline, from_cache, fallback): ``fallback`` when the QP failed and the centre
        line is used instead (not cached).
    """
    target = _cache_file(cache_dir, track, params, grid) if cache_dir is not None else None
    if target is not None and target.is_file():
        try:
            with np.load(target) as data:
                return Raceline.from_arrays(data), True, False
        except (OSError, KeyError, ValueError):
            pass  # unreadable or from another version: recompute and overwrite
    try:
        raceline = compute_raceline(track, params, grid)
    except TrajoptError:
        return _centreline_fallback(track, params), False, True
    if target is not None:
        from lmrace.core.io import atomic_path

        try:
            with atomic_path(target) as tmp:
                np.savez(tmp, **raceline.to_arrays())
        except OSError:
            pass  # a read-only cache only costs the recomputation next time
    return raceline, False, False


class GlobalTwoStage:
    """Pure pursuit on the offline raceline of the known track, with the pose of ``localiser``
    (default: the observed, true pose)."""

    needs_map: ClassVar[bool] = True

    def __init__(
        self,
        config: GlobalTwoStageConfig,
        track: Track,
        timers: Timers = NULL_TIMERS,
        cache_dir: Path | None = None,
        localiser: PoseSource | None = None,
        grid: OccupancyGrid | None = None,
    ) -> None:
        """``grid``: the track's map, which the raceline keeps ``wall_margin`` from (None:
        the widths alone)."""
        self.config = config
        self.track = track
        self.timers = timers
        self.localiser: PoseSource = TruePose() if localiser is None else localiser
        with timers.section("raceline"):
            raceline, cached, fallback = load_or_compute_raceline(
                track, config.raceline_params(), cache_dir, grid
            )
        self.raceline = raceline
        self.from_cache = cached
        self.fallback = fallback
        self.pursuit = PurePursuit(
            raceline.points, raceline.v, config.pursuit_params(), closed=True
        )
        self.reset()

    def reset(self) -> None:
        self.localiser.reset()
        self.pursuit.reset()
        self._join: PurePursuit | None = None
        self._join_end = 0
        self._fresh = True

    def _start_join(self, pose: np.ndarray) -> None:
        """Track a blend from the car's side offset into the raceline first (see the docs)."""
        cfg = self.config
        self._fresh = False
        self._join = None
        if cfg.join_distance <= 0.0:
            return
        rl = self.raceline
        i, t, dist = self.pursuit.nearest(pose[:2])
        if dist < cfg.join_min_offset:
            return
        n = rl.points.shape[0]
        spacing = rl.length / n
        k_blend = int(np.ceil(cfg.join_distance / spacing))
        k_total = min(k_blend + int(np.ceil(2.0 * cfg.join_distance / spacing)), n - 1)
        idx = (i + 1 + np.arange(k_total)) % n
        base = rl.points[idx]
        along = (np.arange(k_total) + 1.0 - t) * spacing  # distance from the car's projection
        weight = 0.5 * (1.0 + np.cos(np.pi * np.clip(along / cfg.join_distance, 0.0, 1.0)))
        offset = pose[:2] - (rl.points[i] + t * (rl.points[(i + 1) % n] - rl.points[i]))
        path = np.vstack([pose[None, :2], base + weight[:, None] * offset[None, :]])
        speeds = np.concatenate([[rl.v[i]], rl.v[idx]])
        self._join = PurePursuit(path, speeds, self.pursuit.params, closed=False)
        self._join_end = k_blend

    def plan(self, obs: MapObservation) -> Action:
        pose = self.localiser.pose(obs)
        with self.timers.section("planning"):
            if self._fresh:
                self._start_join(pose)
            if self._join is not None:
                steer, speed = self._join.control(pose, obs.speed)
                if self._join.nearest(pose[:2])[0] >= self._join_end:
                    self._join = None  # blended in: the raceline from the next step on
            else:
                steer, speed = self.pursuit.control(pose, obs.speed)
        return Action(steer=steer, speed=speed)

    def stats(self) -> dict[str, int]:
        return {"raceline_fallback": int(self.fallback), **self.localiser.stats()}

    def metrics(self) -> dict[str, float]:
        """Per-lap float metrics for ``laps.csv``: the localisation error with ``pf``."""
        return self.localiser.metrics()

    def snapshot(self) -> LocalisationSnapshot | None:
        """The particle filter after this step (``pf``), for the localisation figure."""
        return self.localiser.snapshot()


def _factory(ctx: PlannerContext) -> GlobalTwoStage:
    cfg: GlobalTwoStageConfig = ctx.config.planner  # type: ignore[assignment]
    cache = Path(cfg.cache_dir).expanduser() if cfg.cache_dir else user_cache_dir(CACHE_SUBDIR)
    localiser = make_pose_source(cfg, ctx)
    return GlobalTwoStage(
        cfg, ctx.track, ctx.timers, cache_dir=cache, localiser=localiser, grid=ctx.grid
    )


SPEC = PlannerSpec(
    name="global-two-stage",
    planner_cls=GlobalTwoStage,
    config_cls=GlobalTwoStageConfig,
    factory=_factory,
    summary="Offline minimum-curvature raceline + speed profile, pure pursuit (true or PF pose)",
)
