r"""The runtime QP solvers: the reduced dense form (DAQP or OSQP) and Clarabel on the sparse form.

Cost — project default is the CONSISTENT form
---------------------------------------------
    consistent (default):  J(α) = ‖κ_ref + E α‖² + λ‖α‖²                     (cost)
    tph (parity option):   J(α) = ½‖E α + 2κ_ref‖² + λ‖α‖²   (TPH's code, H = EᵀE, f = 2Eᵀκ_ref)

The consistent form is the linearised Σκ² itself; TPH's code doubles the linear term, so
its minimiser overshoots. λ (``ridge``, default 1e-6 m⁻⁴) is a tiny ridge that makes α
unique on near-straight segments, where E has an (almost) null space (a uniform sideways
shift of a straight line does not change its curvature, so EᵀE is nearly singular): among
paths of (nearly) equal curvature it picks the one with the smallest offsets. Its weight is
far below the curvature term of any real bend (a 0.1 m offset over 30 nodes costs 3e-7).

Sparse formulation (``backend="clarabel"``)
-------------------------------------------
The spline coefficients stay variables, A⁻¹ is never formed: in z = [α, c_x, c_y]

    min J  s.t.  A c_x = q_x0 + M_x α,  A c_y = q_y0 + M_y α,  κ = D_x C c_y - D_y C c_x,

plus the bounds, given to Clarabel through its direct API (no modelling layer); the
default for closed tracks and large N. :mod:`.oracle` states the same problem in cvxpy as
the tests' reference.

Reduced dense form (``backend="osqp"``, :class:`MinCurvSolver`)
---------------------------------------------------------------
The fast path for small repeated problems eliminates the coefficients: the moment form
(node second derivatives from a tridiagonal system, Thomas algorithm compiled with numba)
gives ∂M/∂x (N×N) and so E, and the reduced QP in α alone,

    min ½ αᵀ P α + qᵀα,  P = 2w(EᵀE + λ/w I),  q = 2w·shift·Eᵀκ_ref,  l ≤ [I; E] α ≤ u,

with fixed sparsity per N (P: dense upper triangle, A = [I; E]) is updated in place
(``update(q, l, u, Px, Ax)``) in a cached, warm-started OSQP instance. ADMM converges
slowly on this ill-conditioned problem (P inherits the near-null space of EᵀE, lifted only
by the tiny ridge), so it runs to a coarse tolerance (``eps_coarse``) and an exact
active-set step (:func:`_refine_active_set`, a KKT solve verified against every KKT
condition) finishes; only if that fails does ADMM continue to ``eps``. OSQP's own polish
is off (it prints). ``benchmarks/bench_trajopt.py`` prints the ADMM iterations per solve.

Dense active set (``backend="daqp"``, the local planner's default)
------------------------------------------------------------------
The same reduced QP, ½αᵀPα + qᵀα with the corridor as simple bounds l ≤ α ≤ u and
l_κ ≤ E α ≤ u_κ, is solved by DAQP (Arnström et al., 2022), a dual active-set method for
small dense QPs with a strictly convex P (the ridge λ makes it so). An active-set method
ends on the exact optimum of its working set, in a number of iterations that depends on
how many constraints are active, not on the conditioning that slows ADMM down, so its time
per step is flat (``benchmarks/bench_trajopt.py`` prints both). DAQP sets no signal
handler: a Ctrl-C during a solve is raised by Python as :class:`KeyboardInterrupt` when
the call returns, never mistaken for a failed solve.

The solver packages are imported inside the functions (importing this module stays cheap).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from lmrace.core.mincurv.errors import TrajoptError, _status_error
from lmrace.core.mincurv.linearise import Linearisation
from lmrace.core.mincurv.params import MinCurvParams

# --------------------------------------------------------------------------- cost


def _cost_terms(lin: Linearisation, params: MinCurvParams) -> tuple[float, float]:
    """(weight w, shift) so that the cost is w ‖Eα + shift κ_ref‖² + λ‖α‖²."""
    return (1.0, 1.0) if params.cost_form == "consistent" else (0.5, 2.0)


def _objective(
    lin: Linearisation, kappa_lin: np.ndarray, alpha: np.ndarray, params: MinCurvParams
) -> float:
    w, shift = _cost_terms(lin, params)
    r = kappa_lin + (shift - 1.0) * lin.kappa_ref
    return float(w * r @ r + params.ridge * alpha @ alpha)


# --------------------------------------------------------------------------- sparse form


def _sparse_qp(
    lin: Linearisation, lb: np.ndarray, ub: np.ndarray, params: MinCurvParams
) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, int, np.ndarray, np.ndarray]:
    """Stacked sparse QP in z = [α, c_x, c_y]: (P, q, A_eq, b_eq, n_eq, G, h) with G z ≤ h."""
    sq = lin.sparse
    assert sq is not None
    n = lin.points.shape[0]
    a = sq["A"]
    m = a.shape[0]  # type: ignore[union-attr]
    c_ex = sq["C"]
    # K z = κ (linearised, includes κ_ref through the equality constraints)
    k_mat = sp.hstack(
        [sp.csc_matrix((n, n)), -sp.diags(lin.dy) @ c_ex, sp.diags(lin.dx) @ c_ex], format="csc"
    )
    w, shift = _cost_terms(lin, params)
    ridge = sp.block_diag([sp.identity(n) * (2.0 * params.ridge), sp.csc_matrix((2 * m, 2 * m))])
    p_mat = sp.csc_matrix(2.0 * w * (k_mat.T @ k_mat) + ridge)
    q_vec = 2.0 * w * (shift - 1.0) * (k_mat.T @ lin.kappa_ref)
    zero_m = sp.csc_matrix((m, m))
    a_eq = sp.vstack(
        [
            sp.hstack([-sq["Mx"], a, zero_m]),  # type: ignore[list-item]
            sp.hstack([-sq["My"], zero_m, a]),  # type: ignore[list-item]
        ],
        format="csc",
    )
    q0 = sq["q0"]
    b_eq = np.concatenate([q0[:, 0], q0[:, 1]])  # type: ignore[index]
    sel = sp.hstack([sp.identity(n), sp.csc_matrix((n, 2 * m))], format="csc")
    g_rows = [sel, -sel]
    h_rows = [ub, -lb]
    if params.kappa_bound is not None:
        g_rows += [k_mat, -k_mat]
        h_rows += [np.full(n, params.kappa_bound)] * 2
    g = sp.vstack(g_rows, format="csc")
    h = np.concatenate(h_rows)
    return p_mat, q_vec, a_eq, b_eq, a_eq.shape[0], g, h


def _solve_clarabel(
    lin: Linearisation, lb: np.ndarray, ub: np.ndarray, params: MinCurvParams
) -> tuple[np.ndarray, str]:
    import clarabel

    p_mat, q_vec, a_eq, b_eq, n_eq, g, h = _sparse_qp(lin, lb, ub, params)
    a_all = sp.vstack([a_eq, g], format="csc")
    b_all = np.concatenate([b_eq, h])
    cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(g.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = params.clarabel_tol
    solver = clarabel.DefaultSolver(
        sp.triu(p_mat, format="csc"), q_vec, a_all, b_all, cones, settings
    )
    sol = solver.solve()
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        raise _status_error(status, "clarabel")
    return np.asarray(sol.x[: lin.points.shape[0]], dtype=float), status


# --------------------------------------------------------------------------- reduced form

DAQP_OPTIMAL = (1, 2)
"""DAQP exit flags of a solution: optimal, optimal with soft constraints relaxed."""
DAQP_INFEASIBLE = -1
"""DAQP exit flag of a primal infeasible QP."""
DAQP_INF = 1e30
"""DAQP's infinite bound (its ``DAQP_INF``): ±inf bounds are passed as ±this."""


