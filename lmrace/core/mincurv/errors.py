"""Typed errors of the minimum-curvature QP (planner results, not user errors)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "CrossedNormalsError",
    "DegenerateReferenceError",
    "InfeasibleError",
    "SolverError",
    "TooNarrowError",
    "TrajoptError",
]


class TrajoptError(Exception):
    """A trajectory optimisation produced no usable result (a planner result, not a user error)."""


class InfeasibleError(TrajoptError):
    """The solver proved the QP infeasible (e.g. the curvature bound cannot be met)."""


class SolverError(TrajoptError):
    """The solver stopped without a solution (iteration limit, numerical trouble)."""


class DegenerateReferenceError(TrajoptError, ValueError):
    """The reference cannot carry a spline (too few points, or a repeated point)."""


class TooNarrowError(TrajoptError):
    """Some lower offset bound exceeds its upper bound (corridor narrower than the vehicle).

    Attributes:
        indices: (k,) node indices where lb > ub.
    """

    def __init__(self, indices: np.ndarray) -> None:
        self.indices = np.asarray(indices, dtype=int)
        shown = ", ".join(map(str, self.indices[:10]))
        more = " ..." if self.indices.size > 10 else ""
        super().__init__(f"corridor too narrow at {self.indices.size} node(s): {shown}{more}")


class CrossedNormalsError(TrajoptError):
    """The corridor segments of two nearby nodes intersect (the offset path could fold).

    Attributes:
        indices: (k,) node indices whose corridor segment crosses a later one's.
        pairs: (k, 2) the crossing pairs (i, j).
        offsets: (k, 2) where they cross, as the offsets along the normals of i and of j
            (m, > 0 left: along the left normals the QP uses internally), or None if not
            measured.
    """

    def __init__(self, pairs: np.ndarray, offsets: np.ndarray | None = None) -> None:
        self.pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        self.offsets = None if offsets is None else np.asarray(offsets, dtype=float).reshape(-1, 2)
        self.indices = np.unique(self.pairs[:, 0])
        shown = ", ".join(f"{i}-{j}" for i, j in self.pairs[:10])
        more = " ..." if len(self.pairs) > 10 else ""
        super().__init__(f"normals cross at {len(self.pairs)} pair(s): {shown}{more}")


def _status_error(status: str, solver: str) -> TrajoptError:
    """The error for a solver's failure status: infeasible or any other stop."""
    low = status.lower()
    if "infeasible" in low:
        return InfeasibleError(f"{solver}: {status}")
    return SolverError(f"{solver}: {status}")
