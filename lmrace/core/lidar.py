"""2D LiDAR scan simulator: exact ray casting on an occupancy grid (numba).

Each beam's range is the distance from the scanner to the point where the ray **first enters
an occupied (or unknown) cell**, i.e. the boundary of the first occupied cell the ray
crosses, up to floating-point rounding. This differs from the paper's simulator, whose
sphere tracer stops somewhere inside the wall (+0.025 m on average, up to 0.10 m) and whose
beams are quantised to a 2000-entry direction table (up to 0.003 rad off); here beams go
exactly at the nominal angles.

Algorithm, per beam (all beams in one compiled loop):

1. **Sphere tracing with a conservative step.** Every free cell stores its *clearance*:
   the smallest distance between any point of the cell and any point of any occupied
   cell. For cells whose centres are (di, dj) cells apart that distance is
   ``res * hypot(max(|di| - 1, 0), max(|dj| - 1, 0))``, which is exactly the Euclidean
   distance transform of the occupancy grid dilated by one cell (3 x 3), so it is computed
   with the same ``distance_transform_edt`` as the grid's distance field. (It is never
   less than ``grid.distance - sqrt(2) * res``, the distance field minus half a cell
   diagonal at each end, and up to 0.41 cells more.) From any point of the cell the ray
   can safely advance by the clearance. Such steps are taken while they exceed
   ``SPHERE_MIN_STEP_CELLS`` cells.
2. **Exact grid traversal** (Amanatides & Woo DDA) near walls: advance to the next cell
   boundary the ray crosses and test that cell; the range is the ray parameter at which
   the first occupied cell is entered.

Map bounds: space outside the grid counts as a wall, so a ray leaving the map stops at
the map edge, with the distance to the edge as its range (the paper's maps are closed
by walls, so this never happens there). A scanner inside an occupied cell or off the map
sees 0 on every beam. Ranges are capped at ``max_range`` (the cap applies when the first
occupied cell and the map edge are both farther). Gaussian noise is added after the
cap, so a noisy range may exceed ``max_range`` or be slightly negative, as in the paper.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.ndimage import binary_dilation, distance_transform_edt

from lmrace.core.config import ConfigError, LidarConfig
from lmrace.core.grid import OccupancyGrid

SPHERE_MIN_STEP_CELLS = 2.0
"""Sphere-tracing steps shorter than this many cells give way to exact cell stepping (-).

