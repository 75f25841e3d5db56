"""2D LiDAR scan simulator: exact ray casting on an occupancy grid (numba).

Each beam's range is the distance from the scanner to the point where the ray **first enters
an occupied (or unknown) cell**, i.e. the boundary of the first occupied cell the ray
crosses, up to floating-point rounding. This differs from the paper's simulator, whose
sphere tracer stops somewhere inside the wall (+0.025 m on average, up to 0.10 m) and whose
beams are quantised to a 2000-entry direction table (up to 0.003 rad off); here beams go
exactly at the nominal angles.

Algorithm (all beams of a scan in one compiled call):

1. **Clearance field.** Every free cell stores its *clearance*: the smallest distance
   between any point of the cell and any point of any occupied cell. For cells whose
   centres are (di, dj) cells apart that distance is
   ``res * hypot(max(|di| - 1, 0), max(|dj| - 1, 0))``, which is exactly the Euclidean
   distance transform of the occupancy grid dilated by one cell (3 x 3), so it is computed
   with the same ``distance_transform_edt`` as the grid's distance field. (It is never
   less than ``grid.distance - sqrt(2) * res``, the distance field minus half a cell
   diagonal at each end, and up to 0.41 cells more.) From any point of a cell the ray can
   safely advance by the cell's clearance; a clearance of 0 marks a cell touching a wall.
2. **Sphere tracing in waves.** Every beam advances by the clearance of the cell it is in
   while that clearance is positive. The beams are advanced together, one step of every
   beam still in free space per pass (a "wavefront"): the steps of different beams are
   independent, so the processor overlaps their memory loads instead of waiting on one
   beam's chain of dependent loads.
3. **Exact grid traversal** (Amanatides & Woo DDA) from a cell touching a wall: advance to
   the next cell boundary the ray crosses and test that cell (back to sphere steps in a
   cell of positive clearance); the range is the ray parameter at which the first occupied
   cell is entered.

The range does not depend on where the sphere steps stopped: the traversal visits the
cells along the ray in a fixed order, and the boundary parameter of each crossing,
``(boundary - u0) / du`` (one formula per axis), depends only on the cell. Moving the switch
between the two phases therefore changes speed only.

Map bounds: space outside the grid counts as a wall, so a ray leaving the map stops at
the map edge, with the distance to the edge as its range (the paper's maps are closed
by walls, so this never happens there). A scanner inside an occupied cell or off the map
sees 0 on every beam. Ranges are capped at ``max_range`` (the cap applies when the first
occupied cell and the map edge are both farther). Gaussian noise is added after the
cap, so a noisy range may exceed ``max_range`` or be slightly negative, as in the paper.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np
from numba import njit, uint64
from scipy.ndimage import binary_dilation, distance_transform_edt

from lmrace.core.config import ConfigError, LidarConfig
from lmrace.core.grid import OccupancyGrid

DILATION_STRUCTURE = np.ones((3, 3), dtype=bool)
"""Dilating the occupancy by one cell in all 8 directions turns centre-to-centre distances
into cell-to-cell (square-to-square) clearances."""
OCCUPIED_MARK = -1.0
"""Value of occupied cells in the internal step field (any negative number works)."""

WORK_ROWS = 8
"""Per-beam scratch values of one cast (:func:`cast_scan_into`), one row per quantity."""
_W_T, _W_S, _W_DU, _W_DV, _W_IDU, _W_IDV, _W_LIMIT, _W_MISS = range(WORK_ROWS)
"""Scratch rows: ray parameter t (m), clearance at t (m), direction in cells per metre
(du, dv) and its inverses, where the march stops (min of map exit and cap, m), and the
range reported if no wall is met before it (m)."""

FREE_WIDTH_RANGE = 30.0
"""Longest free width :func:`free_widths` measures (m): beyond any track's half-width."""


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


_FIELDS: weakref.WeakKeyDictionary[OccupancyGrid, np.ndarray] = weakref.WeakKeyDictionary()


def step_field(grid: OccupancyGrid) -> np.ndarray:
    """:func:`safe_step_field` of ``grid``, computed once per grid and shared (read-only).

    A grid is immutable (read-only arrays, frozen fields), so every scan simulator of the
    same grid object (one per race, per car of a batch, per particle filter) can share
    one field.
    """
    field = _FIELDS.get(grid)
    if field is None:
        field = safe_step_field(grid)
        field.setflags(write=False)
        _FIELDS[grid] = field
    return field


