r"""Minimum-curvature path: a QP over lateral offsets along the reference's normals.

Method of Heilmeier et al. (2020), with the project's choices marked. Conventions of this
package (not TPH's): headings are measured from +x, normals point to the **left** of the
driving direction, widths are ``[w_right, w_left]``. The path nodes are p_i = r_i + α_i n_i
for the lateral offsets α ∈ R^N; the modules, each with its part of the math:

* :mod:`.spline` — the cubic-spline system, its moment form, node derivatives, curvature;
* :mod:`.linearise` — κ(α) ≈ κ_ref + E α around a reference, corridor bounds, the
  crossing check of nearby corridor segments;
* :mod:`.solvers` — the cost and the runtime QP backends: the reduced dense form by DAQP
  (dual active set, the local planner's) or by OSQP with its exact active-set step, and
  Clarabel on the sparse formulation;
* :mod:`.prior` — the optional consistency term that keeps an open path near a previous
  one;
* :mod:`.oracle` — the cvxpy reference formulation (tests only; cvxpy is a ``dev``
  dependency, never imported at runtime);
* :mod:`.driver` — :func:`min_curvature`, :class:`MinCurvSolver` (cached fast path),
  :func:`anchor_reference`, re-linearisation and the linearisation error;
* :mod:`.params`, :mod:`.errors` — :class:`MinCurvParams` and the typed errors.
"""

from __future__ import annotations

from lmrace.core.mincurv.driver import (
    MinCurvResult,
    MinCurvSolver,
    anchor_reference,
    min_curvature,
)
from lmrace.core.mincurv.errors import (
    CrossedNormalsError,
    DegenerateReferenceError,
    InfeasibleError,
    SolverError,
    TooNarrowError,
    TrajoptError,
)
from lmrace.core.mincurv.linearise import (
    Linearisation,
    check_normals_crossing,
    corridor_bounds,
    cut_crossings,
    linearise,
)
from lmrace.core.mincurv.params import Backend, MinCurvParams
from lmrace.core.mincurv.spline import spline_curvature, spline_derivatives

__all__ = [
    "Backend",
    "CrossedNormalsError",
    "DegenerateReferenceError",
    "InfeasibleError",
    "Linearisation",
    "MinCurvParams",
    "MinCurvResult",
    "MinCurvSolver",
    "SolverError",
    "TooNarrowError",
    "TrajoptError",
    "anchor_reference",
    "check_normals_crossing",
    "corridor_bounds",
    "cut_crossings",
    "linearise",
    "min_curvature",
    "spline_curvature",
    "spline_derivatives",
]


def __getattr__(name: str) -> object:
    """``solve_cvxpy`` on first use only: it imports cvxpy, a ``dev`` dependency."""
    if name == "solve_cvxpy":
        from lmrace.core.mincurv.oracle import solve_cvxpy

        return solve_cvxpy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
