r"""The reference formulation in cvxpy: the tests' oracle (``backend="cvxpy-clarabel"``).

It states the sparse coefficient formulation of :mod:`.solvers` through cvxpy, never
forming A⁻¹: variables α (N), c_x, c_y (4S),

    min J  s.t.  A c_x = q_x0 + M_x α,  A c_y = q_y0 + M_y α,  κ = D_x C c_y - D_y C c_x,

plus the bounds, solved by Clarabel. cvxpy is a ``dev`` dependency: the runtime never
imports this module (the driver loads it only when this backend is asked for), so it is
slow (cvxpy compiles the problem on every call) and meant for tests and benchmarks.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from lmrace.core.mincurv.errors import SolverError, _status_error
from lmrace.core.mincurv.linearise import Linearisation
from lmrace.core.mincurv.params import MinCurvParams
from lmrace.core.mincurv.solvers import _cost_terms

__all__ = ["solve_cvxpy"]

SOLVER = "CLARABEL"


def solve_cvxpy(
    lin: Linearisation,
    lb: np.ndarray,
    ub: np.ndarray,
    params: MinCurvParams,
) -> tuple[np.ndarray, str]:
    """Reference solution: the sparse coefficient formulation in cvxpy, solved by Clarabel.

    Variables α (N), c_x, c_y (4S); A c = q0 + M α; κ = D_x C c_y - D_y C c_x.

    Returns:
        (alpha, status).
    """
    if lin.sparse is None:
        raise ValueError("solve_cvxpy needs a sparse linearisation (dense=False)")
    sq = lin.sparse
    n = lin.points.shape[0]
    m = sq["A"].shape[0]  # type: ignore[union-attr]
    alpha = cp.Variable(n)
    cx = cp.Variable(m)
    cy = cp.Variable(m)
    c_ex = sq["C"]
    kappa = cp.multiply(lin.dx, c_ex @ cy) - cp.multiply(lin.dy, c_ex @ cx)
    q0 = sq["q0"]
    cons = [
        sq["A"] @ cx == q0[:, 0] + sq["Mx"] @ alpha,  # type: ignore[index, operator]
        sq["A"] @ cy == q0[:, 1] + sq["My"] @ alpha,  # type: ignore[index, operator]
        alpha >= lb,
        alpha <= ub,
    ]
    if params.kappa_bound is not None:
        cons += [kappa <= params.kappa_bound, kappa >= -params.kappa_bound]
    w, shift = _cost_terms(lin, params)
    cost = w * cp.sum_squares(kappa + (shift - 1.0) * lin.kappa_ref)
    cost = cost + params.ridge * cp.sum_squares(alpha)
    prob = cp.Problem(cp.Minimize(cost), cons)
    tol = params.clarabel_tol
    kwargs = {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}
    try:
        prob.solve(solver=SOLVER, **kwargs)
    except cp.error.SolverError as exc:
        raise SolverError(f"cvxpy/{SOLVER}: {exc}") from None
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise _status_error(prob.status, f"cvxpy/{SOLVER}")
    return np.asarray(alpha.value, dtype=float), prob.status
