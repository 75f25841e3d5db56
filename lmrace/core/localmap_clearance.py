r"""Corridor widths held clear of what the LiDAR sees beside each node.

A local map's half-widths are measured along each centre node's normal. Where a wall ends
in a tip, the end of a thin divider that a hairpin turns around, the normals of the nodes
around the tip pass beside it: the corridor there is wider than the track, and the path
the QP plans on it grazes the tip (the hairpin of the Montreal track is one).

:func:`clear_widths` caps each node's half-width on each side by the lateral distance of
the scan points beside the node, those within ``band`` of it along the reference. In the
frame of node i (centre c_i, unit tangent τ_i, left normal n_i), a scan point z has

    t = (z - c_i) · τ_i,   l = (z - c_i) · n_i                       (node frame)

and, for the points with |t| ≤ band,

    w_l,i ← min(w_l,i, σ + min{l : l > 0}),   w_r,i ← min(w_r,i, σ + min{-l : l < 0}),  (cap)

where the slack σ is how much more the corridor's own exclusion keeps the path from the
walls than it need stay from a scan point.

Along a wall parallel to the reference, the cap binds by no more than the curvature of the
wall within the band: the points beside a node are as far as the measured width, farther
on the inside of a bend, closer on the outside of a bend of radius R by about
band² / (2 R), a centimetre for a 0.3 m band and R = 4 m (the slack absorbs it). A wall at
an angle θ to the reference is closer by up to band · tan θ at the band's ends. Only nodes
up to ``reach`` along the reference are capped: the planner replans 25 times a second, so
a tip farther ahead is capped when the car comes near it, and the cost stays that of
about ten nodes against the beams within a few metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["clear_corridor", "clear_widths"]


def clear_widths(
    points: np.ndarray,
    widths: np.ndarray,
    obstacles: np.ndarray,
    reach: float,
    band: float,
    slack: float = 0.0,
) -> np.ndarray:
    """The half-widths capped by the obstacles beside each node (module docstring).

    Args:
        points: (n, 2) reference nodes, n ≥ 2, in the obstacles' frame (m).
        widths: (n, 2) half-widths [right, left] at the nodes (m).
        obstacles: (p, 2) scan points (m); p may be 0.
        reach: only nodes up to this arc length along the reference are capped (m).
        band: a point is beside a node when |t| ≤ band (m), > 0.
        slack: each cap is the point's lateral distance plus this (m; may be negative):
            the corridor's own exclusion keeps the path that much farther from the walls
            than it need stay from a scan point.

    Returns:
        (n, 2) capped widths (a new array; never wider than ``widths``).
    """
    out = np.array(widths, dtype=np.float64)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    obs = np.ascontiguousarray(obstacles, dtype=np.float64).reshape(-1, 2)
    _cap(pts, out, obs, float(reach), float(band), float(slack))
    return out


def clear_corridor(
    points: np.ndarray,
    widths: np.ndarray,
    obstacles: np.ndarray,
    mapped: int,
    reach: float,
    band: float,
    slack: float,
    least_width: float,
) -> np.ndarray:
    """The corridor of the first ``mapped`` nodes capped by :func:`clear_widths`, kept wide
    enough for the QP.

    The nodes after ``mapped`` (an assumed continuation, such as the hidden corner, whose
    widths are assumed too) are left alone, and so is every node when ``mapped`` < 1 (the
    car past the map's end). A capped corridor may lie wholly on one side of the reference
    (a tip near the centre line pushes the path past it); where the capped half-widths add
    up to less than ``least_width``, the cuts at that node are given back in proportion
    until they do (all of them when the corridor itself was that narrow).

    Args:
        points, widths, obstacles, reach, band, slack: as for :func:`clear_widths`.
        mapped: number of leading nodes that may be capped (-).
        least_width: smallest w_r + w_l a cap may leave (m).

    Returns:
        (n, 2) widths (a new array; never wider than ``widths``).
    """
    wide = np.ascontiguousarray(widths, dtype=np.float64)
    capped = wide.copy()
    if mapped < 1:
        return capped
    capped[:mapped] = clear_widths(points[:mapped], widths[:mapped], obstacles, reach, band, slack)
    return _give_back(capped, wide, least_width)


@njit(cache=True)
def _give_back(capped: np.ndarray, widths: np.ndarray, least_width: float) -> np.ndarray:
    """``capped`` (n, 2) with the cuts ``widths - capped`` given back at each node in
    proportion b = min((least_width - w_r - w_l) / Σ cut, 1) where the capped half-widths
    add up to less than ``least_width`` (m)."""
    out = np.empty_like(capped)
    for i in range(capped.shape[0]):
        short = least_width - (capped[i, 0] + capped[i, 1])
        cut_r, cut_l = widths[i, 0] - capped[i, 0], widths[i, 1] - capped[i, 1]
        back = 0.0
        if short > 0.0:
            back = min(short / max(cut_r + cut_l, 1e-12), 1.0)
        out[i, 0] = capped[i, 0] + cut_r * back
        out[i, 1] = capped[i, 1] + cut_l * back
    return out


@njit(cache=True)
def _cap(points: np.ndarray, widths: np.ndarray, obstacles: np.ndarray, reach: float,
         band: float, slack: float) -> None:  # fmt: skip
    """(node frame) and (cap) of the module docstring, in place on ``widths``; the
    tangent at a node is the central difference of its neighbours (one-sided at the ends)."""
    n = points.shape[0]
    s = 0.0
    for i in range(n):
        if i > 0:
            s += np.hypot(points[i, 0] - points[i - 1, 0], points[i, 1] - points[i - 1, 1])
            if s > reach:
                return
        a, b = max(i - 1, 0), min(i + 1, n - 1)
        tx, ty = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1]
        norm = np.hypot(tx, ty)
        if norm < 1e-12:
            continue
        tx, ty = tx / norm, ty / norm
        for j in range(obstacles.shape[0]):
            rx, ry = obstacles[j, 0] - points[i, 0], obstacles[j, 1] - points[i, 1]
            if abs(rx * tx + ry * ty) > band:
                continue
            lat = rx * -ty + ry * tx
            if lat > 0.0:
                widths[i, 1] = min(widths[i, 1], lat + slack)
            elif lat < 0.0:
                widths[i, 0] = min(widths[i, 0], slack - lat)
