r"""Keep what the previous local map saw beyond the end of the new one (map memory).

One scan sees the track only as far as the walls are in line of sight: in a bend the
local map (:func:`lmrace.core.localmap.extract`) ends where the inner wall hides the
track, and from one scan to the next that end jumps back and forth by metres. A planner
that brakes for the end of what it sees then brakes and releases in turn. But the track
does not disappear because it is hidden: the part of the previous map beyond the new
map's end is still valid, moved into the new vehicle frame by odometry. :func:`fuse`
appends it to the new map when the two agree:

1. **Moved memory.** The previous (fused) centre line and widths, in the previous vehicle
   frame, are moved by the car's motion (dx, dy, dyaw) over the step (:func:`move`).
2. **Consistency check.** Every point of the new map that overlaps the memory (projects
   onto its interior) must lie within ``tolerance`` of it, and where the new map ends (at
   arc length s* along the memory) the memory's direction must agree with the new map's
   last chord within ``max_heading``. A new map that reaches beyond the memory's end needs
   no extension. A new map that contradicts the memory (a different
   wall chosen, the memory itself wrong) replaces it: nothing is appended, and the
   contradiction is counted by the caller.
3. **Extension.** Memory points beyond s* + ``spacing`` / 2 are appended, up to a total
   length of ``max_length``; their widths come along.

The fused map then ends no closer than the memory did (less the distance driven), so its
end only moves forward as the track is revealed, and the speed profile that brakes for
it cannot oscillate with the visible range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lmrace.core.localmap_geometry import nearest_on_segments

__all__ = ["Fusion", "fuse", "move", "odometry_motion"]

_EPS = 1e-9
"""Segment lengths below this are treated as zero (m)."""


@dataclass(frozen=True)
class Fusion:
    """The outcome of :func:`fuse`.

    Attributes:
        centre: (m, 2) fused centre line, the new map's points first (m).
        widths: (m, 2) its half-widths [right, left] (m).
        appended: number of memory points appended (0: the new map alone).
        consistent: False when the memory contradicted the new map (and was dropped).
    """

    centre: np.ndarray
    widths: np.ndarray
    appended: int
    consistent: bool


def odometry_motion(speed: float, yaw_rate: float, period: float) -> tuple[float, float, float]:
    """The car's motion over the last period in its previous frame, from odometry.

    Constant speed ``v`` (m/s) and yaw rate ``r`` (rad/s) over ``period`` (s): the heading
    changes by Δψ = r T and the car moves along the chord of the arc,
    (Δx, Δy) = v T (cos(Δψ/2), sin(Δψ/2)).

    Returns:
        (Δx, Δy, Δψ) in the previous vehicle frame (m, m, rad).
    """
    dpsi = yaw_rate * period
    dist = max(speed, 0.0) * period
    return dist * math.cos(0.5 * dpsi), dist * math.sin(0.5 * dpsi), dpsi


def move(points: np.ndarray, motion: tuple[float, float, float]) -> np.ndarray:
    """(n, 2) points of the previous vehicle frame expressed in the current one.

    Args:
        points: (n, 2) points (m).
        motion: (dx, dy, dyaw) of the car over the step, in the previous frame (m, m, rad;
            :func:`odometry_motion`).
    """
    dx, dy, dyaw = motion
    return _move(np.ascontiguousarray(points, dtype=float), dx, dy, math.cos(dyaw), math.sin(dyaw))


@njit(cache=True)
def _move(points: np.ndarray, dx: float, dy: float, c: float, s: float) -> np.ndarray:
    """p' = R(-Δψ) (p - (Δx, Δy)) for every point (n, 2), with c, s = cos Δψ, sin Δψ."""
    out = np.empty((points.shape[0], 2))
    for i in range(points.shape[0]):
        rx, ry = points[i, 0] - dx, points[i, 1] - dy
        out[i, 0] = c * rx + s * ry
        out[i, 1] = -s * rx + c * ry
    return out


