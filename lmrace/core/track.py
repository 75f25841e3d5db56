"""A closed race track: centre line, widths and the geometry derived from them.

The centre line is a periodic cubic spline c(s) through the given points, parameterised
by arc length s in [0, L). It is built in two passes: a first spline on the cumulative
chord length, whose exact arc length at the nodes (Gauss-Legendre quadrature of |c'|) is
then used as the parameter of the final spline, so |c'(s)| = 1 to a few 1e-6.

From c(s) follow (all per node, or at any s with the ``*_at`` methods):

* heading     psi(s) = atan2(y', x')                                   (rad, from +x)
* curvature   kappa(s) = (x' y'' - y' x'') / (x'^2 + y'^2)^(3/2)       (1/m, > 0 left turn)
* left normal n(s) = (-sin psi, cos psi)                               (unit)
* boundaries  left = c + w_left n,  right = c - w_right n              (m)

``project`` maps world points to (s, lateral offset d) with d > 0 left of the centre line:
a k-d tree on a dense sampling of the spline gives a start value, then Newton steps on
f(s) = (p - c(s)) . c'(s) = 0 refine it, so the round trip (s, d) -> point -> (s, d) is
exact to well below a millimetre, across the start line too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

PROJECTION_SAMPLE_SPACING = 0.05
"""Spacing of the dense centre-line samples that seed ``project`` (m)."""
NEWTON_STEPS = 3
"""Newton refinements of a projection (each one squares the error)."""
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


def _periodic_spline(t: np.ndarray, points: np.ndarray) -> CubicSpline:
    """Periodic cubic spline through ``points`` (n, k) at ``t`` (n + 1,), closing at t[-1]."""
    closed = np.vstack([points, points[:1]])
    return CubicSpline(t, closed, bc_type="periodic", axis=0)


def _arc_lengths(spline: CubicSpline, t: np.ndarray) -> np.ndarray:
    """Arc length of ``spline`` at each knot ``t`` (n+1,), starting at 0 (Gauss-Legendre)."""
    a, b = t[:-1], t[1:]
    half = (b - a) / 2.0
    mid = (b + a) / 2.0
    nodes = mid[:, None] + half[:, None] * _GAUSS_NODES[None, :]
    speed = np.linalg.norm(spline(nodes.ravel(), 1), axis=-1).reshape(nodes.shape)
    seg = half * (speed * _GAUSS_WEIGHTS[None, :]).sum(axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


@dataclass(frozen=True, eq=False)
class Track:
    """A closed centre line with right and left widths.

    Attributes:
        points: (n, 2) centre-line nodes in world coordinates (m), in driving order; the
            loop is implicitly closed (the last node does not repeat the first).
        widths: (n, 2) [w_right, w_left] distances from each node to the boundaries (m).
        name: track name, for messages and plots.
        s: (n,) arc length of each node along the spline (m); s[0] = 0.
        length: closed-loop length L (m).
        heading, curvature: (n,) at the nodes (rad, 1/m).
        normals: (n, 2) unit normals pointing to the left of the driving direction.
    """

    points: np.ndarray
    widths: np.ndarray
    name: str = ""
    s: np.ndarray = field(init=False, repr=False)
    length: float = field(init=False)
    heading: np.ndarray = field(init=False, repr=False)
    curvature: np.ndarray = field(init=False, repr=False)
    normals: np.ndarray = field(init=False, repr=False)
    _spline: CubicSpline = field(init=False, repr=False)
    _widths_spline: CubicSpline = field(init=False, repr=False)
    _breaks: np.ndarray = field(init=False, repr=False)
    _coeffs: np.ndarray = field(init=False, repr=False)
    _tree: cKDTree = field(init=False, repr=False)
    _tree_s: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        wid = np.asarray(self.widths, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 4:
            raise ValueError("a track needs at least 4 centre-line points of shape (n, 2)")
        if wid.shape != pts.shape:
            raise ValueError("widths must have the shape of points: (n, 2) [right, left]")
        if np.allclose(pts[0], pts[-1]):
            pts, wid = pts[:-1], wid[:-1]
        chord = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
        if np.any(chord <= 0):
            raise ValueError("the centre line repeats a point")
        t0 = np.concatenate([[0.0], np.cumsum(chord)])
        first = _periodic_spline(t0, pts)
        knots = _arc_lengths(first, t0)
        spline = _periodic_spline(knots, pts)
        length = float(knots[-1])
        set_ = object.__setattr__
        set_(self, "points", pts)
        set_(self, "widths", wid)
        set_(self, "_spline", spline)
        set_(self, "_breaks", np.asarray(spline.x))
        set_(self, "_coeffs", np.asarray(spline.c))
        set_(self, "_widths_spline", _periodic_spline(knots, wid))
        set_(self, "s", knots[:-1])
        set_(self, "length", length)
        set_(self, "heading", self.heading_at(knots[:-1]))
        set_(self, "curvature", self.curvature_at(knots[:-1]))
        set_(self, "normals", self.normal_at(knots[:-1]))
        n_dense = max(int(np.ceil(length / PROJECTION_SAMPLE_SPACING)), 8)
        dense_s = np.linspace(0.0, length, n_dense, endpoint=False)
        set_(self, "_tree_s", dense_s)
        set_(self, "_tree", cKDTree(spline(dense_s)))

    # ------------------------------------------------------------------ evaluation
    def wrap(self, s: np.ndarray | float) -> np.ndarray:
        """Arc length(s) wrapped into [0, L)."""
        return np.mod(s, self.length)

    def at(self, s: np.ndarray | float) -> np.ndarray:
        """Centre-line point(s) at arc length ``s`` (wrapped), shape (..., 2), m."""
        return self._spline(self.wrap(s))

    def tangent_at(self, s: np.ndarray | float) -> np.ndarray:
        """Unit tangent(s) at ``s``, shape (..., 2)."""
        d = self._spline(self.wrap(s), 1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def heading_at(self, s: np.ndarray | float) -> np.ndarray:
        """Heading(s) psi at ``s`` from +x, in (-pi, pi] (rad)."""
        d = self._spline(self.wrap(s), 1)
        return np.arctan2(d[..., 1], d[..., 0])

    def curvature_at(self, s: np.ndarray | float) -> np.ndarray:
        """Signed curvature(s) at ``s``, positive for left turns (1/m)."""
        s = self.wrap(s)
        d1 = self._spline(s, 1)
        d2 = self._spline(s, 2)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return cross / np.linalg.norm(d1, axis=-1) ** 3

    def normal_at(self, s: np.ndarray | float) -> np.ndarray:
        """Unit left normal(s) at ``s``, shape (..., 2)."""
        t = self.tangent_at(s)
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def widths_at(self, s: np.ndarray | float) -> np.ndarray:
        """[w_right, w_left] at ``s`` (periodic spline through the node widths), shape (..., 2)."""
        return self._widths_spline(self.wrap(s))

    def pose_at(self, s: float) -> np.ndarray:
        """(x, y, yaw) of the centre line at ``s``, heading along the driving direction."""
        p = self.at(s)
        return np.array([p[0], p[1], float(self.heading_at(s))])

    @property
    def start_pose(self) -> np.ndarray:
        """(x, y, yaw) at the first centre-line point, heading along the track."""
        return self.pose_at(0.0)

    @property
    def left_boundary(self) -> np.ndarray:
        """(n, 2) left boundary points, c + w_left n (m)."""
        return self.points + self.normals * self.widths[:, 1:2]

    @property
    def right_boundary(self) -> np.ndarray:
        """(n, 2) right boundary points, c - w_right n (m)."""
        return self.points - self.normals * self.widths[:, 0:1]

    @property
    def clockwise(self) -> bool:
        """True if the driving direction is clockwise (negative signed area)."""
        x, y = self.points[:, 0], self.points[:, 1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        return bool(area < 0)

    def resample(self, ds: float) -> Track:
        """A new Track with nodes at (nearly) equal arc-length spacing ``ds`` (m)."""
        n = max(int(round(self.length / ds)), 4)
        s = np.linspace(0.0, self.length, n, endpoint=False)
        return Track(self.at(s), self.widths_at(s), name=self.name)

    # ------------------------------------------------------------------ projection
    def _eval3(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """c(s), c'(s), c''(s) for s in [0, L], each (m, 2): one interval search, Horner."""
        x, c = self._breaks, self._coeffs
        i = np.searchsorted(x, s, side="right") - 1
        i = np.minimum(np.maximum(i, 0), x.size - 2)
        h = (s - x[i])[:, None]
        c3, c2, c1, c0 = c[0, i], c[1, i], c[2, i], c[3, i]
        value = ((c3 * h + c2) * h + c1) * h + c0
        first = (3.0 * c3 * h + 2.0 * c2) * h + c1
        second = 6.0 * c3 * h + 2.0 * c2
        return value, first, second

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points onto the centre line.

        Args:
            points: (m, 2) or (2,) world coordinates (m).

        Returns:
            (s, d): arc length of the nearest centre-line point in [0, L) and the signed
            lateral offset (m, positive to the left), each of shape (m,) or scalar.
        """
        p = np.asarray(points, dtype=float)
        single = p.ndim == 1
        p = np.atleast_2d(p)
        _, idx = self._tree.query(p)
        s = self._tree_s[idx]
        for _ in range(NEWTON_STEPS):
            c, d1, d2 = self._eval3(s)
            r = p - c
            f = (r * d1).sum(axis=1)
            df = (r * d2).sum(axis=1) - (d1 * d1).sum(axis=1)
            step = np.where(np.abs(df) > 1e-12, f / np.where(df == 0, 1.0, df), 0.0)
            s = self.wrap(s - np.minimum(np.maximum(step, -1.0), 1.0))
        c, d1, _ = self._eval3(s)
        t = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
        d = (p[:, 0] - c[:, 0]) * -t[:, 1] + (p[:, 1] - c[:, 1]) * t[:, 0]
        return (float(s[0]), float(d[0])) if single else (s, d)

    def dense(self, ds: float) -> tuple[np.ndarray, np.ndarray]:
        """(s, points) sampled every ~``ds`` metres around the loop, for fast local searches."""
        n = max(int(np.ceil(self.length / ds)), 8)
        s = np.linspace(0.0, self.length, n, endpoint=False)
        return s, self.at(s)


TRACKER_SPACING = 0.05
"""Spacing of the centre-line samples a :class:`ProgressTracker` searches (m)."""
TRACKER_WINDOW = 2.0
"""Half-length of the arc searched around the previous progress (m)."""
TRACKER_LOST_DISTANCE = 3.0
"""Beyond this distance from the windowed match the tracker searches the whole loop (m)."""
TRACKER_LOST = -1
"""Index returned by :func:`tracker_search` when the point left the window (global search)."""


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fn = builder.module.declare_intrinsic("llvm.fma", [double], fnty)
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, inline="always")
def _dot2(ax: float, ay: float, bx: float, by: float) -> float:
    """a . b of two 2-vectors as fma(a_y, b_y, a_x b_x): the rounding of the BLAS ``ddot``
    that ``np.dot`` calls for float64 vectors, so that results match NumPy's bit for bit."""
    return _fma(ay, by, ax * bx)