Only speed depends on it (ranges are exact either way); ``benchmarks/bench_lidar.py``
times the choice."""
DILATION_STRUCTURE = np.ones((3, 3), dtype=bool)
"""Dilating the occupancy by one cell in all 8 directions turns centre-to-centre distances
into cell-to-cell (square-to-square) clearances."""
OCCUPIED_MARK = -1.0
"""Value of occupied cells in the internal step field (any negative number works)."""


def safe_step_field(grid: OccupancyGrid) -> np.ndarray:
    """Per-cell clearance (m): safe ray advance from any point of the cell, float32.

    Args:
        grid: the occupancy grid (unknown cells count as occupied).

    Returns:
        (H, W) float32, C-contiguous: in free cells the minimum distance between the cell
        and any occupied cell (square to square), rounded *down* to float32 so that a step
        never exceeds the exact bound; ``OCCUPIED_MARK`` in occupied cells; ``inf``
        everywhere when the grid has no occupied cell.
    """
    dilated = binary_dilation(grid.occupied, structure=DILATION_STRUCTURE)
    if dilated.any():
        clear64 = distance_transform_edt(~dilated) * grid.resolution
    else:
        clear64 = np.full(grid.shape, np.inf)
    clear32 = clear64.astype(np.float32)
    too_big = clear32.astype(np.float64) > clear64
    clear32[too_big] = np.nextafter(clear32[too_big], np.float32(0.0))
    clear32[grid.occupied] = OCCUPIED_MARK
    return np.ascontiguousarray(clear32)


@njit(cache=True, inline="always")
def _cast_beam(
    u0: float,
    v0: float,
    du: float,
    dv: float,
    t0: float,
    field: np.ndarray,
    min_step: float,
    max_range: float,
) -> float:
    """Range (m) of one ray.

    The ray is ``(u0, v0) + t * (du, dv)`` in grid units (cells, origin at the lower-left
    map corner, u along columns), t in metres, so (du, dv) is in cells per metre. The
    march starts at ``t0``, a distance known to be free (the start cell's clearance).
    """
    h, w = field.shape
    # Direction signs; a zero component steps "forward" but its boundary is at t = inf.
    step_col = 1 if du >= 0.0 else -1
    step_row = 1 if dv >= 0.0 else -1
    next_col = 1.0 if du >= 0.0 else 0.0
    next_row = 1.0 if dv >= 0.0 else 0.0
    inv_du = 1.0 / du if du != 0.0 else np.inf
    inv_dv = 1.0 / dv if dv != 0.0 else np.inf
    # Where the ray leaves the map's bounding box; same expressions as the DDA boundaries.
    t_exit_col = ((w if du >= 0.0 else 0.0) - u0) * inv_du
    t_exit_row = ((h if dv >= 0.0 else 0.0) - v0) * inv_dv
    t_exit = min(t_exit_col, t_exit_row)
    t_limit = min(t_exit, max_range)
    miss = t_exit if t_exit < max_range else max_range

    t = t0
    if t >= t_limit:
        return miss
    # int() truncates toward zero; the clamp fixes points rounded just outside the box.
    col = min(max(int(u0 + t * du), 0), w - 1)
    row = min(max(int(v0 + t * dv), 0), h - 1)
    while True:
        s = field[row, col]
        if s < 0.0:
            return t
        if s > min_step:
            t += s
            if t >= t_limit:
                return miss
            col = min(max(int(u0 + t * du), 0), w - 1)
            row = min(max(int(v0 + t * dv), 0), h - 1)
        else:
            t_col = (col + next_col - u0) * inv_du
            t_row = (row + next_row - v0) * inv_dv
            if t_col < t_row:
                t = max(t, t_col)
                col += step_col
            else:
                t = max(t, t_row)
                row += step_row
            if t >= t_limit or col < 0 or col >= w or row < 0 or row >= h:
                return miss


@njit(cache=True)
def cast_scan(
    x: float,
    y: float,
    yaw: float,
    cos_beams: np.ndarray,
    sin_beams: np.ndarray,
    field: np.ndarray,
    resolution: float,
    origin_x: float,
    origin_y: float,
    max_range: float,
    out: np.ndarray,
) -> None:
    """Noise-free ranges of all beams from one pose, written into ``out``.

    Args:
        x, y: scanner position in the map frame (m).
        yaw: scanner heading (rad).
        cos_beams, sin_beams: (n,) cos and sin of the beam angles relative to the heading.
        field: (H, W) float32 step field from :func:`safe_step_field`.
        resolution: cell size (m).
        origin_x, origin_y: lower-left corner of cell (0, 0) (m).
        max_range: range cap (m).
        out: (n,) float64, receives the ranges (m).
    """
    h, w = field.shape
    u0 = (x - origin_x) / resolution
    v0 = (y - origin_y) / resolution
    n = out.shape[0]
    if not (u0 >= 0.0 and u0 < w and v0 >= 0.0 and v0 < h):
        for i in range(n):
            out[i] = 0.0
        return
    if field[int(v0), int(u0)] < 0.0:
        for i in range(n):
            out[i] = 0.0
        return
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    inv_res = 1.0 / resolution
    min_step = SPHERE_MIN_STEP_CELLS * resolution
    # Every beam starts in the same cell: its clearance is a free first step for all.
    start_clear = field[int(v0), int(u0)]
    t0 = start_clear if start_clear > min_step else 0.0
    for i in range(n):
        # World direction = heading rotated by the beam angle (angle-sum identities).
        c = cy * cos_beams[i] - sy * sin_beams[i]
        s = sy * cos_beams[i] + cy * sin_beams[i]
        out[i] = _cast_beam(u0, v0, c * inv_res, s * inv_res, t0, field, min_step, max_range)


@njit(cache=True)
def cast_poses(
    poses: np.ndarray,
    cos_beams: np.ndarray,
    sin_beams: np.ndarray,
    field: np.ndarray,
    resolution: float,
    origin_x: float,
    origin_y: float,
    max_range: float,
    out: np.ndarray,
) -> None:
    """Noise-free ranges of the same beams from many poses (e.g. a particle filter's).

    Args:
        poses: (P, 3) float64 x, y (m) and yaw (rad) of each scanner.
        cos_beams, sin_beams: (B,) cos and sin of the beam angles relative to the heading.
        field, resolution, origin_x, origin_y, max_range: as :func:`cast_scan`.
        out: (P, B) float64, receives the ranges (m); row p is exactly what
            :func:`cast_scan` gives from ``poses[p]`` (0 on every beam of a pose inside a wall
            or off the map, or with a non-finite yaw).
    """
    for p in range(poses.shape[0]):
        yaw = poses[p, 2]
        if not math.isfinite(yaw):
            out[p, :] = 0.0
            continue
        cast_scan(
            poses[p, 0], poses[p, 1], yaw, cos_beams, sin_beams, field,
            resolution, origin_x, origin_y, max_range, out[p],
        )  # fmt: skip


class ScanSimulator:
    """Simulated 2D LiDAR on an occupancy grid.

    The scanner sits at the pose (the car's CoG) looking along its yaw; beam ``i`` points
    at ``angles[i]`` relative to the heading (beam 0 rightmost at -fov/2, the last
    leftmost at +fov/2).

    Args:
        grid: the map; unknown cells count as occupied.
        cfg: beams, field of view, range cap and noise level.

    Raises:
        ConfigError: ``cfg`` has a non-positive beam count or range, or negative noise.
    """

    def __init__(self, grid: OccupancyGrid, cfg: LidarConfig):
        if cfg.num_beams < 1:
            raise ConfigError(f"lidar.num_beams must be >= 1, got {cfg.num_beams}")
        if not (math.isfinite(cfg.max_range) and cfg.max_range > 0.0):
            raise ConfigError(f"lidar.max_range must be a positive number, got {cfg.max_range}")
        if not (math.isfinite(cfg.noise_std) and cfg.noise_std >= 0.0):
            raise ConfigError(f"lidar.noise_std must be >= 0, got {cfg.noise_std}")
        if not (math.isfinite(cfg.fov) and cfg.fov >= 0.0):
            raise ConfigError(f"lidar.fov must be >= 0, got {cfg.fov}")
        self.grid = grid
        self.cfg = cfg
        angles = np.ascontiguousarray(cfg.angles(), dtype=np.float64)
        angles.setflags(write=False)
        self.angles: np.ndarray = angles
        """(num_beams,) nominal beam angles relative to the heading (rad)."""
        self._cos = np.cos(angles)
        self._sin = np.sin(angles)
        self._field = safe_step_field(grid)
        self._res = float(grid.resolution)
        self._ox, self._oy = (float(v) for v in grid.origin)
        self._max_range = float(cfg.max_range)

    def cast(self, poses: np.ndarray, beams: np.ndarray | None = None) -> np.ndarray:
        """Noise-free ranges from many poses at once (:func:`cast_poses`).

        Args:
            poses: (P, 3) x, y (m), yaw (rad).
            beams: indices of the beams to cast (default all), e.g. every 24th.

        Returns:
            (P, len(beams)) float64 ranges (m).
        """
        poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
        cos, sin = (self._cos, self._sin) if beams is None else (self._cos[beams], self._sin[beams])
        out = np.empty((poses.shape[0], cos.shape[0]))
        cast_poses(
            poses, np.ascontiguousarray(cos), np.ascontiguousarray(sin), self._field,
            self._res, self._ox, self._oy, self._max_range, out,
        )  # fmt: skip
        return out

    @property
    def num_beams(self) -> int:
        """Number of beams (-)."""
        return self.cfg.num_beams

    def scan(self, pose: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """One scan from ``pose``.

        Args:
            pose: (3,) x, y (m, map frame) and yaw (rad) of the scanner.
            rng: source of the range noise: ``rng.normal(0, noise_std, num_beams)`` is drawn
                once per call and added after the range cap. None: no noise, no draw.

        Returns:
            (num_beams,) float64 ranges (m). 0 on every beam when the scanner is inside an
            occupied/unknown cell, off the map, or at a non-finite position.
        """
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        out = np.empty(self.cfg.num_beams, dtype=np.float64)
        if not math.isfinite(yaw):
            out[:] = 0.0
        else:
            cast_scan(
                x, y, yaw, self._cos, self._sin, self._field,
                self._res, self._ox, self._oy, self._max_range, out,
            )  # fmt: skip
        if rng is not None:
            out += rng.normal(0.0, self.cfg.noise_std, self.cfg.num_beams)
        return out