@njit(cache=True)
def _project(
    points: np.ndarray, poly: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest points of ``poly`` (p >= 2, 2) to ``points`` (k, 2): (distance (k,) m,
    arc length along ``poly`` (k,) m, interior (k,) bool: the projection is not clamped
    to an end, and the arc length of ``poly``'s own points (p,) m)."""
    k, p = points.shape[0], poly.shape[0]
    start, direction = poly[:-1], poly[1:] - poly[:-1]
    len2 = direction[:, 0] ** 2 + direction[:, 1] ** 2
    s_nodes = np.zeros(p)
    for j in range(p - 1):
        s_nodes[j + 1] = s_nodes[j] + np.hypot(direction[j, 0], direction[j, 1])
    dist, s, interior = np.empty(k), np.empty(k), np.zeros(k, dtype=np.bool_)
    for i in range(k):
        j, t, d2 = nearest_on_segments(start, direction, len2, points[i, 0], points[i, 1])
        dist[i], s[i] = np.sqrt(d2), s_nodes[j] + t * np.sqrt(len2[j])
        interior[i] = 0.0 < s[i] < s_nodes[p - 1]
    return dist, s, interior, s_nodes


_EXTENDS, _NOTHING_BEYOND, _CONTRADICTS = 0, 1, 2
"""Verdicts of :func:`_join`."""


@njit(cache=True)
def _join(
    centre: np.ndarray, mem_c: np.ndarray, tolerance: float, min_cos: float, margin: float,
    max_extra: float,
) -> tuple[int, np.ndarray]:
    """Whether the memory centre line ``mem_c`` (p >= 2, 2) extends the new one ``centre``
    (n >= 2, 2), and which of its points do: (verdict, take (p,) bool).

    The new map's points are projected on the memory (arc length s_i, distance d_i): it
    contradicts the new map if d_i > ``tolerance`` (m) where the projection is interior,
    or if its direction where the new map ends is more than acos(``min_cos``) from the new
    map's last chord. Otherwise the memory points beyond the end's projection s_e by more
    than ``margin`` (m) and by at most ``max_extra`` (m) are taken, if there are any."""
    take = np.zeros(mem_c.shape[0], dtype=np.bool_)
    dist, s_new, interior, s_mem = _project(centre, mem_c)
    for i in range(dist.shape[0]):
        if interior[i] and dist[i] > tolerance:
            return _CONTRADICTS, take
    p = mem_c.shape[0]
    s_end = s_new[s_new.shape[0] - 1]
    if not interior[interior.shape[0] - 1] or not (s_mem > s_end + margin).any():
        return _NOTHING_BEYOND, take
    j = min(int(np.searchsorted(s_mem, s_end, side="right")) - 1, p - 2)
    sx, sy = mem_c[j + 1, 0] - mem_c[j, 0], mem_c[j + 1, 1] - mem_c[j, 1]
    n = centre.shape[0]
    ex, ey = centre[n - 1, 0] - centre[n - 2, 0], centre[n - 1, 1] - centre[n - 2, 1]
    cos = (sx * ex + sy * ey) / max(np.hypot(sx, sy) * np.hypot(ex, ey), _EPS)
    if cos < min_cos:
        return _CONTRADICTS, take
    for k in range(p):
        take[k] = s_mem[k] > s_end + margin and s_mem[k] - s_end <= max_extra
    if not take.any():
        return _NOTHING_BEYOND, take
    return _EXTENDS, take


def fuse(
    centre: np.ndarray,
    widths: np.ndarray,
    memory: tuple[np.ndarray, np.ndarray] | None,
    *,
    tolerance: float,
    max_heading: float,
    spacing: float,
    max_length: float,
) -> Fusion:
    """The new local map extended by the moved memory beyond its end (module docstring).

    Args:
        centre: (n, 2) the new map's centre line, rear to front (m), n >= 2.
        widths: (n, 2) its half-widths [right, left] (m).
        memory: (centre (p, 2), widths (p, 2)) of the previous fused map, already moved
            into this frame (:func:`move`), or None.
        tolerance: largest distance between the new map and the memory where they
            overlap (m).
        max_heading: largest angle between their directions at the join (rad).
        spacing: node spacing of the maps (m).
        max_length: the fused centre line is cut at this arc length (m).
    """
    alone = Fusion(centre, widths, 0, True)
    if memory is None or memory[0].shape[0] < 2 or centre.shape[0] < 2:
        return alone
    mem_c, mem_w = memory
    new_len = float(np.hypot(*np.diff(centre, axis=0).T).sum())
    verdict, take = _join(
        np.ascontiguousarray(centre), np.ascontiguousarray(mem_c), tolerance,
        math.cos(max_heading), 0.5 * spacing, max_length - new_len,
    )  # fmt: skip
    if verdict == _CONTRADICTS:
        return Fusion(centre, widths, 0, False)
    if verdict == _NOTHING_BEYOND:
        return alone
    tail_c, tail_w = mem_c[take], mem_w[take]
    return Fusion(np.vstack([centre, tail_c]), np.vstack([widths, tail_w]), tail_c.shape[0], True)
