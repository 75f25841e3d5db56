"""Local map extraction from one LiDAR scan (the paper's Algorithm 1, bugs fixed).

:func:`extract` turns a scan into a :class:`LocalMap`: a centre line with track widths
and unit normals in the **vehicle frame** (x forward, y left, metres, origin at the
scanner, which sits at the car's centre of gravity without offset). Every loop over
beams, points, candidates or pairs runs in a compiled kernel of
:mod:`lmrace.core.localmap_geometry` (numba): this module chains them;
``benchmarks/bench_localmap.py`` measures its cost.

Pipeline, with the lines of Algorithm 1 (``local_map_racing.tex``; every State, For,
If, Else, EndIf and EndFor statement counts as a line) each step implements:

1. **Points** (lines 1-2): ``z_i = r_i (cos θ_i, sin θ_i)``. Beams that are non-finite,
   ``<= min_range`` or within ``max_range_margin`` of ``max_range`` (no return: open
   space, not a wall) are dropped. Then points far behind the car are removed: keep
   ``x > rear_limit`` and (``x > 0`` or ``|y| < rear_lateral_limit``).
2. **Candidate walls** (line 3): the point sequence (beam order, right to left) is split
   wherever two consecutive points are more than ``split_distance`` apart. A candidate is
   discarded when it has fewer than ``min_segment_points`` points or lies entirely behind
   ``segment_rear_limit``.
3. **Boundaries** (line 3): a candidate's side is that of its point nearest the car
   (``y < 0`` right, ``y > 0`` left). With ``wall_choice="nearest"`` (default) the right
   wall is the right-side candidate nearest the car and the left wall the nearest
   left-side one, the right wall coming first in beam order. With ``"first_last"`` (the
   author's rule) the right wall is the first surviving candidate (it starts at beam 0)
   if it is on the right, the left wall the last if it is on the left. Other candidates
   (wall pieces seen through openings, the far wall of the previous section) are
   ignored. When only one wall is found (e.g. no gap at all in the scan), it is split at
   its point farthest from the car if both parts then lie on their sides (a dead end, a
   wall wrapping round the front); otherwise it is the only wall and the map is
   projected from it.
4. **Resampling** (line 4): each wall is ordered rear to front (right wall in beam order,
   left wall reversed) and resampled by linear interpolation at ``boundary_spacing``
   along a noise-robust arc length, optionally lightly smoothed. The wall with the longer
   arc length is the *long* boundary, the other the *short* one.
5. **Visible segments** (lines 5-10): one ``(n_long, n_short)`` distance matrix gives,
   for every long-boundary point, its nearest short-boundary point (lines 7-8). A pair is
   *valid* when it is closer than ``w_max`` (line 9) and, if ``clip_short_ends`` is set,
   its long point does not lie beyond either end of the short boundary (when the nearest
   short point is an end point and the long point projects past it along the end chord,
   that wall is not visible there; this clip is skipped when it would leave no valid
   pair). The visible pairs are the **first run of consecutive valid pairs** (line 10).
   Invalid pairs before that run are dropped (they lie behind the start of the other
   wall); the first invalid pair after it ends the run (line 11).
6. **Projected segments** (lines 11-15): the long-boundary points after the run
   (``R_long``, line 12), if at least ``min_projection_points`` remain, are offset along
   their unit normals towards the other side by the projection width (line 13): ``+n``
   (left normal) when the long boundary is the right wall, ``-n`` when it is the left
   wall. The width is ``track_width``, or with ``width_source="measured"`` the median
   width of the scan's visible pairs (the track as it is here, not as assumed); when
   too few pairs are visible to measure it, the caller's ``width_hint`` (the width an
   earlier scan measured) or else ``track_width``.
   Fold-back guard: leading projected pairs whose centre lies behind the last visible
   centre point (along the long boundary's direction there) are dropped, and the
   projection stops where the projected centre line reverses direction relative to the
   long boundary (a cusp: a corner tighter than half the nominal width).
7. **Centre line** (line 18): midpoints of all pairs, resampled at ``centre_spacing``
   (``n = floor(L / spacing) + 1`` points, spacing ``L / (n - 1)``, so slightly over the
   nominal value), with unit left normals from central differences. Widths where both
   walls are visible are *measured*: the distance from each centre point along ``-n`` to
   the right wall and along ``+n`` to the left wall (falling back to half the pair
   distance when the normal ray misses the wall); in the projected part they are half
   the projection width each side.

Fixed against the author's implementation: one boundary
extraction per scan; no point is dropped after each gap; no "≤ 2 points" sentinels; the
visible run does not keep wide pairs before the first valid one and keeps its last pair;
walls are chosen nearest-per-side (see step 3) and ordered by beam order rather than by
comparing end x values (which breaks for walls curving back); widths are measured
instead of fixed; scans without any gap, with one wall, or with both chosen candidates
on one side are handled, and :func:`extract` never raises.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lmrace.core.localmap_geometry import (
    left_normals,
    median_distance,
    nearest_indices,
    pick_walls,
    polyline_length,
    project_wall,
    ray_hits,
    resample_centre,
    resample_wall,
    scan_points,
    split_candidates,
    visible_run,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_EPS = 1e-9
"""Lengths and cross products below this are treated as zero (m or m^2)."""


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class LocalMapParams:
    """Thresholds of the local map extraction (``configs/localmap.yaml``).

    Defaults are the paper author's values except where
    marked as a fix or an addition.
    """

    max_range: float = 30.0
    """Range the LiDAR reports when no wall is hit (m); such beams are dropped."""
    max_range_margin: float = 0.1
    """Beams with ``r >= max_range - max_range_margin`` count as no return (m). Noise is
    added after the cap, so a capped beam reads ``max_range`` +- a few noise sigmas."""
    min_range: float = 0.0
    """Beams with ``r <= min_range`` are invalid and dropped (m)."""
    rear_limit: float = -2.0
    """Points with ``x <= rear_limit`` (behind the car) are dropped (m)."""
    rear_lateral_limit: float = 2.0
    """Points with ``x <= 0`` are kept only when ``|y| < rear_lateral_limit`` (m)."""
    split_distance: float = 1.4
    """Consecutive points farther apart than this start a new candidate wall (m)."""
    wall_choice: Literal["nearest", "first_last"] = "nearest"
    """How the two walls are chosen among the candidates: ``"nearest"`` takes, on each
    side, the candidate closest to the car (fix: when the car has just left a corner the
    rear-right beams see the previous section's far wall, which the author's
    ``"first_last"`` rule - first candidate right, last left - takes for the right
    wall)."""
    min_segment_points: int = 2
    """Candidate walls with fewer points are discarded (-)."""
    segment_rear_limit: float = -0.8
    """Candidate walls whose points all have ``x < segment_rear_limit`` are discarded (m).
    (The author's extra ``|y| > 2.5`` clause, broken by operator precedence, is dropped:
    the point filter already keeps only ``|y| < rear_lateral_limit`` behind the car.)"""
    boundary_spacing: float = 0.4
    """Target spacing of the resampled walls (m)."""
    arclength_window: int = 15
    """Moving-average window (points) applied to a wall before measuring its arc length.
    Range noise on densely spaced beams (a few mm apart near the car) would otherwise
    inflate the arc length several times; 1 uses the raw chord lengths (addition)."""
    arclength_raw_step: float = 0.05
    """Where consecutive points of the moving average are farther apart than this, the
    raw chord is added to the arc length (noise is negligible against it, and the moving
    average would shorten sparse and end parts); elsewhere the moving average's chord
    (m, addition)."""
    boundary_smoothing_passes: int = 1
    """Passes of a [1, 2, 1] / 4 filter over the interior of each resampled wall; 0 turns
    smoothing off (replaces the author's spline smoothing factor 0.2)."""
    w_max: float = 2.5
    """Maximum track width: a nearest-neighbour pair at least this long is not a visible
    track segment (m)."""
    clip_short_ends: bool = True
    """Also end the visible run where the long boundary runs past an end of the short
    boundary (addition; False reproduces the author's distance-only test)."""
    track_width: float = 1.8
    """Nominal track width used to project the unseen wall and as width there (m)."""
    width_source: Literal["nominal", "measured"] = "nominal"
    """Width of the projected part: ``nominal`` is ``track_width`` (the author's);
    ``measured`` is the median width of this scan's visible pairs when at least
    ``min_width_pairs`` of them exist (else the ``width_hint`` of :func:`extract` or
    ``track_width``), so that a track wider or
    narrower than the nominal value is projected at its own width and the centre line does
    not step sideways where the visible part ends (addition)."""
    min_width_pairs: int = 5
    """Fewest visible pairs a measured projection width is taken from (-)."""
    min_projection_points: int = 3
    """Fewer remaining long-boundary points than this are not projected (-)."""
    centre_spacing: float = 0.4
    """Nominal spacing of the output centre line (m)."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "max_range": (0.1, 200.0), "max_range_margin": (0.0, 10.0), "min_range": (0.0, 10.0),
        "rear_limit": (-50.0, 0.0), "rear_lateral_limit": (0.0, 50.0),
        "split_distance": (0.01, 50.0), "min_segment_points": (1, 10_000),
        "segment_rear_limit": (-50.0, 0.0), "boundary_spacing": (0.01, 10.0),
        "arclength_window": (1, 1000), "arclength_raw_step": (0.0, 10.0),
        "boundary_smoothing_passes": (0, 100), "w_max": (0.1, 50.0),
        "track_width": (0.1, 50.0), "min_width_pairs": (1, 10_000),
        "min_projection_points": (1, 10_000),
        "centre_spacing": (0.01, 10.0),
    }  # fmt: skip
    """Sensible ranges (checked by the configuration loader)."""

    def __post_init__(self) -> None:
        positive = (
            "split_distance",
            "boundary_spacing",
            "w_max",
            "track_width",
            "centre_spacing",
            "max_range",
        )
        for name in positive:
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if self.max_range_margin < 0.0:
            raise ValueError(f"max_range_margin must be >= 0, got {self.max_range_margin!r}")
        if self.wall_choice not in ("nearest", "first_last"):
            raise ValueError(f"wall_choice must be nearest or first_last, got {self.wall_choice!r}")
        if self.min_segment_points < 1:
            raise ValueError(f"min_segment_points must be >= 1, got {self.min_segment_points}")
        if self.arclength_window < 1:
            raise ValueError(f"arclength_window must be >= 1, got {self.arclength_window}")
        if self.boundary_smoothing_passes < 0:
            raise ValueError(
                f"boundary_smoothing_passes must be >= 0, got {self.boundary_smoothing_passes}"
            )
        if self.width_source not in ("nominal", "measured"):
            raise ValueError(f"width_source must be nominal or measured, got {self.width_source!r}")
        if self.min_width_pairs < 1:
            raise ValueError(f"min_width_pairs must be >= 1, got {self.min_width_pairs}")
        if self.min_projection_points < 1:
            raise ValueError(
                f"min_projection_points must be >= 1, got {self.min_projection_points}"
            )


DEFAULT_PARAMS = LocalMapParams()
"""The default parameter set (same values as ``configs/localmap.yaml``)."""


# --------------------------------------------------------------------------- result


def _frozen(array: ArrayLike, dtype: type = np.float64) -> NDArray:
    out = np.ascontiguousarray(array, dtype=dtype)
    out.flags.writeable = False
    return out


_EMPTY_1 = _frozen(np.zeros(0))
_EMPTY_2 = _frozen(np.zeros((0, 2)))
_ZERO_2 = np.zeros(2)
"""A placeholder point for the compiled projection when it has no guard (writable, as the
points it stands for: a read-only array would compile the kernel a second time)."""
_EMPTY_22 = _frozen(np.zeros((0, 2, 2)))
_EMPTY_B = _frozen(np.zeros(0, dtype=bool), dtype=bool)


@dataclass(frozen=True, eq=False)
class LocalMap:
    """A local track in the vehicle frame (x forward, y left, metres).

    All arrays are read-only. ``m`` is the number of centre points (0 when empty, else
    at least 2), spaced ``~centre_spacing`` apart from the rear of the map forwards.

    Attributes:
        centre: (m, 2) centre line points.
        widths: (m, 2) half-widths [right, left] (m): measured along the normals where
            both walls are visible, ``track_width / 2`` where projected.
        normals: (m, 2) unit left normals of the centre line.
        s: (m,) arc length along the centre line from its first point (m).
        projected: (m,) bool, True for centre points in the projected part.
        projected_start: index of the first projected centre point (``m`` if none).
        long_boundary: (p, 2) the resampled longer wall, rear to front.
        short_boundary: (q, 2) the resampled shorter wall (0 rows with one wall only).
        long_side: "right" or "left": which wall the long boundary is ("" if none).
        visible_pairs: (a, 2, 2) visible segments, each [long point, short point].
        projected_pairs: (b, 2, 2) projected segments, each [long point, offset point].
        visible_m: centre-line length of the visible part (m).
        projected_m: centre-line length of the projected part (m).
        total_m: centre-line length, ``visible_m + projected_m`` (m).
        measured_width: the track width this scan's visible pairs measured
            (``width_source="measured"``; m), NaN when too few pairs were visible to
            measure it (the projection then used the width hint or ``track_width``).
        reason: "" when both walls were seen and paired; otherwise why the map is empty
            or degraded (one wall only, no visible pair, ...).
    """

    centre: FloatArray = field(default_factory=lambda: _EMPTY_2)
    widths: FloatArray = field(default_factory=lambda: _EMPTY_2)
    normals: FloatArray = field(default_factory=lambda: _EMPTY_2)
    s: FloatArray = field(default_factory=lambda: _EMPTY_1)
    projected: NDArray[np.bool_] = field(default_factory=lambda: _EMPTY_B)
    projected_start: int = 0
    long_boundary: FloatArray = field(default_factory=lambda: _EMPTY_2)
    short_boundary: FloatArray = field(default_factory=lambda: _EMPTY_2)
    long_side: str = ""
    visible_pairs: FloatArray = field(default_factory=lambda: _EMPTY_22)
    projected_pairs: FloatArray = field(default_factory=lambda: _EMPTY_22)
    visible_m: float = 0.0
    projected_m: float = 0.0
    total_m: float = 0.0
    measured_width: float = math.nan
    reason: str = ""

    ARRAY_FIELDS: ClassVar[tuple[str, ...]] = (
        "centre",
        "widths",
        "normals",
        "s",
        "projected",
        "long_boundary",
        "short_boundary",
        "visible_pairs",
        "projected_pairs",
    )

    @classmethod
    def empty(cls, reason: str) -> LocalMap:
        """An empty map (zero-length arrays with the right trailing shapes) and why."""
        return cls(reason=reason)

    @property
    def is_empty(self) -> bool:
        """True when there is no centre line."""
        return self.centre.shape[0] == 0

    @property
    def n(self) -> int:
        """Number of centre points ``m``."""
        return self.centre.shape[0]

    @property
    def right_boundary(self) -> FloatArray:
        """(p, 2) the resampled right wall (the long or short boundary; may be empty)."""
        return self.long_boundary if self.long_side == "right" else self.short_boundary

    @property
    def left_boundary(self) -> FloatArray:
        """(q, 2) the resampled left wall (the long or short boundary; may be empty)."""
        return self.long_boundary if self.long_side == "left" else self.short_boundary

    def as_track(self) -> FloatArray:
        """(m, 4) array [x, y, w_right, w_left], the author's local-track layout."""
        return np.hstack([self.centre, self.widths])


# --------------------------------------------------------------------------- frames


def to_world(points: ArrayLike, pose: ArrayLike) -> FloatArray:
    """Vehicle-frame points (n, 2) -> world frame, for a pose (x, y, yaw) (m, m, rad)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]])


def to_vehicle_frame(points: ArrayLike, pose: ArrayLike) -> FloatArray:
    """World-frame points (n, 2) -> vehicle frame of a pose (x, y, yaw); inverse of
    :func:`to_world`."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


# --------------------------------------------------------------------------- geometry


def _resample_wall(points: FloatArray, params: LocalMapParams) -> FloatArray:
    """Resample a wall (n >= 1, 2) at ~``boundary_spacing`` (Algorithm 1 line 4).

    The interpolation parameter is a noise-robust arc length: steps are measured on the
    moving average of ``arclength_window`` points where it is dense
    (``<= arclength_raw_step``), on the raw points elsewhere; the coordinates
    interpolated are the raw points. ``n_out = floor(L / spacing) + 1`` (at least 2)
    points, equally spaced in the parameter, then ``boundary_smoothing_passes`` passes of
    a [1, 2, 1] / 4 filter over the interior points (compiled:
    :func:`lmrace.core.localmap_geometry.resample_wall`).
    """
    return resample_wall(
        np.ascontiguousarray(points),
        params.arclength_window,
        params.arclength_raw_step,
        params.boundary_spacing,
        params.boundary_smoothing_passes,
    )


def _left_normals(points: FloatArray) -> FloatArray:
    """(n, 2) unit left normals of an (n >= 2, 2) polyline from central differences.

    Where the tangent vanishes (repeated points) the normal defaults to +y.
    """
    return left_normals(np.ascontiguousarray(points))


def _ray_hit(origins: FloatArray, dirs: FloatArray, poly: FloatArray) -> FloatArray:
    """Distance along unit ``dirs`` (m, 2) from ``origins`` (m, 2) to the first crossing
    of the polyline ``poly`` (p, 2); ``inf`` where the ray misses it (m)."""
    if poly.shape[0] < 2 or origins.shape[0] == 0:
        return np.full(origins.shape[0], np.inf)
    return ray_hits(
        np.ascontiguousarray(origins), np.ascontiguousarray(dirs), np.ascontiguousarray(poly)
    )


# --------------------------------------------------------------------------- steps


def _scan_points(ranges: FloatArray, angles: FloatArray, p: LocalMapParams) -> FloatArray:
    """Valid returns as vehicle-frame points (k, 2), behind-the-car filter applied
    (Algorithm 1 line 2; compiled: :func:`lmrace.core.localmap_geometry.scan_points`)."""
    cos, sin = _beam_trig(np.ascontiguousarray(angles, dtype=float).tobytes())
    return scan_points(
        np.ascontiguousarray(ranges, dtype=float),
        cos,
        sin,
        p.min_range,
        p.max_range - p.max_range_margin,
        p.rear_limit,
        p.rear_lateral_limit,
    )


@functools.lru_cache(maxsize=8)
def _beam_trig(angles: bytes) -> tuple[FloatArray, FloatArray]:
    """cos θ and sin θ of the beam angles (their float64 bytes): computed once per set of
    beam directions, which a planner keeps for the whole race."""
    theta = np.frombuffer(angles)
    return np.cos(theta), np.sin(theta)


def _candidates(pts: FloatArray, p: LocalMapParams) -> tuple[IntArray, IntArray, FloatArray]:
    """Surviving candidate walls (Algorithm 1 line 3), in beam order.

    Returns start (inclusive) and end (exclusive) point indices, and for each candidate
    its point nearest the car (the first one attaining the minimum) as (squared distance
    m^2, lateral coordinate y m), shape (c, 2) (compiled:
    :func:`lmrace.core.localmap_geometry.split_candidates`).
    """
    return split_candidates(
        np.ascontiguousarray(pts), p.split_distance, p.segment_rear_limit, p.min_segment_points
    )


def _nearest_y(wall: FloatArray) -> float:
    """Lateral coordinate of the wall point nearest the car (m)."""
    return float(wall[np.argmin(np.einsum("ij,ij->i", wall, wall)), 1])


def _choose_walls(
    pts: FloatArray, starts: IntArray, ends: IntArray, nearest: FloatArray, p: LocalMapParams
) -> tuple[FloatArray | None, FloatArray | None, str]:
    """Right and left walls (raw points, rear to front) or None, and a note (line 3).

    ``wall_choice == "nearest"``: on each side the candidate whose nearest point is on
    that side and closest to the car. ``"first_last"``: the first candidate if it is on
    the right, the last if it is on the left (the author's rule).
    """
    near_d2, near_y = nearest[:, 0], nearest[:, 1]
    r_idx, l_idx = pick_walls(np.ascontiguousarray(nearest), p.wall_choice == "first_last")
    if 0 <= r_idx < l_idx:
        return pts[starts[r_idx] : ends[r_idx]], pts[starts[l_idx] : ends[l_idx]][::-1], ""
    if r_idx < 0 and l_idx < 0:
        return None, None, "no wall candidate on either side of the car"
    if r_idx >= 0 and l_idx >= 0:  # the same candidate, or the left one before the right
        idx = r_idx if near_d2[r_idx] <= near_d2[l_idx] else l_idx
    else:
        idx = max(r_idx, l_idx)
    wall = pts[starts[idx] : ends[idx]]
    # One wall only: a dead end or a wall wrapping round the front is split at its
    # farthest point when both parts then lie on their sides.
    cut = int(np.argmax(np.einsum("ij,ij->i", wall, wall)))
    right_part, left_part = wall[: cut + 1], wall[cut:]
    long_enough = min(right_part.shape[0], left_part.shape[0]) >= max(p.min_segment_points, 2)
    if long_enough and _nearest_y(right_part) < 0.0 < _nearest_y(left_part):
        return right_part, left_part[::-1], "one wall round the car: split at its farthest point"
    if near_y[idx] < 0.0:
        return wall, None, "only the right wall is visible"
    return None, wall[::-1], "only the left wall is visible"


def _visible_run(
    long_b: FloatArray, short_b: FloatArray, p: LocalMapParams
) -> tuple[int, int, NDArray[np.intp]]:
    """Visible pairs (Algorithm 1 lines 6-10): ``(i0, i1, k)`` such that long points
    ``i0 .. i1-1`` pair with short points ``k[i0 .. i1-1]``; ``i0 == i1`` when none.

    If the end clip (``clip_short_ends``) leaves no valid pair at all - the short wall
    is seen end-on, e.g. the tip of a hairpin's divider, and every long point lies past
    it - the distance test alone decides (the pairs then fan round the tip).
    """
    long_b, short_b = np.ascontiguousarray(long_b), np.ascontiguousarray(short_b)
    k, d2 = nearest_indices(long_b, short_b)
    i0, i1 = visible_run(long_b, short_b, k, d2, p.w_max, p.clip_short_ends)
    return i0, i1, k


def _project(
    long_b: FloatArray,
    long_normals: FloatArray,
    i1: int,
    side: float,
    last_centre: FloatArray | None,
    last_dir: FloatArray | None,
    width: float,
    p: LocalMapParams,
) -> tuple[FloatArray, FloatArray]:
    """Projected segments (Algorithm 1 lines 11-15) from long points ``i1 ..``: returns
    (long points (b, 2), offset points (b, 2)), possibly with b == 0.

    ``side`` is +1 when the long boundary is the right wall (offset along the left
    normals ``long_normals``), -1 when it is the left wall. ``last_centre`` and
    ``last_dir`` (the end of the visible centre line and the direction there) feed the
    fold-back guard; None when nothing is visible. ``width`` is the projection width (m).
    """
    if long_b.shape[0] - i1 < p.min_projection_points or long_b.shape[0] < 2:
        return _EMPTY_2, _EMPTY_2
    # Cusp guard: stop where the projected centre line (offset by half the width) runs
    # against the long boundary, i.e. the corner is tighter than half the track width.
    # (The offset wall itself may legitimately shrink to a near-point around a hairpin.)
    # Fold-back guard: drop leading pairs whose centre is behind the visible part's end.
    guard = last_centre is not None and last_dir is not None
    return project_wall(
        np.ascontiguousarray(long_b),
        np.ascontiguousarray(long_normals),
        i1,
        side * width,
        guard,
        last_centre if guard else _ZERO_2,
        last_dir if guard else _ZERO_2,
    )


def _measured_width(vis_long: FloatArray, vis_short: FloatArray, p: LocalMapParams) -> float:
    """With ``width_source="measured"``, the median length (m) of the visible pairs (a, 2)
    when there are at least ``min_width_pairs``; NaN otherwise."""
    if p.width_source == "nominal" or vis_long.shape[0] < p.min_width_pairs:
        return math.nan
    return median_distance(np.ascontiguousarray(vis_long), np.ascontiguousarray(vis_short))


# --------------------------------------------------------------------------- extract


def extract(
    scan: ArrayLike,
    angles: ArrayLike,
    params: LocalMapParams = DEFAULT_PARAMS,
    width_hint: float | None = None,
) -> LocalMap:
    """Extract the local map of one LiDAR scan (Algorithm 1; steps in the module doc).

    Args:
        scan: (n,) ranges (m), beam 0 rightmost.
        angles: (n,) beam angles relative to the heading (rad), e.g.
            ``LidarConfig.angles()``.
        params: thresholds.
        width_hint: the width (m) to project the unseen wall at when this scan's visible
            part is too short to measure it (``width_source="measured"``), e.g. the width
            an earlier scan measured (None, or outside (0, ``w_max``): ``track_width``).

    Returns:
        The :class:`LocalMap` in the vehicle frame. Never raises: a scan from which no
        map can be built gives an empty map whose ``reason`` says why.
    """
    try:
        ranges = np.asarray(scan, dtype=float).reshape(-1)
        theta = np.asarray(angles, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return LocalMap.empty("scan or angles are not numeric arrays")
    try:
        with np.errstate(all="ignore"):
            return _extract(ranges, theta, params, width_hint)
    except Exception as exc:  # noqa: BLE001 - the contract is to never raise
        return LocalMap.empty(f"internal error: {type(exc).__name__}: {exc}")


def _extract(
    ranges: FloatArray, theta: FloatArray, p: LocalMapParams, width_hint: float | None = None
) -> LocalMap:
    if ranges.shape != theta.shape:
        return LocalMap.empty(f"{ranges.shape[0]} ranges but {theta.shape[0]} beam angles")

    # Lines 1-2: Cartesian points.
    pts = _scan_points(ranges, theta, p)
    if pts.shape[0] < 2:
        return LocalMap.empty("fewer than 2 valid wall points")

    # Line 3: candidate walls, right and left boundary.
    starts, ends, nearest = _candidates(pts, p)
    if starts.shape[0] == 0:
        return LocalMap.empty("no candidate wall survives the filters")
    right_raw, left_raw, note = _choose_walls(pts, starts, ends, nearest, p)
    if right_raw is None and left_raw is None:
        return LocalMap.empty(note)

    # Line 4: resample (one extraction per scan).
    right = _resample_wall(right_raw, p) if right_raw is not None else None
    left = _resample_wall(left_raw, p) if left_raw is not None else None

    if right is not None and left is not None:
        right_longer = polyline_length(right) >= polyline_length(left)
        long_b, short_b = (right, left) if right_longer else (left, right)
        long_side = "right" if right_longer else "left"
        # Lines 6-10: visible pairs.
        i0, i1, k = _visible_run(long_b, short_b, p)
        if i1 == i0:
            note = "no boundary pair narrower than w_max: projected from the long wall"
            i1 = 0
    else:
        long_b = right if right is not None else left
        short_b = _EMPTY_2
        long_side = "right" if right is not None else "left"
        i0 = i1 = 0
        k = np.zeros(0, dtype=np.intp)

    vis_long = long_b[i0:i1]
    vis_short = short_b[k[i0:i1]] if i1 > i0 else _EMPTY_2
    vis_centre = 0.5 * (vis_long + vis_short)

    # Lines 11-15: projected pairs.
    side = 1.0 if long_side == "right" else -1.0
    long_normals = _left_normals(long_b)
    last_centre = last_dir = None
    if vis_centre.shape[0] >= 1:
        last_centre = vis_centre[-1]
        nx, ny = long_normals[i1 - 1]
        last_dir = np.array([ny, -nx])  # the long boundary's tangent there
    measured = _measured_width(vis_long, vis_short, p)
    if not math.isnan(measured):
        width = measured
    elif width_hint is not None and 0.0 < width_hint < p.w_max:
        width = width_hint
    else:
        width = p.track_width
    proj_long, proj_off = _project(long_b, long_normals, i1, side, last_centre, last_dir, width, p)
    proj_centre = 0.5 * (proj_long + proj_off)

    # Line 18: centre line and widths from the segment list, resampled.
    raw = np.vstack([vis_centre, proj_centre])
    if raw.shape[0] < 2:
        return LocalMap.empty(_join(note, "fewer than 2 centre points"))
    s, centre, s_raw, keep = resample_centre(raw, p.centre_spacing, _EPS)
    n_out = s.shape[0]
    if n_out == 0:
        return LocalMap.empty(_join(note, "centre line has zero length"))
    n_vis = int(keep[: vis_centre.shape[0]].sum())
    total = float(s_raw[-1])
    normals = _left_normals(centre)

    # The projected part starts after the last visible centre point.
    if proj_centre.shape[0] == 0:
        visible_m = total
        projected = np.zeros(n_out, dtype=bool)
    elif n_vis == 0:
        visible_m = 0.0
        projected = np.ones(n_out, dtype=bool)
    else:
        visible_m = float(s_raw[n_vis - 1])
        projected = s > visible_m + _EPS
    projected_start = int(np.argmax(projected)) if projected.any() else n_out

    widths = np.full((n_out, 2), 0.5 * width)
    vis_idx = np.flatnonzero(~projected)
    if n_vis >= 1 and vis_idx.shape[0] > 0:
        right_b = long_b if long_side == "right" else short_b
        left_b = short_b if long_side == "right" else long_b
        half_raw = 0.5 * np.hypot(*(vis_long - vis_short).T)
        fallback = np.interp(s[vis_idx], s_raw[:n_vis], half_raw[keep[: vis_centre.shape[0]]])
        origins, dirs = centre[vis_idx], normals[vis_idx]
        w_right = _ray_hit(origins, -dirs, right_b)
        w_left = _ray_hit(origins, dirs, left_b)
        widths[vis_idx, 0] = np.where(w_right < p.w_max, w_right, fallback)
        widths[vis_idx, 1] = np.where(w_left < p.w_max, w_left, fallback)

    return LocalMap(
        centre=_frozen(centre),
        widths=_frozen(widths),
        normals=_frozen(normals),
        s=_frozen(s),
        projected=_frozen(projected, dtype=bool),
        projected_start=projected_start,
        long_boundary=_frozen(long_b),
        short_boundary=_frozen(short_b),
        long_side=long_side,
        visible_pairs=_frozen(np.stack([vis_long, vis_short], axis=1)),
        projected_pairs=_frozen(np.stack([proj_long, proj_off], axis=1)),
        visible_m=visible_m,
        projected_m=total - visible_m,
        total_m=total,
        measured_width=measured,
        reason=note,
    )


def _join(first: str, second: str) -> str:
    return f"{first}; {second}" if first else second


__all__ = [
    "DEFAULT_PARAMS",
    "LocalMap",
    "LocalMapParams",
    "extract",
    "to_vehicle_frame",
    "to_world",
]