@njit(cache=True, inline="always")
def _march(
    u0: float,
    v0: float,
    du: float,
    dv: float,
    inv_du: float,
    inv_dv: float,
    t: float,
    t_limit: float,
    miss: float,
    field: np.ndarray,
) -> float:
    """Range (m) of one ray from parameter ``t``: DDA in cells touching a wall, sphere
    steps elsewhere.

    The ray is ``(u0, v0) + t * (du, dv)`` in grid units (cells, origin at the lower-left
    map corner, u along columns), t in metres, so (du, dv) is in cells per metre;
    ``inv_du``, ``inv_dv`` are their inverses (inf for a zero component). ``t`` is known
    to be free; the march stops with ``miss`` at ``t_limit``.
    """
    h, w = field.shape
    # Direction signs; a zero component steps "forward" but its boundary is at t = inf.
    step_col = 1 if du >= 0.0 else -1
    step_row = 1 if dv >= 0.0 else -1
    next_col = 1.0 if du >= 0.0 else 0.0
    next_row = 1.0 if dv >= 0.0 else 0.0
    # int() truncates toward zero; the clamp fixes points rounded just outside the box.
    col = min(max(int(u0 + t * du), 0), w - 1)
    row = min(max(int(v0 + t * dv), 0), h - 1)
    while True:
        s = field[row, col]
        if s < 0.0:
            return t
        if s > 0.0:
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
def cast_scan_into(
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
    work: np.ndarray,
    active: np.ndarray,
) -> None:
    """:func:`cast_scan` with caller-owned scratch arrays (no allocation).

    Args:
        x, y, yaw, cos_beams, sin_beams, field, resolution, origin_x, origin_y, max_range,
            out: as :func:`cast_scan` (n beams).
        work: (WORK_ROWS, >= n) float64 scratch.
        active: (>= n,) uint64 scratch (beam indices; unsigned, so indexing needs no
            negative-index check).
    """
    h, w = field.shape
    u0 = (x - origin_x) / resolution
    v0 = (y - origin_y) / resolution
    n = out.shape[0]
    if not (u0 >= 0.0 and u0 < w and v0 >= 0.0 and v0 < h) or field[int(v0), int(u0)] < 0.0:
        for i in range(n):
            out[i] = 0.0
        return
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    inv_res = 1.0 / resolution
    # Every beam starts in the same cell: its clearance is a free first step for all.
    t0 = float(field[int(v0), int(u0)])
    flat = field.ravel()  # unsigned flat indices: no negative-index checks in the passes
    width = uint64(w)
    ts = work[_W_T]
    clear = work[_W_S]
    dus = work[_W_DU]
    dvs = work[_W_DV]
    inv_dus = work[_W_IDU]
    inv_dvs = work[_W_IDV]
    limits = work[_W_LIMIT]
    misses = work[_W_MISS]
    # 1a. Per beam: direction and where it leaves the map (a loop the compiler vectorises).
    for i in range(n):
        # World direction = heading rotated by the beam angle (angle-sum identities).
        du = (cy * cos_beams[i] - sy * sin_beams[i]) * inv_res
        dv = (sy * cos_beams[i] + cy * sin_beams[i]) * inv_res
        inv_du = 1.0 / du if du != 0.0 else np.inf
        inv_dv = 1.0 / dv if dv != 0.0 else np.inf
        # Where the ray leaves the map's bounding box; same expressions as the DDA's.
        t_exit = min(
            ((w if du >= 0.0 else 0.0) - u0) * inv_du, ((h if dv >= 0.0 else 0.0) - v0) * inv_dv
        )
        dus[i] = du
        dvs[i] = dv
        inv_dus[i] = inv_du
        inv_dvs[i] = inv_dv
        limits[i] = min(t_exit, max_range)
        misses[i] = t_exit if t_exit < max_range else max_range
        ts[i] = t0
        clear[i] = 0.0
    # 1b. The clearance at t0; the beams in a cell of positive clearance go on.
    n_active = 0
    for i in range(n):
        if t0 < limits[i]:
            # int() truncates toward zero; the clamp fixes points rounded just outside.
            col = min(max(int(u0 + t0 * dus[i]), 0), w - 1)
            row = min(max(int(v0 + t0 * dvs[i]), 0), h - 1)
            s = field[row, col]
            clear[i] = s
            active[n_active] = i
            n_active += s > 0.0
    # 2. Sphere-tracing passes: one step of every beam in a cell of positive clearance.
    while n_active > 0:
        kept = 0
        for k in range(n_active):
            i = active[k]
            t = ts[i] + clear[i]
            col = min(max(int(u0 + t * dus[i]), 0), w - 1)
            row = min(max(int(v0 + t * dvs[i]), 0), h - 1)
            s = flat[uint64(row) * width + uint64(col)]
            ts[i] = t
            clear[i] = s
            active[kept] = i
            kept += (s > 0.0) & (t < limits[i])
        n_active = kept
    # 3. Per beam: exact traversal from the cell touching a wall (or the range cap).
    for i in range(n):
        t = ts[i]
        if t >= limits[i]:
            out[i] = misses[i]
        else:
            out[i] = _march(
                u0, v0, dus[i], dvs[i], inv_dus[i], inv_dvs[i], t, limits[i], misses[i], field
            )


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
    n = out.shape[0]
    cast_scan_into(
        x, y, yaw, cos_beams, sin_beams, field, resolution, origin_x, origin_y, max_range,
        out, np.empty((WORK_ROWS, n)), np.empty(n, dtype=np.uint64),
    )  # fmt: skip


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
    n = cos_beams.shape[0]
    work = np.empty((WORK_ROWS, n))
    active = np.empty(n, dtype=np.uint64)
    for p in range(poses.shape[0]):
        yaw = poses[p, 2]
        if not math.isfinite(yaw):
            out[p, :] = 0.0
            continue
        cast_scan_into(
            poses[p, 0], poses[p, 1], yaw, cos_beams, sin_beams, field,
            resolution, origin_x, origin_y, max_range, out[p], work, active,
        )  # fmt: skip


