r"""The linearised curvature κ(α) ≈ κ_ref + E α, the corridor bounds and the crossing check.

Linearised curvature
--------------------
The right-hand side of the spline system (:mod:`.spline`) is affine in α:
q_x(α) = q_x0 + M_x α with M_x = P diag(n_x), where P puts node i into the rows "a_i = x_i"
and "... = x_i" of segment i-1. Node derivatives are extracted by B and C (x'_i = b_i,
x''_i = 2c_i from segment i; the last open node uses b + 2c + 3d and 2c + 6d of segment
S-1). The first derivatives are **frozen** at the reference, x'⁰ = B A⁻¹ q_x0, so with
den = (x'⁰² + y'⁰²)^{3/2}

    κ(α) ≈ κ_ref + E α,                                                      (linearisation)
    E = D_x C A⁻¹ M_y - D_y C A⁻¹ M_x,  D_x = diag(x'⁰/den), D_y = diag(y'⁰/den),
    κ_ref = D_x C A⁻¹ q_y0 - D_y C A⁻¹ q_x0.

:func:`linearise` builds either E itself (dense, from the moment form; small N) or the
sparse pieces (A, q0, M_x, M_y, B, C) of the coefficient formulation (any N).

Constraints
-----------
With left normals and widths [w_r, w_l], the half-vehicle h = ``vehicle_width``/2:

    -(w_r,i - h) ≤ α_i ≤ (w_l,i - h)                                          (corridor)
    -κ_b ≤ κ_ref + E α ≤ κ_b                          (curvature bound, if ``kappa_bound``)
    |α_0| ≤ ``pin_tolerance`` (``pin_start``), |α_{N-1}| ≤ ... (``pin_end``)     (pins)

A pinned node's corridor row is replaced by its pin (a pinned node is where the caller put
it, e.g. the car). If any lower bound exceeds its upper bound, :class:`TooNarrowError` is
raised with the indices; if the corridor segments [r_i + lb_i n_i, r_i + ub_i n_i] of two
nodes at most ``normals_horizon`` apart intersect, :class:`CrossedNormalsError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.sparse.linalg import splu

from lmrace.core.localmap_geometry import chord_lengths
from lmrace.core.mincurv.errors import CrossedNormalsError, TooNarrowError
from lmrace.core.mincurv.params import MinCurvParams
from lmrace.core.mincurv.spline import (
    _check_points,
    _end_tangents,
    _knots,
    _Layout,
    _layout,
    _moment_spline,
    _normals_from_d1,
    _sigma,
)

__all__ = [
    "Linearisation",
    "check_normals_crossing",
    "corridor_bounds",
    "cut_crossings",
    "linearise",
]


def corridor_bounds(
    widths: np.ndarray,
    vehicle_width: float,
    *,
    normals_side: Literal["left", "right"] = "left",
    pin_start: bool = False,
    pin_end: bool = False,
    pin_tolerance: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Offset bounds (lb, ub) along the normals, from widths [w_right, w_left].

    Left normals: lb = -(w_r - h), ub = w_l - h; right normals swap the columns. A pinned
    node gets [-pin_tolerance, pin_tolerance] instead of its corridor.

    Raises:
        TooNarrowError: lb > ub somewhere (with the indices).
    """
    w = np.asarray(widths, dtype=float)
    if w.ndim != 2 or w.shape[1] != 2:
        raise ValueError("widths must have shape (n, 2): [w_right, w_left]")
    half = 0.5 * vehicle_width
    w_neg, w_pos = (w[:, 0], w[:, 1]) if normals_side == "left" else (w[:, 1], w[:, 0])
    lb = -(w_neg - half)
    ub = w_pos - half
    if pin_start:
        lb[0], ub[0] = -pin_tolerance, pin_tolerance
    if pin_end:
        lb[-1], ub[-1] = -pin_tolerance, pin_tolerance
    bad = np.flatnonzero(lb > ub)
    if bad.size:
        raise TooNarrowError(bad)
    return lb, ub


