r"""The consistency term: keep a new open path near the previous one where it is still valid.

A planner that solves the open QP on every new local map gets a slightly different
reference each time (a new scan, a new map end), and the minimum-curvature path moves with
it; the car then chases a path that twitches from one step to the next. The previous path,
moved into the current frame by odometry, is a good guess of where the path should be, so
an optional quadratic term pulls the new offsets towards it:

    J(α) = ‖κ_ref + E α‖² + λ‖α‖² + w_c Σ_i m_i (α_i - ᾱ_i)²                (consistency)

where ᾱ_i is the offset, along node i's normal, at which the previous path crosses that
normal line, and m_i ∈ {0, 1} says whether it does within ``max_offset`` (nodes beyond the
previous path's end have m_i = 0: the new part of the map is planned freely). In the
reduced QP ½αᵀPα + qᵀα this adds 2 w_c diag(m) to P and -2 w_c m ∘ ᾱ to q. With w_c → 0
it is the plain method; a large w_c freezes the path (it must stay small against the
curvature term of a real bend, see ``LocalTwoStageConfig.consistency_weight``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lmrace.core.localmap_geometry import nearest_crossing

__all__ = ["offsets_along_normals"]

_PARALLEL_EPS = 1e-12
"""Cross products below this mean a normal line is parallel to a path segment (m^2)."""


def offsets_along_normals(
    points: np.ndarray, normals: np.ndarray, path: np.ndarray, max_offset: float
) -> tuple[np.ndarray, np.ndarray]:
    """Where ``path`` crosses the normal line of every node: signed offsets and a mask.

    Args:
        points: (N, 2) reference nodes (m).
        normals: (N, 2) their unit normals.
        path: (M, 2) a polyline (the previous path) (m), M >= 2.
        max_offset: crossings farther than this from the node are ignored (m).

    Returns:
        (offsets (N,) m, 0 where there is none; found (N,) bool). Where the line crosses
        the polyline more than once, the crossing nearest the node is taken.
    """
    n_pts = points.shape[0]
    if path.shape[0] < 2 or n_pts == 0:
        return np.zeros(n_pts), np.zeros(n_pts, dtype=bool)
    return _crossings(
        np.ascontiguousarray(points, dtype=float),
        np.ascontiguousarray(normals, dtype=float),
        np.ascontiguousarray(path, dtype=float),
        float(max_offset),
    )


@njit(cache=True)
def _crossings(
    points: np.ndarray, normals: np.ndarray, path: np.ndarray, max_offset: float
) -> tuple[np.ndarray, np.ndarray]:
    """r_i + t n_i = a_j + u e_j for every node i and path segment j: the nearest t with
    u in [0, 1] and |t| <= max_offset (compiled loop of :func:`offsets_along_normals`)."""
    n_pts = points.shape[0]
    offsets, found = np.zeros(n_pts), np.zeros(n_pts, dtype=np.bool_)
    for i in range(n_pts):
        t = nearest_crossing(
            points[i, 0], points[i, 1], normals[i, 0], normals[i, 1], path,
            -max_offset, max_offset, _PARALLEL_EPS,
        )  # fmt: skip
        if t != np.inf:
            offsets[i], found[i] = t, True
    return offsets, found
