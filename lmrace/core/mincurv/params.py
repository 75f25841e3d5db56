"""Parameters of the minimum-curvature QP and the names of its solvers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["Backend", "MinCurvParams"]

Backend = Literal["auto", "daqp", "osqp", "clarabel", "cvxpy-clarabel"]
"""``daqp``: reduced dense QP by a dual active-set method (:mod:`.solvers`, the local
planner's default); ``osqp``: the same reduced QP by cached, warm-started ADMM with an
exact active-set step;
``clarabel``: sparse coefficient formulation (whole tracks); ``auto``: one of the two by N;
``cvxpy-clarabel``: the cvxpy reference formulation (:mod:`.oracle`), a test oracle that
needs the ``dev`` extra."""


@dataclass(frozen=True)
class MinCurvParams:
    """Parameters of the minimum-curvature QP (the math: :mod:`lmrace.core.mincurv`)."""

    vehicle_width: float = 0.0
    """Width excluded from the corridor, half on each side (m)."""
    kappa_bound: float | None = None
    """Bound on |κ_ref + Eα| at every node (1/m); None for no bound."""
    cost_form: Literal["consistent", "tph"] = "consistent"
    """``consistent``: ‖κ_ref + Eα‖² (default); ``tph``: ½‖Eα + 2κ_ref‖² (TPH's code)."""
    spline_scaling: Literal["distance", "none"] = "distance"
    """σ_i = Δs_i/Δs_{i+1} (``distance``) or σ ≡ 1 (``none``, author's local planner)."""
    heading_magnitude: Literal["element_length", "unit"] = "element_length"
    """Magnitude m of the open end tangents: the adjacent chord (consistent) or 1 (TPH)."""
    pin_tolerance: float = 0.05
    """Half-width of the box a pinned end node may move in (m)."""
    ridge: float = 1e-6
    """Tikhonov weight λ on ‖α‖² that makes α unique (1/m⁴)."""
    check_normals: bool = True
    """Raise :class:`CrossedNormalsError` when nearby corridor segments intersect."""
    normals_horizon: int = 10
    """How many following nodes each corridor segment is tested against (-)."""
    iterations: int = 1
    """Maximum number of QP solves with re-linearisation (1: the plain method)."""
    exact_curvature: bool = True
    """Evaluate the exact spline curvature of the result and its linearisation error.
    False (one iteration only; more need the error to stop): the result's ``kappa`` is the
    linearised κ_ref + Eα and its linearisation error NaN, one spline solve saved."""
    iterations_min: int = 3
    """Solves below this count are damped (α k / iterations_min) (-)."""
    curvature_error_allowed: float = 0.01
    """Stop iterating once the linearisation error is at most this (1/m)."""
    backend: Backend = "auto"
    """QP solver: ``auto`` = ``osqp`` (reduced, dense E) for N ≤ ``dense_max_points``, else
    ``clarabel`` (sparse, direct API); ``daqp`` the reduced form by DAQP (what
    :class:`~lmrace.core.mincurv.MinCurvSolver` uses when it is named here);
    ``cvxpy-clarabel`` is the reference formulation, for tests only (it needs cvxpy, a
    ``dev`` dependency)."""
    dense_max_points: int = 64
    """Largest N solved in the reduced dense form under ``backend="auto"`` (-). The reduced
    form costs O(N²) per update (dense E, P and KKT refinement) but reuses a cached,
    warm-started OSQP instance; the sparse Clarabel solve grows about linearly in N but
    starts from scratch every time. So the dense form wins on the local planner's maps and
    loses on whole tracks; the threshold keeps the local maps on the dense form, with a
    margin below the crossover. ``benchmarks/bench_trajopt.py`` prints the solve times of
    both per N on consecutive local maps."""
    eps_coarse: float = 1e-3
    """OSQP tolerance of the first ADMM pass, before the exact active-set step (-)."""
    eps: float = 1e-6
    """OSQP tolerance when the first pass did not identify the active set (-)."""
    max_iter: int = 4000
    """OSQP iteration limit per pass of the fast path (-); bounds the rare slow solves."""
    clarabel_tol: float = 1e-9
    """Clarabel gap and feasibility tolerances (-)."""