@njit(cache=True)
def _crossing_pairs(
    a: np.ndarray, b: np.ndarray, closed: bool, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """(k, 2) index pairs (i, j), j - i in 1..horizon, whose segments a-b cross strictly,
    and (k, 2) the parameters (u_i, u_j) in (0, 1) of the crossing along each, from a."""
    n = a.shape[0]
    out = np.empty((n * horizon, 2), dtype=np.int64)
    where = np.empty((n * horizon, 2))
    count = 0
    for i in range(n):
        p1x, p1y, p2x, p2y = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        ux, uy = p2x - p1x, p2y - p1y
        for k in range(1, horizon + 1):
            j = i + k
            if j >= n:
                if not closed:
                    break
                j -= n
            if j == i:
                break
            p3x, p3y, p4x, p4y = a[j, 0], a[j, 1], b[j, 0], b[j, 1]
            d1 = ux * (p3y - p1y) - uy * (p3x - p1x)
            d2 = ux * (p4y - p1y) - uy * (p4x - p1x)
            if d1 * d2 >= 0.0:
                continue
            vx, vy = p4x - p3x, p4y - p3y
            d3 = vx * (p1y - p3y) - vy * (p1x - p3x)
            d4 = vx * (p2y - p3y) - vy * (p2x - p3x)
            if d3 * d4 < 0.0:
                out[count, 0] = i
                out[count, 1] = j
                where[count, 0] = d3 / (d3 - d4)
                where[count, 1] = d1 / (d1 - d2)
                count += 1
    return out[:count], where[:count]


def check_normals_crossing(
    points: np.ndarray,
    normals: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    closed: bool,
    horizon: int = 10,
) -> None:
    """Raise :class:`CrossedNormalsError` if two corridor segments within ``horizon`` cross.

    Segment i runs from r_i + lb_i n_i to r_i + ub_i n_i; the pairs (i, i+k), k = 1..horizon
    (wrapping when closed), are tested with the strict orientation test.
    """
    a = np.ascontiguousarray(points + lb[:, None] * normals)
    b = np.ascontiguousarray(points + ub[:, None] * normals)
    pairs, where = _crossing_pairs(a, b, closed, int(min(horizon, points.shape[0] - 1)))
    if pairs.shape[0]:
        offsets = lb[pairs] + where * (ub[pairs] - lb[pairs])
        raise CrossedNormalsError(pairs, offsets)


def cut_crossings(
    widths: np.ndarray, err: CrossedNormalsError, vehicle_width: float, share: float, floor: float
) -> np.ndarray:
    """Widths [w_r, w_l] (N, 2) whose corridor segments end short of where they crossed.

    Corridor segments cross on the inside of a bend tighter than the corridor is wide, at
    offset o along each node's left normal (``err.offsets``, as
    :func:`check_normals_crossing` measures them). Each node of a crossing pair keeps its
    corridor on the other side, and on the crossing's side ends at ``share`` |o|
    (share < 1, so short of the crossing): w = min(w, h + share |o|) with h the half
    vehicle, at least ``floor`` (m); where the floor binds, the pair may still cross. The
    outside of the bend, where the racing line goes wide, is untouched.
    """
    if err.offsets is None:
        raise ValueError("cut_crossings needs the crossing offsets of check_normals_crossing")
    out = np.array(widths, dtype=float)
    nodes, offsets = err.pairs.ravel(), err.offsets.ravel()
    side = (offsets > 0).astype(int)  # left normals: o < 0 lies right (column 0)
    cut = np.maximum(0.5 * vehicle_width + share * np.abs(offsets), floor)
    np.minimum.at(out, (nodes, side), cut)
    return out


def _check_normals(points: np.ndarray, normals: np.ndarray, side: str, closed: bool) -> np.ndarray:
    nrm = np.asarray(normals, dtype=float)
    if nrm.shape != points.shape:
        raise ValueError("normals must have the shape of points (n, 2)")
    nrm = nrm / np.hypot(nrm[:, 0], nrm[:, 1])[:, None]
    nxt = (
        np.roll(points, -1, axis=0)
        if closed
        else np.vstack([points[1:], 2 * points[-1:] - points[-2:-1]])
    )
    prv = (
        np.roll(points, 1, axis=0)
        if closed
        else np.vstack([2 * points[:1] - points[1:2], points[:-1]])
    )
    t = nxt - prv
    cross = t[:, 0] * nrm[:, 1] - t[:, 1] * nrm[:, 0]
    left_share = np.mean(cross > 0)
    if (side == "left" and left_share < 0.5) or (side == "right" and left_share > 0.5):
        raise ValueError(f"the normals do not point {side} of the driving direction")
    return nrm


@dataclass
class Linearisation:
    """κ(α) ≈ κ_ref + E α around one reference (frozen first derivatives).

    Attributes:
        points, normals: (N, 2) reference nodes and unit left normals (as used in the QP).
        closed: whether the spline is periodic.
        kappa_ref: (N,) curvature of the reference spline at the nodes.
        d1: (N, 2) frozen first derivatives (x'⁰, y'⁰).
        dx, dy: (N,) x'⁰/den and y'⁰/den.
        E: (N, N) dense Jacobian, only built by the reduced (dense) path, else None.
        sparse: the sparse-form pieces (A, q0, B, C), only built for sparse solvers.
    """

    points: np.ndarray
    normals: np.ndarray
    closed: bool
    kappa_ref: np.ndarray
    d1: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    E: np.ndarray | None = None
    sparse: dict[str, object] | None = None
    heads: np.ndarray | None = None


def _prepare(
    points: np.ndarray,
    closed: bool,
    params: MinCurvParams,
    start_heading: float | None,
    end_heading: float | None,
) -> tuple[_Layout, np.ndarray, np.ndarray | None, bool]:
    pts = _check_points(points, closed)
    lay = _layout(pts.shape[0], closed)
    chords = chord_lengths(pts, closed)
    sigma = _sigma(chords, closed, params.spline_scaling)
    heads = None
    if not closed:
        heads = _end_tangents(pts, chords, start_heading, end_heading, params.heading_magnitude)
    return lay, sigma, heads, params.spline_scaling == "none"


def linearise(
    points: np.ndarray,
    closed: bool,
    params: MinCurvParams,
    *,
    normals: np.ndarray | None = None,
    start_heading: float | None = None,
    end_heading: float | None = None,
    dense: bool = True,
) -> Linearisation:
    """Build κ_ref and E (dense) or the sparse-form pieces of the QP around ``points``.

    Args:
        points: (N, 2) reference nodes.
        closed: periodic (else open with end headings).
        params: spline options.
        normals: (N, 2) unit **left** normals; None: the reference spline's own normals.
        start_heading, end_heading: open end headings from +x (rad); None: end chords.
        dense: build E (N×N) from A⁻¹[P | e] by one banded/sparse solve (small N), else
            the sparse matrices for the coefficient formulation (any N).
    """
    lay, sigma, heads, unit = _prepare(points, closed, params, start_heading, end_heading)
    pts = np.asarray(points, dtype=float)
    n = lay.n
    if dense:
        h = _knots(chord_lengths(pts, closed), params.spline_scaling)
        w, d1, d2 = _moment_spline(pts, closed, h, heads)
    else:
        a = lay.matrix(sigma)
        q0 = lay.rhs(pts, heads)
        coef = splu(a).solve(q0)
        d1, d2 = lay.B @ coef, lay.C @ coef
    nrm = _normals_from_d1(d1) if normals is None else np.asarray(normals, dtype=float)
    den = np.hypot(d1[:, 0], d1[:, 1]) ** 3
    dx, dy = d1[:, 0] / den, d1[:, 1] / den
    kref = dx * d2[:, 1] - dy * d2[:, 0]
    if dense:
        e = _sensitivity(np.ascontiguousarray(w), dx, dy, np.ascontiguousarray(nrm), n)
        return Linearisation(pts, nrm, closed, kref, d1, dx, dy, E=e, heads=heads)
    pieces = {
        "A": a,
        "q0": q0,
        "Mx": sp.csc_matrix(lay.P @ sp.diags(nrm[:, 0])),
        "My": sp.csc_matrix(lay.P @ sp.diags(nrm[:, 1])),
        "C": lay.C,
        "B": lay.B,
    }
    return Linearisation(pts, nrm, closed, kref, d1, dx, dy, sparse=pieces, heads=heads)


@njit(cache=True)
def _sensitivity(
    w: np.ndarray, dx: np.ndarray, dy: np.ndarray, nrm: np.ndarray, n: int
) -> np.ndarray:
    """E (n, n): E_ij = (∂M_i/∂x_j) (dx_i n_y,j - dy_i n_x,j), with ∂M_i/∂x_j = W_ij (the
    moment form's first n columns)."""
    e = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            e[i, j] = w[i, j] * (dx[i] * nrm[j, 1] - dy[i] * nrm[j, 0])
    return e


def _kappa_lin_sparse(lin: Linearisation, alpha: np.ndarray) -> np.ndarray:
    """κ_ref + Eα without forming E: one more sparse solve with the offset right-hand side."""
    sq = lin.sparse
    assert sq is not None
    rhs = np.stack([sq["Mx"] @ alpha, sq["My"] @ alpha], axis=1)  # type: ignore[operator]
    dc = splu(sq["A"]).solve(rhs)  # type: ignore[arg-type]
    d2 = sq["C"] @ dc  # type: ignore[operator]
    return lin.kappa_ref + lin.dx * d2[:, 1] - lin.dy * d2[:, 0]
