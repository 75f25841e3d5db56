"""Compiled polyline kernels of the local-map extraction (:mod:`lmrace.core.localmap`),
of the local planner's consistency term (:mod:`lmrace.core.mincurv.prior`) and anchoring
(:func:`lmrace.core.mincurv.anchor_reference`), and of pure pursuit's nearest point.

Each kernel is a loop over a few hundred points at most; compiled with numba
(``cache=True``) it replaces a chain of small numpy calls whose fixed overhead dominated
the extraction's time. Shapes: polylines are (n, 2) float arrays in metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "left_normals",
    "nearest_crossing",
    "nearest_indices",
    "nearest_on_segments",
    "ray_hits",
    "resample_wall",
    "split_candidates",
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