def _solve_daqp(
    p_dense: np.ndarray, q: np.ndarray, e: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, str]:
    """min ½αᵀPα + qᵀα s.t. lo[:n] ≤ α ≤ hi[:n], lo[n:] ≤ Eα ≤ hi[n:] with DAQP (cold start).

    Args:
        p_dense: (n, n) P; q: (n,); e: (n, n) E; lo, hi: (2n,) bounds (±inf allowed).

    Returns:
        (α (n,), status text).

    Raises:
        InfeasibleError, SolverError: DAQP found no solution.
    """
    import daqp

    n = q.size
    upper = np.minimum(hi, DAQP_INF)
    lower = np.maximum(lo, -DAQP_INF)
    sense = np.zeros(2 * n, dtype=np.int32)
    x, _, flag, _ = daqp.solve(p_dense, q, e, upper, lower, sense)
    if flag in DAQP_OPTIMAL:
        return np.asarray(x, dtype=float), "daqp: optimal"
    if flag != DAQP_INFEASIBLE and not _daqp_feasible(e, upper, lower, sense):
        flag = DAQP_INFEASIBLE
    status = "primal infeasible" if flag == DAQP_INFEASIBLE else f"exit flag {flag}"
    raise _status_error(status, "daqp")


def _daqp_feasible(e: np.ndarray, upper: np.ndarray, lower: np.ndarray, sense: np.ndarray) -> bool:
    """Whether the constraints of a DAQP problem have a point at all: min ½‖α‖² over them.

    DAQP's active set can cycle (exit flag -2) on a QP whose constraints are infeasible
    but ill-conditioned (an impossible curvature bound on a ring): the best-conditioned
    QP over the same constraints tells an infeasible problem from a solver failure."""
    import daqp

    n = e.shape[1]
    _, _, flag, _ = daqp.solve(np.eye(n), np.zeros(n), e, upper, lower, sense)
    return flag != DAQP_INFEASIBLE