@njit(cache=True, inline="always")
def wrap_arc(s: float, length: float) -> float:
    """``s`` wrapped into [0, length) exactly as ``np.mod`` (a zero result is +0.0)."""
    m = np.fmod(s, length)
    if m == 0.0:
        return 0.0
    if (m < 0.0) != (length < 0.0):
        m += length
    return m


@njit(cache=True)
def tracker_search(
    px: float,
    py: float,
    i_prev: int,
    half: int,
    pts: np.ndarray,
    arc: np.ndarray,
    ds: float,
    length: float,
    lost_distance: float,
) -> tuple[int, float]:
    """The windowed step of :meth:`ProgressTracker.update`, compiled.

    Args:
        px, py: the point (m).
        i_prev: index of the previous match in ``pts``.
        half: window half-width in samples; the window is ``i_prev - half .. i_prev + half``
            (cyclic).
        pts: (n, 2) centre-line samples every ``ds`` metres (m); ``arc``: their (n,) arc
            lengths (m); ``length``: the loop length (m).
        lost_distance: the largest accepted distance to the nearest sample (m).

    Returns:
        (i, s): the new match index and the arc length in [0, length) of the nearest
        point on the chords (i - 1, i) and (i, i + 1); or (:data:`TRACKER_LOST`, nan)
        when the nearest sample is farther than ``lost_distance`` or at the window's edge.
    """
    n = pts.shape[0]
    size = 2 * half + 1
    # nearest sample: the first minimum, as np.argmin (which also returns a first NaN)
    j_best = 0
    d2_best = np.inf
    for j in range(size):
        k = (i_prev - half + j) % n
        dx = pts[k, 0] - px
        dy = pts[k, 1] - py
        d2 = dx * dx + dy * dy
        if j == 0 or d2 < d2_best or (math.isnan(d2) and not math.isnan(d2_best)):
            j_best, d2_best = j, d2
    if d2_best > lost_distance**2 or j_best == 0 or j_best == size - 1:
        return TRACKER_LOST, np.nan
    i = (i_prev - half + j_best) % n
    # refine on the chords (i - 1, i) and (i, i + 1)
    best_s = arc[i]
    best_d2 = d2_best
    p0 = pts[i, 0]
    p1 = pts[i, 1]
    nxt = (i + 1) % n
    for side in range(2):
        nb = (i - 1) % n if side == 0 else nxt
        seg0 = pts[nb, 0] - p0
        seg1 = pts[nb, 1] - p1
        t = _dot2(px - p0, py - p1, seg0, seg1) / _dot2(seg0, seg1, seg0, seg1)
        t = min(max(t, 0.0), 1.0)
        r0 = p0 + t * seg0 - px
        r1 = p1 + t * seg1 - py
        d2 = _dot2(r0, r1, r0, r1)
        if d2 < best_d2:
            step = t * ds if nb == nxt else -t * ds
            best_s = arc[i] + step
            best_d2 = d2
    return i, wrap_arc(best_s, length)


