"""Collision of the car body with the occupancy grid.

The body is a rectangle of length L (along the heading) and width W centred on the
centre of gravity (CoG). It is tested at a set of points: the 4 corners and
``edge_points`` evenly spaced points strictly inside each edge. The paper's simulator tests
the corners only (``edge_points = 0``), which lets a thin obstacle slip between them; the
edge points close that gap to ``edge length / (edge_points + 1)``.

A pose collides when any test point lies in an occupied or unknown cell, or outside the
map. Cells follow :mod:`lmrace.core.grid`: row = floor((y - oy)/res) from the bottom,
col = floor((x - ox)/res).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lmrace.core.grid import OccupancyGrid

CORNER_SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
"""Corners as signs of (x, y) in half-lengths: front-left, front-right, rear-right, rear-left."""


def body_points(length: float, width: float, edge_points: int) -> np.ndarray:
    """Test points of the body rectangle, body frame (x forward, y left), metres.

    Args:
        length: body length along x (m), > 0.
        width: body width along y (m), > 0.
        edge_points: points per edge strictly between its corners (-), >= 0.

    Returns:
        (4 + 4 * edge_points, 2) float64: first the 4 corners (+-L/2, +-W/2) in the
        order front-left, front-right, rear-right, rear-left, then for each edge
        (front, right, rear, left, i.e. from each corner to the next) its
        ``edge_points`` points at fractions k/(edge_points + 1), k = 1..edge_points.
    """
    if not (length > 0.0 and width > 0.0):
        raise ValueError(f"length and width must be > 0, got {length}, {width}")
    if int(edge_points) != edge_points or edge_points < 0:
        raise ValueError(f"edge_points must be a non-negative integer, got {edge_points}")
    edge_points = int(edge_points)
    half = np.array([length / 2.0, width / 2.0])
    corners = np.array(CORNER_SIGNS) * half
    fractions = np.arange(1, edge_points + 1) / (edge_points + 1)
    edges = [
        corners[k] + fractions[:, None] * (corners[(k + 1) % 4] - corners[k]) for k in range(4)
    ]
    return np.ascontiguousarray(np.vstack([corners, *edges]), dtype=np.float64)


@njit(cache=True, inline="always")
def collides_at(
    x: float,
    y: float,
    yaw: float,
    points: np.ndarray,
    occupied: np.ndarray,
    resolution: float,
    origin_x: float,
    origin_y: float,
) -> bool:
    """:func:`collides` for a pose given as three floats x, y (m), yaw (rad)."""
    h, w = occupied.shape
    c = np.cos(yaw)
    s = np.sin(yaw)
    inv_res = 1.0 / resolution
    for k in range(points.shape[0]):
        px = x + c * points[k, 0] - s * points[k, 1]
        py = y + s * points[k, 0] + c * points[k, 1]
        fx = (px - origin_x) * inv_res
        fy = (py - origin_y) * inv_res
        # Written so that NaN fails every comparison and counts as outside.
        if not (fx >= 0.0 and fx < w and fy >= 0.0 and fy < h):
            return True
        if occupied[int(fy), int(fx)]:
            return True
    return False


@njit(cache=True)
def collides(
    pose: np.ndarray,
    points: np.ndarray,
    occupied: np.ndarray,
    resolution: float,
    origin_x: float,
    origin_y: float,
) -> bool:
    """Whether the body at ``pose`` touches an occupied/unknown cell or leaves the map.

    Compiled with numba (nopython); ``benchmarks/bench_lidar.py`` times it.

    Args:
        pose: (3,) float64 x, y (m, map frame) and yaw (rad) of the CoG.
        points: (n, 2) float64 body-frame test points (see :func:`body_points`).
        occupied: (H, W) bool grid, True for occupied or unknown, row 0 at the bottom.
        resolution: cell size (m).
        origin_x: x of the lower-left corner of cell (0, 0) (m).
        origin_y: y of the lower-left corner of cell (0, 0) (m).

    Returns:
        True if any point, rotated by yaw and translated to (x, y), lies outside the map or
        in an occupied cell. A non-finite pose counts as a collision.
    """
    return collides_at(pose[0], pose[1], pose[2], points, occupied, resolution, origin_x, origin_y)


class CollisionChecker:
    """Body-versus-grid collision test for one grid and one body.

    Args:
        grid: the occupancy grid (unknown counts as occupied).
        length: body length (m), e.g. ``VehicleParams.length``.
        width: body width (m), e.g. ``VehicleParams.width``.
        edge_points: test points per edge besides the corners, e.g.
            ``SimConfig.edge_points``.
    """

    def __init__(self, grid: OccupancyGrid, length: float, width: float, edge_points: int):
        self.grid = grid
        self.points = body_points(length, width, edge_points)
        """(n, 2) body-frame test points (m)."""
        self._occupied = grid.occupied
        self._res = float(grid.resolution)
        self._ox, self._oy = (float(v) for v in grid.origin)

    def check(self, pose: np.ndarray) -> bool:
        """True if the body at ``pose`` (3,) x, y (m), yaw (rad) collides or is off the map."""
        pose = np.asarray(pose, dtype=np.float64)
        return bool(collides(pose, self.points, self._occupied, self._res, self._ox, self._oy))

    def world_points(self, pose: np.ndarray) -> np.ndarray:
        """(n, 2) map-frame positions (m) of the test points at ``pose`` (for plots/debug)."""
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64))
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s], [s, c]])
        return self.points @ rot.T + np.array([x, y])