def _osqp_status(res: object, name: str) -> str:
    """The status of a finished OSQP solve, or the error it stands for.

    OSQP catches Ctrl-C itself while it iterates (its own SIGINT handler, restored after
    the solve) and returns "interrupted"; Python never sees the signal. That status is the
    user's interrupt, not a solver failure, so it is raised as :class:`KeyboardInterrupt`.
    """
    import osqp

    info = res.info  # type: ignore[attr-defined]
    val = info.status_val
    if val in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
        return str(info.status)
    if val == osqp.SolverStatus.OSQP_SIGINT:
        raise KeyboardInterrupt(f"{name}: interrupted")
    raise _status_error(str(info.status), name)


def _osqp_settings(params: MinCurvParams) -> dict[str, object]:
    return {
        "verbose": False,
        "eps_abs": params.eps,
        "eps_rel": params.eps,
        "max_iter": params.max_iter,
        "polishing": False,  # OSQP prints on polishing; see _refine_active_set
        "warm_starting": True,
    }


class _ReducedQP:
    """One cached OSQP instance for the reduced QP of size N: min ½αᵀPα + qᵀα, l ≤ [I; E]α ≤ u.

    Each solve runs ADMM to the coarse tolerance ``eps_coarse``, then makes the result exact
    with :func:`_refine_active_set`; only if that fails is ADMM continued (warm) to ``eps``
    and refined again. A result that is still not verified is returned as ADMM left it.
    """

    def __init__(self, n: int, params: MinCurvParams) -> None:
        self.n = n
        self.p_rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        self.p_cols = np.repeat(np.arange(n), np.arange(1, n + 1))
        self._p_indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        # A = [I; E]: column j holds row j (identity) then rows n..2n-1 (E[:, j])
        self._a_rows = np.concatenate([np.concatenate([[j], n + np.arange(n)]) for j in range(n)])
        self._a_indptr = np.arange(0, n * (n + 1) + 1, n + 1)
        self._full = np.empty((n + 1, n))
        self._full[0] = 1.0
        self._a_dense = np.zeros((2 * n, n))
        self._a_dense[:n] = np.eye(n)
        self.solver: object | None = None
        self.params = params
        self.admm_iterations = 0

    def solve(
        self, p_dense: np.ndarray, q: np.ndarray, e: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, str]:
        import osqp

        n, prm = self.n, self.params
        px = p_dense[self.p_rows, self.p_cols]
        self._full[1:] = e
        ax = self._full.T.ravel()  # column j: [1, E[0, j], ..., E[n-1, j]]
        solver = self.solver
        if solver is None:
            p_mat = sp.csc_matrix((px, self.p_rows, self._p_indptr), shape=(n, n))
            a_mat = sp.csc_matrix((ax, self._a_rows, self._a_indptr), shape=(2 * n, n))
            solver = osqp.OSQP()
            settings = _osqp_settings(prm)
            settings["eps_abs"] = settings["eps_rel"] = prm.eps_coarse
            solver.setup(p_mat, q, a_mat, lo, hi, **settings)
            self.solver = solver
        else:
            solver.update(q=q, l=lo, u=hi, Px=px, Ax=ax)  # type: ignore[attr-defined]
        self._a_dense[n:] = e
        res = solver.solve(raise_error=False)  # type: ignore[attr-defined]
        self.admm_iterations = int(res.info.iter)
        try:
            status = _osqp_status(res, "osqp")
        except TrajoptError:
            self.solver = None  # a failed solve leaves bad warm-start data: rebuild next time
            raise
        exact = _refine_active_set(p_dense, q, self._a_dense, lo, hi, res.x, res.y)
        if exact is not None:
            return exact, status + " (exact)"
        solver.update_settings(eps_abs=prm.eps, eps_rel=prm.eps)  # type: ignore[attr-defined]
        res = solver.solve(raise_error=False)  # type: ignore[attr-defined]
        solver.update_settings(eps_abs=prm.eps_coarse, eps_rel=prm.eps_coarse)  # type: ignore[attr-defined]
        self.admm_iterations += int(res.info.iter)
        status = _osqp_status(res, "osqp")
        exact = _refine_active_set(p_dense, q, self._a_dense, lo, hi, res.x, res.y)
        if exact is not None:
            return exact, status + " (exact)"
        return np.asarray(res.x, dtype=float).copy(), status