class ProgressTracker:
    """Follows a moving point along a track in O(1) per update.

    The car moves at most ~1 m between planner steps, so the nearest centre-line point is
    searched in a window of +-``TRACKER_WINDOW`` metres around the previous one, on a
    polyline sampled every ``TRACKER_SPACING`` metres, then refined by projecting onto
    the two neighbouring chords (:func:`tracker_search`, compiled). If the point is far
    from the window (a teleport or a reset), the k-d tree of the track finds it globally.

    Args:
        track: the track to follow.
        s0: arc length to start the search at (m).
        index: a (1,) int64 array to keep the current sample index in, for compiled loops
            that update it themselves (a row of a batch's array); default a new one.
    """

    def __init__(self, track: Track, s0: float = 0.0, index: np.ndarray | None = None) -> None:
        self.track = track
        self._s, self._pts = track.dense(TRACKER_SPACING)
        self._pts = np.ascontiguousarray(self._pts)
        self._n = self._s.size
        self._ds = track.length / self._n
        self._half = int(np.ceil(TRACKER_WINDOW / self._ds))
        self._length = float(track.length)
        self.index_array = np.zeros(1, dtype=np.int64) if index is None else index
        """(1,) int64: index of the current match among the samples (the window's centre)."""
        self.reset(s0)

    def reset(self, s0: float) -> None:
        """Restart the search at arc length ``s0`` (m)."""
        self.index_array[0] = int(round(float(self.track.wrap(s0)) / self._ds)) % self._n

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, float, int, float]:
        """(samples (n, 2), their arc lengths (n,), spacing ds, window half-width, loop
        length): with the point and :attr:`index_array`, the arguments of
        :func:`tracker_search`."""
        return self._pts, self._s, self._ds, self._half, self._length

    def update(self, point: np.ndarray) -> float:
        """Arc length in [0, L) of the centre-line point nearest to ``point`` (2,), m."""
        px, py = float(point[0]), float(point[1])
        i, s = tracker_search(
            px, py, int(self.index_array[0]), self._half, self._pts, self._s, self._ds,
            self._length, TRACKER_LOST_DISTANCE,
        )  # fmt: skip
        if i == TRACKER_LOST:
            return self.relocate(px, py)
        self.index_array[0] = i
        return s

    def relocate(self, px: float, py: float) -> float:
        """Global search (the k-d tree of the track) for a point that left the window; the
        search restarts there. Returns the arc length (m)."""
        s, _ = self.track.project(np.array([px, py]))
        self.reset(s)
        return float(s)
