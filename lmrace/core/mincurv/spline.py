r"""The cubic spline through the nodes: its linear system, the moment form, derivatives.

Cubic-spline system
-------------------
Segment i is x_i(t) = a_i + b_i t + c_i t² + d_i t³, t ∈ [0, 1] (y likewise, same matrix).
A closed spline has S = N segments (segment N-1 joins node N-1 to node 0), an open one
S = N-1. With Δs_i the chord of segment i and σ_i = Δs_i / Δs_{i+1} (σ ≡ 1 when
``spline_scaling`` is "none"), every segment but the last contributes four rows, the last
one rows 1-2:

    a_i = x_i,   a_i + b_i + c_i + d_i = x_{i+1}                             (interpolation)
    b_i + 2c_i + 3d_i - σ_i b_{i+1} = 0                                      (C¹ in arc length)
    2c_i + 6d_i - 2σ_i² c_{i+1} = 0                                          (C² in arc length)

and two boundary rows close the system:

    closed:  σ_{S-1} b_0 - (b + 2c + 3d)_{S-1} = 0,  2σ_{S-1}² c_0 - (2c + 6d)_{S-1} = 0
             with the true closing ratio σ_{S-1} = Δs_{S-1}/Δs_0                  (periodic)
    open:    b_0 = m_s t(ψ_s),  (b + 2c + 3d)_{S-1} = m_e t(ψ_e)                 (end headings)

t(ψ) = (cos ψ, sin ψ). The geometrically consistent magnitude is the adjacent chord,
m = Δs (``heading_magnitude="element_length"``, default, because dP/dt = Δs dP/ds);
``"unit"`` (m = 1) reproduces TPH/author's local planner. So A c = q, A ∈ R^{4S×4S},
sparse with at most 4 entries per row; it is **never inverted**: it is factorised by a
sparse LU (scipy ``splu``) and solved for the few right-hand sides needed (:class:`_Layout`
holds its index structure per (N, closed)). The fast path uses the equivalent tridiagonal
*moment form* of the same spline (see ``_open_moment_map``).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.sparse.linalg import splu

from lmrace.core.localmap_geometry import chord_lengths
from lmrace.core.mincurv.errors import DegenerateReferenceError

__all__ = ["spline_curvature", "spline_derivatives"]


def _sigma(chords: np.ndarray, closed: bool, scaling: str) -> np.ndarray:
    """σ_i for the S-1 inner joints (and the closing joint when closed), (S-1,) or (S,)."""
    if closed:
        ratio = chords / np.roll(chords, -1)
    else:
        ratio = chords[:-1] / chords[1:]
    return ratio if scaling == "distance" else np.ones_like(ratio)


class _Layout:
    """Index structure of A (4S×4S) for one (N, closed); values depend only on σ."""

    def __init__(self, n: int, closed: bool) -> None:
        self.n = n
        self.closed = closed
        s = n if closed else n - 1
        self.s = s
        inner = np.arange(s - 1)
        r: list[np.ndarray] = []
        c: list[np.ndarray] = []
        kind: list[np.ndarray] = []

        def add(rows: object, cols: object, k: object) -> None:
            rows_a = np.atleast_1d(np.asarray(rows))
            r.append(rows_a)
            c.append(np.atleast_1d(np.asarray(cols)))
            kind.append(np.broadcast_to(np.asarray(k), rows_a.shape))

        seg = np.arange(s)
        # value kinds: 0 -> 1, 1 -> 2, 2 -> 3, 3 -> 6, 4 -> -σ_i, 5 -> -2σ_i², 6 -> -1,
        #              7 -> -2, 8 -> -3, 9 -> -6, 10 -> σ_last, 11 -> 2σ_last²
        add(4 * seg, 4 * seg, 0)  # a_i = x_i
        for k in range(4):  # a + b + c + d = x_{i+1}
            add(4 * seg + 1, 4 * seg + k, 0)
        add(4 * inner + 2, 4 * inner + 1, 0)  # C1: b + 2c + 3d - σ b_next
        add(4 * inner + 2, 4 * inner + 2, 1)
        add(4 * inner + 2, 4 * inner + 3, 2)
        add(4 * inner + 2, 4 * inner + 5, 4)
        add(4 * inner + 3, 4 * inner + 2, 1)  # C2: 2c + 6d - 2σ² c_next
        add(4 * inner + 3, 4 * inner + 3, 3)
        add(4 * inner + 3, 4 * inner + 6, 5)
        last = 4 * (s - 1)
        if closed:  # σ_last b_0 - (b + 2c + 3d)_last, 2σ_last² c_0 - (2c + 6d)_last
            add([last + 2] * 4, [1, last + 1, last + 2, last + 3], [10, 6, 7, 8])
            add([last + 3] * 3, [2, last + 2, last + 3], [11, 7, 9])
        else:  # b_0 = h_s, (b + 2c + 3d)_last = h_e
            add([last + 2], [1], 0)
            add([last + 3] * 3, [last + 1, last + 2, last + 3], [0, 1, 2])
        self.rows = np.concatenate(r).astype(np.int64)
        self.cols = np.concatenate(c).astype(np.int64)
        kind_a = np.concatenate(kind).astype(np.int64)
        table = np.array([1.0, 2.0, 3.0, 6.0, 0.0, 0.0, -1.0, -2.0, -3.0, -6.0, 0.0, 0.0])
        self._const = table[kind_a]
        self._i4 = np.flatnonzero(kind_a == 4)
        self._j4 = self.rows[self._i4] // 4  # joint index of -σ_i entries
        self._i5 = np.flatnonzero(kind_a == 5)
        self._j5 = self.rows[self._i5] // 4
        self._i10 = np.flatnonzero(kind_a == 10)
        self._i11 = np.flatnonzero(kind_a == 11)
        # RHS structure: P (4S×N) puts x_i in row 4i and x_{i+1} in row 4i+1
        p_rows = np.concatenate([4 * seg, 4 * seg + 1])
        p_cols = np.concatenate([seg, (seg + 1) % n])
        m = 4 * s
        self.P = sp.csc_matrix((np.ones(p_rows.size), (p_rows, p_cols)), shape=(m, n))
        self.start_row = last + 2  # open: b_0 = h_s
        self.end_row = last + 3  # open: end tangent = h_e
        self.B, self.C = self._extractors()

    def values(self, sigma: np.ndarray) -> np.ndarray:
        """Entries of A for the joint ratios ``sigma`` (S-1 inner, plus closing when closed)."""
        v = self._const.copy()
        v[self._i4] = -sigma[self._j4]
        v[self._i5] = -2.0 * sigma[self._j5] ** 2
        if self.closed:
            v[self._i10] = sigma[-1]
            v[self._i11] = 2.0 * sigma[-1] ** 2
        return v

    def matrix(self, sigma: np.ndarray) -> sp.csc_matrix:
        """A as a sparse CSC matrix."""
        m = 4 * self.s
        return sp.csc_matrix((self.values(sigma), (self.rows, self.cols)), shape=(m, m))

    def _extractors(self) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """B and C as sparse N × 4S matrices (node derivatives from coefficients)."""
        s = self.s
        eye = sp.identity(4 * s, format="csr")
        b = eye[1::4]
        c = 2.0 * eye[2::4]
        if not self.closed:
            last = 4 * (s - 1)
            b = sp.vstack([b, eye[last + 1] + 2.0 * eye[last + 2] + 3.0 * eye[last + 3]])
            c = sp.vstack([c, 2.0 * eye[last + 2] + 6.0 * eye[last + 3]])
        return sp.csr_matrix(b), sp.csr_matrix(c)

    def rhs(self, points: np.ndarray, heads: np.ndarray | None) -> np.ndarray:
        """q = P points (+ the tangent rows when open), (4S, 2)."""
        q = self.P @ points
        if heads is not None:
            q[self.start_row] = heads[0]
            q[self.end_row] = heads[1]
        return q


@functools.lru_cache(maxsize=64)
def _layout(n: int, closed: bool) -> _Layout:
    """The (cached) index structure for N nodes."""
    return _Layout(n, closed)


# --------------------------------------------------------------------------- moment form
# The fast path computes the same spline through its node moments (second derivatives in a
# global parameter u with knot spacings h_i = Δs_i, or h_i = 1 without scaling), which is
# equivalent to the coefficient system above: on segment i, x'_t = h_i x'_u and
# x''_t = h_i² x''_u, so the curvature (x'y'' - y'x'')/|x'|³ is the same. The moments solve
#
#   h_{i-1} M_{i-1} + 2(h_{i-1} + h_i) M_i + h_i M_{i+1}
#       = 6 (x_{i+1} - x_i)/h_i - 6 (x_i - x_{i-1})/h_{i-1}
#
# (cyclic when closed; open: 2h_0 M_0 + h_0 M_1 = 6 (x_1-x_0)/h_0 - 6 g_s and
# h M_{N-2} + 2h M_{N-1} = 6 g_e - 6 (x_{N-1}-x_{N-2})/h, g = the end tangents dP/du), and
# x'_u,i = (x_{i+1}-x_i)/h_i - h_i (2M_i + M_{i+1})/6 (x'_u,N-1 = g_e when open).


@njit(cache=True)
def _open_moment_map(h: np.ndarray) -> np.ndarray:
    """W = T⁻¹[R | r_s | r_e] (N, N+2): node moments from (node coordinates, g_s, g_e)."""
    n = h.size + 1
    sub = np.zeros(n)
    dia = np.zeros(n)
    sup = np.zeros(n)
    w = np.zeros((n, n + 2))
    dia[0] = 2.0 * h[0]
    sup[0] = h[0]
    w[0, 0] = -6.0 / h[0]
    w[0, 1] = 6.0 / h[0]
    w[0, n] = -6.0
    for i in range(1, n - 1):
        sub[i] = h[i - 1]
        dia[i] = 2.0 * (h[i - 1] + h[i])
        sup[i] = h[i]
        w[i, i - 1] = 6.0 / h[i - 1]
        w[i, i] = -6.0 / h[i] - 6.0 / h[i - 1]
        w[i, i + 1] = 6.0 / h[i]
    sub[n - 1] = h[n - 2]
    dia[n - 1] = 2.0 * h[n - 2]
    w[n - 1, n - 2] = 6.0 / h[n - 2]
    w[n - 1, n - 1] = -6.0 / h[n - 2]
    w[n - 1, n + 1] = 6.0
    for i in range(1, n):  # Thomas elimination (T is diagonally dominant: no pivoting)
        f = sub[i] / dia[i - 1]
        dia[i] -= f * sup[i - 1]
        for j in range(n + 2):
            w[i, j] -= f * w[i - 1, j]
    for j in range(n + 2):
        w[n - 1, j] /= dia[n - 1]
    for i in range(n - 2, -1, -1):
        for j in range(n + 2):
            w[i, j] = (w[i, j] - sup[i] * w[i + 1, j]) / dia[i]
    return w


@njit(cache=True)
def _open_moments(x: np.ndarray, h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Node moments M (N, 2) of the clamped spline through x (N, 2), end tangents g (2, 2)."""
    n = x.shape[0]
    sub = np.zeros(n)
    dia = np.zeros(n)
    sup = np.zeros(n)
    m = np.zeros((n, 2))
    dia[0] = 2.0 * h[0]
    sup[0] = h[0]
    for k in range(2):
        m[0, k] = 6.0 * ((x[1, k] - x[0, k]) / h[0] - g[0, k])
        m[n - 1, k] = 6.0 * (g[1, k] - (x[n - 1, k] - x[n - 2, k]) / h[n - 2])
    for i in range(1, n - 1):
        sub[i] = h[i - 1]
        dia[i] = 2.0 * (h[i - 1] + h[i])
        sup[i] = h[i]
        for k in range(2):
            m[i, k] = 6.0 * ((x[i + 1, k] - x[i, k]) / h[i] - (x[i, k] - x[i - 1, k]) / h[i - 1])
    sub[n - 1] = h[n - 2]
    dia[n - 1] = 2.0 * h[n - 2]
    for i in range(1, n):
        f = sub[i] / dia[i - 1]
        dia[i] -= f * sup[i - 1]
        for k in range(2):
            m[i, k] -= f * m[i - 1, k]
    for k in range(2):
        m[n - 1, k] /= dia[n - 1]
    for i in range(n - 2, -1, -1):
        for k in range(2):
            m[i, k] = (m[i, k] - sup[i] * m[i + 1, k]) / dia[i]
    return m