def free_widths(grid: OccupancyGrid, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Free space on each side of a line of points, measured on the map.

    Args:
        grid: the map (unknown cells count as walls).
        points: (n, 2) points (m, map frame).
        normals: (n, 2) unit left normals at the points.

    Returns:
        (n, 2) [right, left]: the distance (m) from each point along -normal and +normal
        to the first occupied cell (:func:`cast_poses`, capped at :data:`FREE_WIDTH_RANGE`).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    left = np.arctan2(normals[:, 1], normals[:, 0])
    poses = np.vstack([
        np.column_stack([points, left - np.pi]),
        np.column_stack([points, left]),
    ])  # fmt: skip
    out = np.empty((poses.shape[0], 1))
    cast_poses(
        poses, np.ones(1), np.zeros(1), step_field(grid), float(grid.resolution),
        float(grid.origin[0]), float(grid.origin[1]), FREE_WIDTH_RANGE, out,
    )  # fmt: skip
    n = points.shape[0]
    return np.column_stack([out[:n, 0], out[n:, 0]])


@njit(cache=True, nogil=True)
def draw_normals(rng: np.random.Generator, out: np.ndarray) -> None:
    """Fill ``out`` (n,) with standard normals from ``rng``, in order.

    numba's compiled ``Generator.standard_normal`` (the ziggurat of NumPy's, on the same
    bit generator): the numbers ``rng.standard_normal(out=out)`` gives from the same state,
    leaving the generator in the same state, at about a third of NumPy's cost for a scan's
    1080 draws, and on any thread. Called from Python it is no faster: numba unboxes a
    ``Generator`` argument at every call (~7 us), which compiled callers holding the
    generators in a typed list (:mod:`lmrace.core.batch`) do not pay.
    """
    for i in range(out.shape[0]):
        out[i] = rng.standard_normal()


@njit(cache=True)
def noisy_scan_into(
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
    normals: np.ndarray,
    noise_std: float,
    out: np.ndarray,
    work: np.ndarray,
    active: np.ndarray,
) -> None:
    """One scan with noise: :func:`cast_scan_into`, then ``out += noise_std * normals``.

    ``normals`` holds n standard normal draws, or is empty for a noise-free scan. Adding
    ``noise_std * z`` is exactly adding ``rng.normal(0, noise_std, n)`` drawn from the same
    stream state (NumPy draws ``0 + noise_std * z`` from the same ``z``). A non-finite yaw
    gives 0 on every beam before the noise.
    """
    n = out.shape[0]
    if math.isfinite(yaw):
        cast_scan_into(
            x, y, yaw, cos_beams, sin_beams, field, resolution, origin_x, origin_y,
            max_range, out, work, active,
        )  # fmt: skip
    else:
        for i in range(n):
            out[i] = 0.0
    if normals.shape[0] == n:
        for i in range(n):
            out[i] += noise_std * normals[i]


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
        self._field = step_field(grid)
        self._res = float(grid.resolution)
        self._ox, self._oy = (float(v) for v in grid.origin)
        self._max_range = float(cfg.max_range)
        self._noise_std = float(cfg.noise_std)
        # Scratch of scan(): one scanner is not to be used from two threads at once.
        self._work = np.empty((WORK_ROWS, cfg.num_beams))
        self._active = np.empty(cfg.num_beams, dtype=np.uint64)
        self._normals = np.empty(cfg.num_beams)
        self._no_normals = np.empty(0)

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

    @property
    def kernel_args(self) -> tuple[Any, ...]:
        """(cos_beams, sin_beams, field, resolution, origin_x, origin_y, max_range, noise_std):
        the constant arguments of :func:`noisy_scan_into`, for compiled loops over many
        scanners of this kind (:mod:`lmrace.core.batch`)."""
        return (
            self._cos, self._sin, self._field, self._res, self._ox, self._oy, self._max_range,
            self._noise_std,
        )  # fmt: skip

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
        return self.scan_at(x, y, yaw, rng)

    def scan_at(
        self, x: float, y: float, yaw: float, rng: np.random.Generator | None
    ) -> np.ndarray:
        """:meth:`scan` from a pose given as three floats (m, m, rad): a new (num_beams,) array.

        The noise is ``rng.standard_normal`` drawn into a buffer and scaled inside the
        compiled cast: the same numbers as ``rng.normal(0, noise_std, num_beams)``.
        """
        out = np.empty(self.cfg.num_beams)
        if rng is None:
            normals = self._no_normals
        else:
            normals = rng.standard_normal(out=self._normals)
        noisy_scan_into(
            x, y, yaw, self._cos, self._sin, self._field, self._res, self._ox, self._oy,
            self._max_range, normals, self._noise_std, out, self._work, self._active,
        )  # fmt: skip
        return out
