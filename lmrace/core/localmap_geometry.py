"""Compiled polyline kernels of the local-map extraction (:mod:`lmrace.core.localmap`:
scan points, candidate walls, resampling, pairs, projection, centre line), of the local
planner (its corridor's scan points, the path's repeated nodes for the speed profile),
its consistency term (:mod:`lmrace.core.mincurv.prior`) and anchoring
(:func:`lmrace.core.mincurv.anchor_reference`), and of pure pursuit's nearest point.

Each kernel is a loop over a few hundred points at most; compiled with numba
(``cache=True``) it replaces a chain of small numpy calls whose fixed overhead dominated
the planner's time. Each computes, operation for operation, what its numpy definition
does (``tests/test_localmap.py`` checks them bit for bit), so the laps do not change.
Shapes: polylines are (n, 2) float arrays in metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "chord_lengths",
    "drop_repeated_points",
    "left_normals",
    "median_distance",
    "nearest_crossing",
    "nearest_indices",
    "nearest_on_segments",
    "pick_walls",
    "polyline_length",
    "project_wall",
    "ray_hits",
    "resample_centre",
    "resample_wall",
    "scan_points",
    "split_candidates",
    "visible_run",
]

EPS = 1e-9
"""Lengths and cross products below this are treated as zero (m or m^2)."""


@njit(cache=True)
def nearest_on_segments(
    start: np.ndarray, direction: np.ndarray, len2: np.ndarray, px: float, py: float
) -> tuple[int, float, float]:
    """The projection of the point (px, py) closest to it over segments p_k + t d_k:
    t_k = clip((c - p_k)·d_k / |d_k|², 0, 1); returns (k, t_k, squared distance) of the
    first closest one. ``start``, ``direction``: (S, 2) (m); ``len2``: (S,) |d_k|² (m²)."""
    best_k, best_t, best_d2 = 0, 0.0, np.inf
    for k in range(start.shape[0]):
        rx, ry = px - start[k, 0], py - start[k, 1]
        dx, dy = direction[k, 0], direction[k, 1]
        t = (rx * dx + ry * dy) / (len2[k] if len2[k] > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        ox, oy = rx - t * dx, ry - t * dy
        d2 = ox * ox + oy * oy
        if d2 < best_d2:
            best_k, best_t, best_d2 = k, t, d2
    return best_k, best_t, best_d2


@njit(cache=True)
def _moving_average(points: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of (n, 2) points over ``window`` points (shrunk at the ends)."""
    n = points.shape[0]
    if window <= 1 or n < 3:
        return points.copy()
    half = window // 2
    csum = np.zeros((n + 1, 2))
    for i in range(n):
        csum[i + 1, 0] = csum[i, 0] + points[i, 0]
        csum[i + 1, 1] = csum[i, 1] + points[i, 1]
    out = np.empty((n, 2))
    for i in range(n):
        lo = max(i - half, 0)
        hi = min(i + half + 1, n)
        out[i, 0] = (csum[hi, 0] - csum[lo, 0]) / (hi - lo)
        out[i, 1] = (csum[hi, 1] - csum[lo, 1]) / (hi - lo)
    return out


@njit(cache=True)
def resample_wall(
    points: np.ndarray, window: int, raw_step: float, spacing: float, passes: int
) -> np.ndarray:
    """Resample a wall (n >= 1, 2) at ~``spacing`` along a noise-robust arc length.

    Steps are measured on the ``window``-point moving average where its chords are at
    most ``raw_step`` long, on the raw points elsewhere; the raw points are interpolated
    linearly at ``n_out = floor(L / spacing) + 1`` (at least 2) equally spaced values of
    that parameter; then ``passes`` passes of a [1, 2, 1] / 4 filter smooth the interior.
    """
    n = points.shape[0]
    smooth = _moving_average(points, window)
    t = np.zeros(n)
    for i in range(n - 1):
        sx, sy = smooth[i + 1, 0] - smooth[i, 0], smooth[i + 1, 1] - smooth[i, 1]
        step = np.hypot(sx, sy)
        if step > raw_step:
            step = np.hypot(points[i + 1, 0] - points[i, 0], points[i + 1, 1] - points[i, 1])
        t[i + 1] = t[i] + step
    length = t[n - 1]
    n_out = max(int(length / spacing) + 1, 2)
    out = np.empty((n_out, 2))
    if length <= EPS:
        for k in range(n_out):
            out[k, 0], out[k, 1] = points[0, 0], points[0, 1]
        return out
    j = 0
    for k in range(n_out):
        g = length * k / (n_out - 1)
        while j < n - 2 and t[j + 1] < g:
            j += 1
        dt = t[j + 1] - t[j]
        w = (g - t[j]) / dt if dt > 0.0 else 0.0
        w = min(max(w, 0.0), 1.0)
        out[k, 0] = points[j, 0] + w * (points[j + 1, 0] - points[j, 0])
        out[k, 1] = points[j, 1] + w * (points[j + 1, 1] - points[j, 1])
    if n_out >= 3:
        prev = np.empty((n_out, 2))
        for _ in range(passes):
            prev[:] = out
            for k in range(1, n_out - 1):
                out[k, 0] = 0.25 * prev[k - 1, 0] + 0.5 * prev[k, 0] + 0.25 * prev[k + 1, 0]
                out[k, 1] = 0.25 * prev[k - 1, 1] + 0.5 * prev[k, 1] + 0.25 * prev[k + 1, 1]
    return out