def _closed_moment_map(h: np.ndarray) -> np.ndarray:
    """W = T⁻¹R (N, N) for the periodic spline (dense; small N only)."""
    n = h.size
    hp = np.roll(h, 1)  # h_{i-1}
    i = np.arange(n)
    t = np.zeros((n, n))
    t[i, i] = 2.0 * (hp + h)
    t[i, (i - 1) % n] += hp
    t[i, (i + 1) % n] += h
    r = np.zeros((n, n))
    r[i, (i - 1) % n] += 6.0 / hp
    r[i, i] += -6.0 / h - 6.0 / hp
    r[i, (i + 1) % n] += 6.0 / h
    return np.linalg.solve(t, r)


def _moment_d1(
    x: np.ndarray, h: np.ndarray, m: np.ndarray, closed: bool, g_e: np.ndarray | None
) -> np.ndarray:
    """Node first derivatives x'_u (N, 2) from nodes, knot spacings and moments."""
    if closed:
        return _moment_d1_kernel(x, h, m, True, np.zeros(2))
    assert g_e is not None
    return _moment_d1_kernel(x, h, m, False, np.ascontiguousarray(g_e, dtype=float))


@njit(cache=True)
def _moment_d1_kernel(
    x: np.ndarray, h: np.ndarray, m: np.ndarray, closed: bool, g_e: np.ndarray
) -> np.ndarray:
    """x'_u,i = (x_{i+1} - x_i) / h_i - h_i (2 M_i + M_{i+1}) / 6 for the S segments
    (wrapping when closed), then g_e at the last node when open, (N, 2)."""
    n = x.shape[0]
    out = np.empty((n, 2))
    for i in range(h.size):
        j = (i + 1) % n
        for c in range(2):
            out[i, c] = (x[j, c] - x[i, c]) / h[i] - h[i] * (2.0 * m[i, c] + m[j, c]) / 6.0
    if not closed:
        out[n - 1, 0], out[n - 1, 1] = g_e[0], g_e[1]
    return out


