r"""The driver: :func:`min_curvature`, the cached fast path :class:`MinCurvSolver`, the result.

Decision variable and path
--------------------------
Reference nodes r_i ∈ R², unit left normals n_i, i = 0..N-1. The decision variable is the
vector of lateral offsets α ∈ R^N and the new path nodes are

    p_i = r_i + α_i n_i.                                                     (path)

The spline (:mod:`.spline`) is linearised around the reference (:mod:`.linearise`), the
QP is solved by one backend (:mod:`.solvers`; ``auto`` picks the reduced OSQP form for
small N and Clarabel on the sparse form otherwise) and the result is checked against the
exact spline through the new nodes.

Open segments and where they start
----------------------------------
An open segment's start is pinned to its first node with the heading ``start_heading``.

* car-anchored (local maps, recommended): :func:`anchor_reference` prepends the car's
  position (in the vehicle frame (0, 0)) and the caller passes ``start_heading`` = the
  car's heading (0 in the vehicle frame) with ``pin_start=True``: the path starts at the car
  along its heading.
* centre-line pin (author's parity): pass the local centre line as it is with
  ``pin_start=True`` and ``start_heading=None`` (the first chord's heading): the path starts
  at the first centre point (behind the car on a local map) within ±``pin_tolerance``.

``end_heading=None`` uses the last chord's heading of the reference.

Linearisation error
-------------------
After each solve the exact curvature κ_exact(α) of the cubic spline through the new nodes
(same construction, chords recomputed) is compared with κ_ref + E α; the maximum absolute
difference is stored per solve in :attr:`MinCurvResult.linearisation_errors`.

Iterations (optional)
---------------------
With ``iterations`` > 1 the QP is re-linearised around its own result: the new reference is
the path p, its normals are the new spline normals, the bounds move with it (lb - α,
ub - α) and, for k < ``iterations_min``, the step is damped to α k / iterations_min. It
stops when the linearisation error is at most ``curvature_error_allowed``.

Known artefact: the ring
------------------------
Frozen first derivatives model a uniform offset of a circle (radius R, offset ρ to the
outside) as κ_lin = (R + ρ)/R², i.e. *growing* with the radius, while the true curvature is
1/(R + ρ). On a constant-width ring the QP (either cost form) therefore moves to the
**inner** boundary, although the outer one has less curvature; the reported linearisation
error there is |1/(R-w) - (R-w)/R²|. Re-linearising does not help (the model has the wrong
sign at every radius). On real tracks the shape term dominates and the method works.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit

from lmrace.core.localmap_geometry import nearest_on_segments
from lmrace.core.mincurv.linearise import (
    Linearisation,
    _check_normals,
    _kappa_lin_sparse,
    check_normals_crossing,
    corridor_bounds,
    linearise,
)
from lmrace.core.mincurv.params import Backend, MinCurvParams
from lmrace.core.mincurv.prior import offsets_along_normals
from lmrace.core.mincurv.solvers import (
    _objective,
    _reduced_data,
    _ReducedQP,
    _solve_clarabel,
    _solve_daqp,
)
from lmrace.core.mincurv.spline import _check_points, spline_curvature

__all__ = ["MinCurvResult", "MinCurvSolver", "anchor_reference", "min_curvature"]

DENSE_BACKENDS = ("daqp", "osqp")
"""Backends that solve the reduced QP in α alone, on a dense E."""


@dataclass(frozen=True)
class MinCurvResult:
    """The outcome of :func:`min_curvature` / :meth:`MinCurvSolver.solve`.

    Attributes:
        alpha: (N,) offsets along ``normals`` relative to the *input* reference (m).
        points: (N, 2) path nodes r + α n.
        normals: (N, 2) unit left normals of the input reference (as used in pass 1).
        kappa: (N,) exact curvature of the spline through ``points`` (1/m); the linearised
            one with ``params.exact_curvature`` False and a single iteration.
        kappa_lin: (N,) linearised curvature κ_ref + Eα of the last solve (1/m).
        kappa_ref: (N,) curvature of the input reference spline (1/m).
        linearisation_errors: max |κ_exact - κ_lin| after each solve (1/m).
        cost: objective value of the last QP, in the chosen ``cost_form``.
        lower, upper: (N,) offset bounds of pass 1 (m).
        backend: the solver that produced the result.
        status: the solver's status text of the last solve.
        solve_time: wall time of all solves including matrix builds (s).
        closed: whether the path is a loop.
        start_heading, end_heading: open only, the end headings the spline was built with
            (rad from +x; the reference's end chords unless given), so that
            ``spline_curvature(points, False, start_heading=..., end_heading=...)``
            reproduces ``kappa``.
    """

    alpha: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    kappa: np.ndarray
    kappa_lin: np.ndarray
    kappa_ref: np.ndarray
    linearisation_errors: tuple[float, ...]
    cost: float
    lower: np.ndarray
    upper: np.ndarray
    backend: str
    status: str
    solve_time: float
    closed: bool = True
    start_heading: float | None = None
    end_heading: float | None = None

    @property
    def linearisation_error(self) -> float:
        """Linearisation error of the last solve (1/m)."""
        return self.linearisation_errors[-1]

    @property
    def iterations(self) -> int:
        """Number of QP solves."""
        return len(self.linearisation_errors)

    @property
    def sum_sq_curvature(self) -> float:
        """Σ κ² over the nodes (1/m²), of :attr:`kappa`."""
        return float(np.sum(self.kappa**2))


def anchor_reference(
    points: np.ndarray,
    widths: np.ndarray,
    position: np.ndarray | tuple[float, float] = (0.0, 0.0),
    min_gap: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Prepend ``position`` (the car) to an open reference, dropping the nodes behind it.

    The car is projected on the polyline; nodes up to the projection plus ``min_gap``
    (default: half the mean spacing) are dropped, and the car becomes node 0 with the
    widths at the projection shifted by its lateral offset (w_r + d, w_l - d, d > 0 left).
    Use with ``pin_start=True`` and ``start_heading`` = the car's heading.

    Returns:
        (points, widths) of the anchored reference, (M, 2) each.
    """
    pts = np.ascontiguousarray(points, dtype=float)
    wid = np.ascontiguousarray(widths, dtype=float)
    cx, cy = (float(v) for v in np.asarray(position, dtype=float).reshape(2))
    if min_gap is None:
        seg = pts[1:] - pts[:-1]
        min_gap = 0.5 * float(np.mean(np.sqrt(seg[:, 0] ** 2 + seg[:, 1] ** 2)))
    return _anchor(pts, wid, cx, cy, float(min_gap))


@njit(cache=True)
def _anchor(
    pts: np.ndarray, wid: np.ndarray, cx: float, cy: float, gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`anchor_reference` with the gap given (m): the car (cx, cy) projected on the
    polyline ``pts`` (n, 2) at arc length s_car, the nodes with s > s_car + gap kept, the
    car prepended with the widths ``wid`` (n, 2) at its projection shifted by its lateral
    offset d (> 0 left): (w_r + d, w_l - d)."""
    n = pts.shape[0]
    start, seg = pts[:-1], pts[1:] - pts[:-1]
    len2 = seg[:, 0] * seg[:, 0] + seg[:, 1] * seg[:, 1]
    seg_len = np.sqrt(len2)
    i, t, _ = nearest_on_segments(start, seg, len2, cx, cy)
    s_nodes = np.zeros(n)
    for j in range(n - 1):
        s_nodes[j + 1] = s_nodes[j] + seg_len[j]
    s_car = s_nodes[i] + t * seg_len[i]
    keep = s_nodes > s_car + gap
    m = int(keep.sum()) + 1
    out_p, out_w = np.empty((m, 2)), np.empty((m, 2))
    d = (seg[i, 0] * (cy - pts[i, 1]) - seg[i, 1] * (cx - pts[i, 0])) / seg_len[i]
    out_p[0, 0], out_p[0, 1] = cx, cy
    out_w[0, 0] = wid[i, 0] + t * (wid[i + 1, 0] - wid[i, 0]) + d
    out_w[0, 1] = wid[i, 1] + t * (wid[i + 1, 1] - wid[i, 1]) + -d
    k = 1
    for j in range(n):
        if keep[j]:
            out_p[k, 0], out_p[k, 1] = pts[j, 0], pts[j, 1]
            out_w[k, 0], out_w[k, 1] = wid[j, 0], wid[j, 1]
            k += 1
    return out_p, out_w


def _pick_backend(n: int, params: MinCurvParams) -> str:
    if params.backend != "auto":
        return params.backend
    return "osqp" if n <= params.dense_max_points else "clarabel"


class MinCurvSolver:
    """The fast path: repeated minimum-curvature solves of the reduced dense QP.

    With ``params.backend == "daqp"`` every solve is a cold DAQP call (an active-set
    method: exact and flat in time, no state to cache). Otherwise (``osqp``, and ``auto``)
    one :class:`osqp.OSQP` object is set up per (N, closed) the first time that size is
    seen, with the fixed sparsity of the reduced QP (P dense upper triangle, A = [I; E]);
    later calls only rebuild the numbers (banded spline solve, E, P, bounds) and call
    ``update(q, l, u, Px, Ax)`` + a warm-started ``solve``. With ``spline_scaling="none"``
    the spline solve itself is cached per N. Not thread-safe; one solver per planner.
    """

    def __init__(self, params: MinCurvParams | None = None) -> None:
        self.params = params or MinCurvParams()
        self._qps: dict[tuple[int, bool], _ReducedQP] = {}

    def solve(
        self,
        points: np.ndarray,
        widths: np.ndarray,
        *,
        closed: bool = False,
        normals: np.ndarray | None = None,
        normals_side: Literal["left", "right"] = "left",
        start_heading: float | None = None,
        end_heading: float | None = None,
        pin_start: bool = False,
        pin_end: bool = False,
        prior_path: np.ndarray | None = None,
        prior_weight: float = 0.0,
    ) -> MinCurvResult:
        """Solve one problem with the reduced form (arguments as :func:`min_curvature`):
        DAQP when ``params.backend`` is ``daqp``, else the cached OSQP instances."""
        return min_curvature(
            points,
            widths,
            closed=closed,
            normals=normals,
            normals_side=normals_side,
            start_heading=start_heading,
            end_heading=end_heading,
            pin_start=pin_start,
            pin_end=pin_end,
            prior_path=prior_path,
            prior_weight=prior_weight,
            params=self.params,
            backend="daqp" if self.params.backend == "daqp" else "osqp",
            _solver=self,
        )

    def _qp(self, n: int, closed: bool) -> _ReducedQP:
        key = (n, closed)
        qp = self._qps.get(key)
        if qp is None:
            qp = self._qps[key] = _ReducedQP(n, self.params)
        return qp


def _solve_once(
    lin: Linearisation,
    lb: np.ndarray,
    ub: np.ndarray,
    params: MinCurvParams,
    backend: str,
    solver: MinCurvSolver | None,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """One QP solve: (alpha, kappa_lin, status)."""
    if backend == "osqp":
        solver = solver or MinCurvSolver(params)
        data = _reduced_data(lin, lb, ub, params, prior)
        alpha, status = solver._qp(lin.points.shape[0], lin.closed).solve(*data)
        assert lin.E is not None
        return alpha, lin.kappa_ref + lin.E @ alpha, status
    if backend == "daqp":
        alpha, status = _solve_daqp(*_reduced_data(lin, lb, ub, params, prior))
        assert lin.E is not None
        return alpha, lin.kappa_ref + lin.E @ alpha, status
    if backend == "clarabel":
        alpha, status = _solve_clarabel(lin, lb, ub, params)
    elif backend == "cvxpy-clarabel":
        from lmrace.core.mincurv.oracle import solve_cvxpy  # the test oracle (needs cvxpy)

        alpha, status = solve_cvxpy(lin, lb, ub, params)
    else:
        raise ValueError(f"unknown backend {backend!r}")
    return alpha, _kappa_lin_sparse(lin, alpha), status


def min_curvature(
    points: np.ndarray,
    widths: np.ndarray,
    *,
    closed: bool,
    normals: np.ndarray | None = None,
    normals_side: Literal["left", "right"] = "left",
    start_heading: float | None = None,
    end_heading: float | None = None,
    pin_start: bool = False,
    pin_end: bool = False,
    prior_path: np.ndarray | None = None,
    prior_weight: float = 0.0,
    params: MinCurvParams | None = None,
    backend: Backend | None = None,
    _solver: MinCurvSolver | None = None,
) -> MinCurvResult:
    """Minimum-curvature offsets of a closed track or an open segment.

    Args:
        points: (N, 2) reference nodes (m), in driving order; closed tracks do not repeat
            the first node.
        widths: (N, 2) [w_right, w_left] distances to the boundaries (m).
        closed: periodic track (else an open segment).
        normals: (N, 2) unit normals along which α is measured; None: the reference
            spline's own left normals. Their side must be stated by ``normals_side``.
        normals_side: which side ``normals`` point to; it decides which width column bounds
            positive α (left: w_left).
        start_heading, end_heading: open end headings from +x (rad); None: end chords.
        pin_start, pin_end: pin the first/last node to ±``pin_tolerance``.
        prior_path: (M, 2) a path to stay near (the previous plan, in this frame): adds
            the consistency term ``prior_weight`` Σ (α_i - ᾱ_i)² of :mod:`.prior` over the
            nodes whose normal line crosses it (first solve only; dense backends only).
        prior_weight: w_c of that term (1/m⁴).
        params: QP parameters; ``backend`` overrides ``params.backend``.

    Returns:
        The result with α (along ``normals``), the path, exact and linearised curvature and
        the linearisation error of every solve.

    Raises:
        TooNarrowError, CrossedNormalsError, InfeasibleError, SolverError.
    """
    params = params or MinCurvParams()
    t0 = time.perf_counter()
    pts = _check_points(points, closed)
    n = pts.shape[0]
    chosen = backend or _pick_backend(n, params)
    chosen = _pick_backend(n, params) if chosen == "auto" else chosen
    dense = chosen in DENSE_BACKENDS
    use_prior = prior_path is not None and prior_weight > 0.0
    if use_prior and not dense:
        raise ValueError(f"prior_path needs a dense backend {DENSE_BACKENDS}, not {chosen!r}")
    sign = 1.0
    if normals is not None:
        nrm = _check_normals(pts, normals, normals_side, closed)
        if normals_side == "right":
            nrm, sign = -nrm, -1.0
    else:
        nrm = None
    # internally the normals point left; widths are always [right, left]
    lb, ub = corridor_bounds(
        widths,
        params.vehicle_width,
        pin_start=pin_start and not closed,
        pin_end=pin_end and not closed,
        pin_tolerance=params.pin_tolerance,
    )
    if not closed:  # fix the end headings once, so every solve and check uses the same ones
        d0, d1 = pts[1] - pts[0], pts[-1] - pts[-2]
        if start_heading is None:
            start_heading = float(np.arctan2(d0[1], d0[0]))
        if end_heading is None:
            end_heading = float(np.arctan2(d1[1], d1[0]))
    ref, ref_normals = pts, nrm
    total = np.zeros(n)
    errors: list[float] = []
    first_normals: np.ndarray | None = None
    kappa_ref0: np.ndarray | None = None
    status, cost, kappa_lin, kappa_exact = "", 0.0, np.zeros(n), np.zeros(n)
    path = pts
    spline_kw = {
        "spline_scaling": params.spline_scaling,
        "start_heading": start_heading,
        "end_heading": end_heading,
        "heading_magnitude": params.heading_magnitude,
    }
    for k in range(1, max(params.iterations, 1) + 1):
        lin = linearise(
            ref,
            closed,
            params,
            normals=ref_normals,
            start_heading=start_heading,
            end_heading=end_heading,
            dense=dense,
        )
        if first_normals is None:
            first_normals, kappa_ref0 = lin.normals, lin.kappa_ref
        lo, hi = lb - total, ub - total
        if k == 1 and params.check_normals:
            check_normals_crossing(ref, lin.normals, lo, hi, closed, params.normals_horizon)
        prior = None
        if use_prior and k == 1:
            reach = float(np.max(np.maximum(np.abs(lo), np.abs(hi))[np.isfinite(lo)]))
            offsets, found = offsets_along_normals(ref, lin.normals, prior_path, reach)
            prior = (prior_weight * found, offsets)
        alpha, kappa_lin, status = _solve_once(lin, lo, hi, params, chosen, _solver, prior)
        cost = _objective(lin, kappa_lin, alpha, params)
        if params.iterations > 1 and k < params.iterations_min:
            alpha = alpha * (k / params.iterations_min)
            kappa_lin = lin.kappa_ref + (kappa_lin - lin.kappa_ref) * (k / params.iterations_min)
        path = ref + alpha[:, None] * lin.normals
        if params.exact_curvature or params.iterations > 1:
            kappa_exact = spline_curvature(path, closed, **spline_kw)
            errors.append(float(np.max(np.abs(kappa_exact - kappa_lin))))
        else:
            kappa_exact = kappa_lin
            errors.append(math.nan)
        total = total + alpha * np.einsum("ij,ij->i", lin.normals, first_normals)
        if k >= params.iterations or (
            k >= min(params.iterations_min, params.iterations)
            and errors[-1] <= params.curvature_error_allowed
        ):
            break
        ref, ref_normals = path, None
    assert first_normals is not None and kappa_ref0 is not None
    # α relative to the input reference along its (pass-1) normals
    alpha_total = np.einsum("ij,ij->i", path - pts, first_normals)
    return MinCurvResult(
        alpha=sign * alpha_total,
        points=path,
        normals=sign * first_normals,
        kappa=kappa_exact,
        kappa_lin=kappa_lin,
        kappa_ref=kappa_ref0,
        linearisation_errors=tuple(errors),
        cost=cost,
        lower=lb if sign > 0 else -ub,
        upper=ub if sign > 0 else -lb,
        backend=chosen,
        status=status,
        solve_time=time.perf_counter() - t0,
        closed=closed,
        start_heading=start_heading,
        end_heading=end_heading,
    )