@njit(cache=True)
def left_normals(points: np.ndarray) -> np.ndarray:
    """(n, 2) unit left normals of an (n >= 2, 2) polyline from central differences
    (one-sided at the ends, as ``np.gradient``); +y where the tangent vanishes."""
    n = points.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        if i == 0:
            tx, ty = points[1, 0] - points[0, 0], points[1, 1] - points[0, 1]
        elif i == n - 1:
            tx, ty = points[i, 0] - points[i - 1, 0], points[i, 1] - points[i - 1, 1]
        else:
            tx = 0.5 * (points[i + 1, 0] - points[i - 1, 0])
            ty = 0.5 * (points[i + 1, 1] - points[i - 1, 1])
        norm = np.hypot(tx, ty)
        if norm > EPS:
            out[i, 0], out[i, 1] = -ty / norm, tx / norm
        else:
            out[i, 0], out[i, 1] = 0.0, 1.0
    return out


@njit(cache=True)
def nearest_crossing(
    ox: float, oy: float, dx: float, dy: float, poly: np.ndarray, t_min: float, t_max: float,
    eps: float,
) -> float:
    """The t of smallest |t| in [t_min, t_max] where the line o + t d crosses the polyline
    ``poly`` (p, 2): o + t d = a_j + u e_j with u in [0, 1]; ``inf`` when there is none.
    Segments whose cross product with d is at most ``eps`` (m^2) count as parallel."""
    best = np.inf
    for j in range(poly.shape[0] - 1):
        ex, ey = poly[j + 1, 0] - poly[j, 0], poly[j + 1, 1] - poly[j, 1]
        denom = dx * ey - dy * ex
        if abs(denom) <= eps:
            continue
        rx, ry = poly[j, 0] - ox, poly[j, 1] - oy
        t = (rx * ey - ry * ex) / denom
        u = (rx * dy - ry * dx) / denom
        if 0.0 <= u <= 1.0 and t_min <= t <= t_max and abs(t) < abs(best):
            best = t
    return best