def _knots(chords: np.ndarray, scaling: str) -> np.ndarray:
    return chords if scaling == "distance" else np.ones_like(chords)


def _moment_spline(
    pts: np.ndarray, closed: bool, h: np.ndarray, heads: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W, d1_u, M): the moment map and the node derivatives dP/du, d²P/du² (small N)."""
    if closed:
        w = _closed_moment_map(h)
        m = w @ pts
        g_e = None
    else:
        w = _open_moment_map(h)
        g = heads / np.array([[h[0]], [h[-1]]])  # dP/du = (dP/dt)/h at the ends
        m = w @ np.vstack([pts, g])
        g_e = g[1]
    return w, _moment_d1(pts, h, m, closed, g_e), m


def _end_tangents(
    points: np.ndarray,
    chords: np.ndarray,
    start_heading: float | None,
    end_heading: float | None,
    magnitude: str,
) -> np.ndarray:
    """(2, 2) rows h_s, h_e for the open boundary rows: m (cos ψ, sin ψ)."""
    d0 = points[1] - points[0]
    d1 = points[-1] - points[-2]
    ps = np.arctan2(d0[1], d0[0]) if start_heading is None else float(start_heading)
    pe = np.arctan2(d1[1], d1[0]) if end_heading is None else float(end_heading)
    ms, me = (chords[0], chords[-1]) if magnitude == "element_length" else (1.0, 1.0)
    return np.array([[ms * np.cos(ps), ms * np.sin(ps)], [me * np.cos(pe), me * np.sin(pe)]])


def _check_points(points: np.ndarray, closed: bool) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError("points must have shape (n, 2)")
    if pts.shape[0] < (3 if closed else 2):
        raise DegenerateReferenceError("too few points for a spline")
    if np.any(chord_lengths(pts, closed) <= 0.0):
        raise DegenerateReferenceError("the reference repeats a point")
    return pts


def spline_derivatives(
    points: np.ndarray,
    closed: bool,
    *,
    spline_scaling: str = "distance",
    start_heading: float | None = None,
    end_heading: float | None = None,
    heading_magnitude: str = "element_length",
) -> tuple[np.ndarray, np.ndarray]:
    """First and second parameter derivatives of the spline at its nodes (exact solve).

    Args:
        points: (N, 2) nodes.
        closed: periodic spline (else open with end headings).
        spline_scaling, start_heading, end_heading, heading_magnitude: see
            :class:`MinCurvParams` and :func:`min_curvature`.

    Returns:
        (d1, d2): each (N, 2), dP/dt and d²P/dt² at the nodes.
    """
    pts = _check_points(points, closed)
    lay = _layout(pts.shape[0], closed)
    chords = chord_lengths(pts, closed)
    sigma = _sigma(chords, closed, spline_scaling)
    if closed:
        coef = splu(lay.matrix(sigma)).solve(lay.rhs(pts, None))
        return lay.B @ coef, lay.C @ coef
    heads = _end_tangents(pts, chords, start_heading, end_heading, heading_magnitude)
    h = _knots(chords, spline_scaling)
    hn = np.concatenate([h, h[-1:]])[:, None]  # node i lies on segment i (the last on S-1)
    g = heads / np.array([[h[0]], [h[-1]]])
    m = _open_moments(pts, h, g)
    d1 = _moment_d1(pts, h, m, False, g[1])
    return d1 * hn, m * hn**2


def _curvature(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return cross / np.hypot(d1[:, 0], d1[:, 1]) ** 3


def spline_curvature(points: np.ndarray, closed: bool, **spline_options: object) -> np.ndarray:
    """Exact signed curvature (1/m, > 0 left) at the nodes of the spline through ``points``.

    ``spline_options`` are those of :func:`spline_derivatives`.
    """
    d1, d2 = spline_derivatives(points, closed, **spline_options)  # type: ignore[arg-type]
    return _curvature(d1, d2)


@njit(cache=True)
def _normals_from_d1(d1: np.ndarray) -> np.ndarray:
    """Unit left normals (-y', x')/|P'| from the node first derivatives, (N, 2)."""
    out = np.empty((d1.shape[0], 2))
    for i in range(d1.shape[0]):
        nrm = np.hypot(d1[i, 0], d1[i, 1])
        out[i, 0], out[i, 1] = -d1[i, 1] / nrm, d1[i, 0] / nrm
    return out