def _refine_active_set(
    p: np.ndarray,
    q: np.ndarray,
    a: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    max_steps: int = 6,
    tol: float = 1e-9,
) -> np.ndarray | None:
    """Exact minimiser of ½xᵀPx + qᵀx s.t. lo ≤ Ax ≤ hi near an ADMM solution (x, y), or None.

    The active set is guessed as in OSQP's polish (row i active at its lower bound if
    z_i - l_i < -y_i, at its upper bound if u_i - z_i < y_i, z = Ax; OSQP's own polish prints
    to stdout, so it is off). The equality-constrained QP on that set is solved through its
    KKT system [P Aₐᵀ; Aₐ 0]; then, primal-dual active-set style, rows that are violated
    are added and active rows whose multipliers have the wrong sign (y < 0 at an upper bound,
    y > 0 at a lower one) are dropped, up to ``max_steps`` solves. A point is returned only
    when it satisfies all KKT conditions, so it is the QP's exact optimum.
    """
    z = a @ x
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    eq = lo == hi
    low = ((z - lo < -y) & fin_lo) | eq
    up = (hi - z < y) & fin_hi & ~low
    n = x.size
    for _ in range(max_steps):
        act = low | up
        k = int(act.sum())
        a_act = a[act]
        kkt = np.zeros((n + k, n + k))
        kkt[:n, :n] = p
        kkt[:n, n:] = a_act.T
        kkt[n:, :n] = a_act
        rhs = np.concatenate([-q, np.where(low, lo, hi)[act]])
        try:
            sol = np.linalg.solve(kkt, rhs)
        except np.linalg.LinAlgError:
            return None
        xs = sol[:n]
        ys = np.zeros(lo.size)
        ys[act] = sol[n:]
        zs = a @ xs
        scale = tol * (1.0 + np.abs(zs))
        add_lo = (zs < lo - scale) & ~act
        add_hi = (zs > hi + scale) & ~act
        ytol = tol * (1.0 + np.max(np.abs(ys), initial=0.0))
        drop = ((low & (ys > ytol)) | (up & (ys < -ytol))) & ~eq
        viol = np.any((zs < lo - scale) | (zs > hi + scale))
        if not (viol or np.any(drop)):
            return xs
        new_low = (low & ~drop) | add_lo
        new_up = (up & ~drop) | add_hi
        if np.array_equal(new_low, low) and np.array_equal(new_up, up):
            return None
        low, up = new_low, new_up
    return None


def _reduced_data(
    lin: Linearisation,
    lb: np.ndarray,
    ub: np.ndarray,
    params: MinCurvParams,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(P, q, E, l, u) of the reduced QP; ``prior`` = (weights w_c m (N,), offsets ᾱ (N,))
    adds the consistency term of :mod:`.prior`."""
    e = lin.E
    assert e is not None
    n = e.shape[0]
    w, shift = _cost_terms(lin, params)
    p_dense = 2.0 * w * (e.T @ e)
    diagonal = p_dense.reshape(-1)[:: n + 1]  # a view of P's diagonal
    diagonal += 2.0 * params.ridge
    q = 2.0 * w * shift * (e.T @ lin.kappa_ref)
    if prior is not None:
        weights, offsets = prior
        diagonal += 2.0 * weights
        q = q - 2.0 * weights * offsets
    inf = np.inf
    kb = params.kappa_bound
    klo = np.full(n, -inf) if kb is None else -kb - lin.kappa_ref
    khi = np.full(n, inf) if kb is None else kb - lin.kappa_ref
    return p_dense, q, e, np.concatenate([lb, klo]), np.concatenate([ub, khi])