@njit(cache=True)
def ray_hits(origins: np.ndarray, dirs: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance along unit ``dirs`` (m, 2) from ``origins`` (m, 2) to the first crossing
    of the polyline ``poly`` (p, 2); ``inf`` where the ray misses it (m)."""
    out = np.empty(origins.shape[0])
    for i in range(origins.shape[0]):
        out[i] = nearest_crossing(
            origins[i, 0], origins[i, 1], dirs[i, 0], dirs[i, 1], poly, EPS, np.inf, EPS
        )
    return out


@njit(cache=True)
def nearest_indices(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every point of ``a`` (n, 2), the index of its nearest point of ``b`` (q >= 1, 2)
    (the first one on ties) and the squared distance to it (m^2)."""
    n, q = a.shape[0], b.shape[0]
    idx = np.zeros(n, dtype=np.intp)
    d2 = np.empty(n)
    for i in range(n):
        best, k = np.inf, 0
        for j in range(q):
            dx, dy = a[i, 0] - b[j, 0], a[i, 1] - b[j, 1]
            d = dx * dx + dy * dy
            if d < best:
                best, k = d, j
        idx[i], d2[i] = k, best
    return idx, d2


@njit(cache=True)
def split_candidates(
    pts: np.ndarray, split_distance: float, rear_limit: float, min_points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate walls of the scan points (k >= 1, 2) in beam order: split wherever two
    consecutive points are more than ``split_distance`` apart, kept when they have at
    least ``min_points`` points and one with x >= ``rear_limit``.

    Returns:
        (starts (c,), ends (c,) exclusive point indices, nearest (c, 2): each candidate's
        point nearest the car, the first attaining the minimum, as (squared distance m^2,
        y m)).
    """
    k = pts.shape[0]
    starts, ends = np.empty(k, dtype=np.intp), np.empty(k, dtype=np.intp)
    nearest = np.empty((k, 2))
    count = 0
    lo = 0
    for i in range(1, k + 1):
        if (
            i < k
            and np.hypot(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1]) <= split_distance
        ):
            continue
        front, best, best_y = False, np.inf, 0.0
        for j in range(lo, i):
            front = front or pts[j, 0] >= rear_limit
            d2 = pts[j, 0] * pts[j, 0] + pts[j, 1] * pts[j, 1]
            if d2 < best:
                best, best_y = d2, pts[j, 1]
        if i - lo >= min_points and front:
            starts[count], ends[count] = lo, i
            nearest[count, 0], nearest[count, 1] = best, best_y
            count += 1
        lo = i
    return starts[:count], ends[:count], nearest[:count]


@njit(cache=True)
def scan_points(
    ranges: np.ndarray, cos: np.ndarray, sin: np.ndarray, lo: float, hi: float,
    rear_limit: float = -np.inf, rear_lateral_limit: float = np.inf,
) -> np.ndarray:
    """(p, 2) points z = r (cos θ, sin θ) of the beams with lo < r < hi (m) and a finite
    angle, in beam order; with a ``rear_limit`` (m), only those with x > rear_limit and
    (x > 0 or |y| < ``rear_lateral_limit``) (m).

    Args:
        ranges: (b,) beam ranges (m); non-finite ones are skipped.
        cos, sin: (b,) cosines and sines of the beam angles.
        lo, hi: the open range interval kept (m).
    """
    out = np.empty((ranges.shape[0], 2))
    p = 0
    for j in range(ranges.shape[0]):
        r = ranges[j]
        if not (lo < r < hi and np.isfinite(cos[j])):  # False for NaN and inf
            continue
        x, y = r * cos[j], r * sin[j]
        if x > rear_limit and (x > 0.0 or abs(y) < rear_lateral_limit):
            out[p, 0], out[p, 1] = x, y
            p += 1
    return out[:p]


@njit(cache=True)
def chord_lengths(points: np.ndarray, closed: bool) -> np.ndarray:
    """Chord lengths Δs (m) of the polyline's S segments (n, 2), the closing chord last
    when ``closed``, (S,)."""
    n = points.shape[0]
    out = np.empty(n if closed else max(n - 1, 0))
    for i in range(out.size):
        j = (i + 1) % n
        out[i] = np.hypot(points[j, 0] - points[i, 0], points[j, 1] - points[i, 1])
    return out


@njit(cache=True)
def polyline_length(points: np.ndarray) -> float:
    """Length (m) of the polyline (n >= 1, 2): the sum of its chords, in order."""
    total = 0.0
    for step in chord_lengths(points, False):
        total += step
    return total


@njit(cache=True)
def visible_run(
    long_b: np.ndarray, short_b: np.ndarray, k: np.ndarray, d2: np.ndarray, w_max: float,
    clip_ends: bool,
) -> tuple[int, int]:
    """The first run ``i0 .. i1-1`` of long points paired with the short point ``k[i]``
    (at squared distance ``d2[i]``) closer than ``w_max`` (m); with ``clip_ends``, pairs
    whose long point lies beyond an end of the short wall (its nearest point is an end
    point and it projects past it along the end chord) are invalid too, unless that
    leaves none. ``i0 == i1 == 0`` when no pair is valid."""
    n, q = long_b.shape[0], short_b.shape[0]
    w2 = w_max * w_max
    valid = d2 < w2
    if clip_ends and q >= 2:
        ex, ey = short_b[q - 1, 0] - short_b[q - 2, 0], short_b[q - 1, 1] - short_b[q - 2, 1]
        sx, sy = short_b[1, 0] - short_b[0, 0], short_b[1, 1] - short_b[0, 1]
        clipped = valid.copy()
        for i in range(n):
            if k[i] == q - 1:
                beyond = (long_b[i, 0] - short_b[q - 1, 0]) * ex
                beyond += (long_b[i, 1] - short_b[q - 1, 1]) * ey
                if beyond > 0.0:
                    clipped[i] = False
            if k[i] == 0:
                before = (long_b[i, 0] - short_b[0, 0]) * sx + (long_b[i, 1] - short_b[0, 1]) * sy
                if before < 0.0:
                    clipped[i] = False
        if clipped.any():
            valid = clipped
    i0 = 0
    while i0 < n and not valid[i0]:
        i0 += 1
    if i0 == n:
        return 0, 0
    i1 = i0
    while i1 < n and valid[i1]:
        i1 += 1
    return i0, i1


@njit(cache=True)
def project_wall(
    long_b: np.ndarray, normals: np.ndarray, i1: int, offset_by: float, guard: bool,
    last_centre: np.ndarray, last_dir: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The long points from ``i1`` on (b, 2) and their offsets ``p + offset_by n`` (b, 2;
    ``offset_by`` in m, signed towards the unseen wall), cut where the centre line
    between them stops running with the long wall (a corner tighter than half the
    width) and, with ``guard``, after dropping the leading pairs whose centre lies behind
    ``last_centre`` along ``last_dir`` (the end of the visible centre line)."""
    b = long_b.shape[0] - i1
    rest = long_b[i1:].copy()
    offset = np.empty((b, 2))
    centre = np.empty((b, 2))
    for j in range(b):
        for c in range(2):
            offset[j, c] = rest[j, c] + offset_by * normals[i1 + j, c]
            centre[j, c] = 0.5 * (rest[j, c] + offset[j, c])
    n_keep = b
    for j in range(b - 1):
        along = (centre[j + 1, 0] - centre[j, 0]) * (rest[j + 1, 0] - rest[j, 0])
        along += (centre[j + 1, 1] - centre[j, 1]) * (rest[j + 1, 1] - rest[j, 1])
        if not along > 0.0:
            n_keep = j + 1
            break
    first = 0
    if guard:
        first = n_keep
        for j in range(n_keep):
            ahead = (centre[j, 0] - last_centre[0]) * last_dir[0]
            ahead += (centre[j, 1] - last_centre[1]) * last_dir[1]
            if ahead > 0.0:
                first = j
                break
    return rest[first:n_keep], offset[first:n_keep]


@njit(cache=True)
def drop_repeated_points(
    path: np.ndarray, min_step: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nodes of the polyline ``path`` (n >= 1, 2) that lie more than ``min_step`` (m)
    from the node before (the first always kept): (kept nodes (k, 2), their chord
    lengths (k - 1,) (m), keep (n,) which nodes were kept)."""
    keep = np.zeros(path.shape[0], dtype=np.bool_)
    if path.shape[0] == 0:
        return path.copy(), np.empty(0), keep
    steps = chord_lengths(path, False)
    keep[0] = True
    keep[1:] = steps > min_step
    return path[keep], steps[keep[1:]], keep


@njit(cache=True)
def median_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The median of the distances |a_i - b_i| (m) of the pairs (n >= 1, 2)."""
    n = a.shape[0]
    lengths = np.empty(n)
    for i in range(n):
        lengths[i] = np.hypot(a[i, 0] - b[i, 0], a[i, 1] - b[i, 1])
    lengths.sort()
    return 0.5 * (lengths[n // 2] + lengths[(n - 1) // 2])


@njit(cache=True)
def pick_walls(nearest: np.ndarray, first_last: bool) -> tuple[int, int]:
    """Indices (right, left; -1: none) of the candidate walls whose nearest points
    ``nearest`` (c >= 1, 2) are (squared distance m^2, lateral coordinate y m): the
    candidate nearest the car on each side (y < 0 right, y > 0 left, the first on ties),
    or with ``first_last`` the first candidate if it is on the right and the last if it
    is on the left."""
    c = nearest.shape[0]
    if first_last:
        return (0 if nearest[0, 1] < 0.0 else -1), (c - 1 if nearest[c - 1, 1] > 0.0 else -1)
    r_idx = l_idx = -1
    for i in range(c):
        d2, y = nearest[i, 0], nearest[i, 1]
        if y < 0.0 and (r_idx < 0 or d2 < nearest[r_idx, 0]):
            r_idx = i
        elif y > 0.0 and (l_idx < 0 or d2 < nearest[l_idx, 0]):
            l_idx = i
    return r_idx, l_idx


@njit(cache=True)
def resample_centre(
    raw: np.ndarray, spacing: float, eps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The centre line through the midpoints ``raw`` (m >= 1, 2), repeated points (chords
    of at most ``eps`` m) dropped, resampled at ``floor(L / spacing) + 1`` (at least 2)
    equally spaced arc lengths (``np.linspace``, then ``np.interp``).

    Returns:
        (s (n,) resampled arc lengths, centre (n, 2), s_raw (m',) arc length of the kept
        midpoints, keep (m,) which midpoints were kept); n == 0 when fewer than 2
        midpoints remain or the line has no length."""
    kept, ds, keep = drop_repeated_points(raw, eps)
    s_raw = np.zeros(kept.shape[0])
    for i in range(ds.shape[0]):
        s_raw[i + 1] = s_raw[i] + ds[i]
    if kept.shape[0] < 2 or s_raw[-1] <= eps:
        return np.zeros(0), np.zeros((0, 2)), s_raw, keep
    total = s_raw[-1]
    n_out = max(int(total / spacing) + 1, 2)
    step_s = total / (n_out - 1)
    s = np.empty(n_out)
    for i in range(n_out):
        s[i] = i * step_s + 0.0
    s[n_out - 1] = total
    centre = np.empty((n_out, 2))
    centre[:, 0] = np.interp(s, s_raw, kept[:, 0])
    centre[:, 1] = np.interp(s, s_raw, kept[:, 1])
    return s, centre, s_raw, keep
