r"""Global localisation from one scan: is a particle filter lost, and where is the car?

:class:`GlobalSearch` is the recovery of :class:`~lmrace.core.localisation.ParticleFilter`.

* :meth:`GlobalSearch.fit` judges a pose: the fraction of the valid beams whose range,
  ray cast from it, lies within the inlier distance of the measured one. The ray-cast
  model tells look-alike corridors apart better than the likelihood field (a wrong pose
  predicts other ranges ahead and behind).
* :meth:`GlobalSearch.search` finds the car anywhere on the map from the scan alone, by an
  annealed search: candidates spread over the free space, heading
  along the nearest wall (a car in a corridor drives along it) or anywhere, plus a dense
  cloud around a last estimate, ranked by the fast likelihood field with a wide σ (its
  basin around the true pose is wide enough for the candidates to land in); then rounds of
  jittered copies of the best, scored by the ray-cast model with a σ shrinking to the
  filter's; finally the particles are drawn from the last round by their likelihood.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from lmrace.core.config import LidarConfig
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator
from lmrace.core.particles import normalised_weights, systematic_resample, wrap_angle
from lmrace.core.scan_models import (
    BeamLikelihood,
    FieldModel,
    MeasurementModel,
    RayCastModel,
    signed_distance_field,
)

SEARCH_CHUNK = 4096
"""Candidate poses scored per batch by the search (bounds memory) (-)."""
SEARCH_KEEP = 3
"""Each round of the search refines the best SEARCH_KEEP x P candidates (-)."""
SEARCH_COPIES = 15
"""Each kept candidate and SEARCH_COPIES - 1 jittered copies form the next round (-)."""
WALL_HEADING_STD = 0.1
"""Spread of the search's candidate headings around the direction of the nearest wall
(a car in a corridor drives along it) (rad)."""
ANY_HEADING_SHARE = 0.2
"""Share of the search's candidates with a uniform heading instead (-)."""
LOCAL_RADIUS = 1.5
"""The search adds candidates within this distance of the filter's last estimate (m)."""
LOCAL_DENSITY = 200.0
"""Those candidates per m² (1/m²)."""
LOCAL_HEADING_STD = 0.2
"""Spread of its candidate headings around the last estimate's (rad)."""
SEARCH_MAX_CANDIDATES = 200_000
"""The most first candidates of a search (maps with much free space around the track
get fewer than ``reinit_density`` per m²) (-)."""
SEARCH_FIRST_SCALE = 5.0
"""σ of the first ranking (likelihood field), in multiples of the filter's: wide, so that
candidates can land in its basin around the true pose (-)."""
SEARCH_ROUNDS = (
    (3.0, (0.15, 0.15, 0.08)),
    (2.0, (0.08, 0.08, 0.04)),
    (1.0, (0.03, 0.03, 0.015)),
)
"""The refinement rounds (ray-cast model): σ of the beam likelihood in multiples of the
filter's, shrinking to it, and the jitter σ_x, σ_y (m), σ_ψ (rad) of the copies scored."""


def wall_direction(sdf: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Direction of the nearest wall at cells (rad, either sense): normal to the central
    difference gradient of the distance field ``sdf`` (clamped at the map edge)."""
    h, w = sdf.shape
    up, down = np.minimum(rows + 1, h - 1), np.maximum(rows - 1, 0)
    right, left = np.minimum(cols + 1, w - 1), np.maximum(cols - 1, 0)
    grad_row = sdf[up, cols] - sdf[down, cols]
    grad_col = sdf[rows, right] - sdf[rows, left]
    return np.arctan2(grad_row, grad_col) + 0.5 * np.pi


class GlobalSearch:
    """Judges poses against a scan and finds the car anywhere on the map (module docstring).

    Args:
        rounds: the models: the first ranks the initial candidates, each later one scores
            a refinement round (:data:`SEARCH_ROUNDS`); the last has the filter's own
            likelihood and also serves :meth:`fit`.
        grid: the map.
        clearance: candidates keep at least this distance to every wall (m).
        density: first candidates per m² of the space searched, at most
            :data:`SEARCH_MAX_CANDIDATES` (1/m²).

    Attributes:
        free: flat indices (row-major) of the cells searched: at least ``clearance`` from
            every wall and, after :meth:`confine`, connected to the lap's start pose.
    """

    def __init__(
        self,
        rounds: tuple[MeasurementModel, ...],
        grid: OccupancyGrid,
        clearance: float,
        density: float,
    ) -> None:
        if len(rounds) != len(SEARCH_ROUNDS) + 1:
            raise ValueError(f"a search has {len(SEARCH_ROUNDS) + 1} models")
        self.rounds = rounds
        self.grid = grid
        self.density = float(density)
        sdf = signed_distance_field(grid)
        self._clear = np.flatnonzero(sdf >= clearance)
        self._regions = ndimage.label(sdf > 0.0)[0]  # connected free space
        self.free = self._clear

    def confine(self, pose: np.ndarray) -> None:
        """Search only the free space connected to ``pose`` (the lap's start: a car cannot
        pass through walls; many maps have free space beyond the track's walls)."""
        rows, cols, inside = self.grid.world_to_cell(np.asarray(pose, dtype=float)[:2])
        region = self._regions[rows[0], cols[0]] if inside[0] else 0
        if region == 0:
            self.free = self._clear
            return
        self.free = self._clear[self._regions.ravel()[self._clear] == region]

    @classmethod
    def for_map(
        cls,
        grid: OccupancyGrid,
        lidar: LidarConfig,
        beams: np.ndarray,
        likelihood: BeamLikelihood,
        clearance: float,
        density: float,
    ) -> GlobalSearch:
        """The search on ``grid`` reading ``beams`` of ``lidar``'s scans (at their exact
        angles), with the filter's ``likelihood`` in its last round.

        Args:
            grid: the map.
            lidar: the scanner.
            beams: (B,) the scan beams used.
            likelihood: the filter's beam likelihood; earlier rounds widen its σ.
            clearance: candidates keep at least this distance to every wall (m).
            density: first candidates per m² of free space (1/m²).
        """
        angles = lidar.angles()[beams]
        first = likelihood.scaled(SEARCH_FIRST_SCALE)
        field = FieldModel(grid, beams, angles, first, lidar.max_range)
        ray = RayCastModel(ScanSimulator(grid, lidar), beams, likelihood)
        refine = (ray.with_likelihood(likelihood.scaled(scale)) for scale, _ in SEARCH_ROUNDS)
        rounds = (field, *refine)
        return cls(rounds, grid, clearance, density)

    def fit(self, pose: np.ndarray, scan: np.ndarray) -> float | None:
        """Fraction of the valid beams ray cast from ``pose`` that match ``scan`` within the
        inlier distance (the best of several (N, 3) poses); None without a valid beam."""
        poses = np.asarray(pose, dtype=float).reshape(-1, 3)
        _, inliers, valid = self.rounds[-1].score(poses, scan)
        return float(inliers.max()) if valid else None

    def search(
        self,
        scan: np.ndarray,
        rng: np.random.Generator,
        count: int,
        around: np.ndarray | None = None,
    ) -> np.ndarray:
        """``count`` poses drawn from the search's posterior given ``scan`` alone.

        1. Candidates: ``density`` per m² of :attr:`free` (at most
           :data:`SEARCH_MAX_CANDIDATES`), uniform in those cells, each
           heading along the cell's nearest wall (either way, ± :data:`WALL_HEADING_STD`)
           or, for :data:`ANY_HEADING_SHARE` of them, uniform; plus, ``around`` a pose,
           :data:`LOCAL_DENSITY` per m² uniform within :data:`LOCAL_RADIUS` of it, with
           its heading ± :data:`LOCAL_HEADING_STD`. The first round's model scores them.
        2. Refine: for each later round, keep the best :data:`SEARCH_KEEP` x ``count``
           candidates, add :data:`SEARCH_COPIES` - 1 copies of each jittered by the
           round's jitter (:data:`SEARCH_ROUNDS`), score them all with its model.
        3. Draw ``count`` of the final candidates by their likelihood (systematic).

        Returns:
            (count, 3) poses x, y (m), ψ (rad).
        """
        candidates = self._global_candidates(rng, count)
        if around is not None:
            local = self._local_candidates(np.asarray(around, dtype=float), rng, count)
            candidates = np.vstack([candidates, local])
        total = len(candidates)
        loglik = self._score_many(self.rounds[0], candidates, scan)
        keep = min(SEARCH_KEEP * count, total)
        for model, (_, jitter) in zip(self.rounds[1:], SEARCH_ROUNDS, strict=True):
            best = candidates[np.argpartition(loglik, -keep)[-keep:]]
            noise = rng.standard_normal((SEARCH_COPIES, keep, 3)) * np.asarray(jitter)
            noise[0] = 0.0  # the kept candidates themselves stay in the pool
            candidates = (best[None] + noise).reshape(-1, 3)
            candidates[:, 2] = wrap_angle(candidates[:, 2])
            loglik = self._score_many(model, candidates, scan)
        weights = normalised_weights(loglik)
        return candidates[systematic_resample(weights, float(rng.random()), count)]

    def _global_candidates(self, rng: np.random.Generator, count: int) -> np.ndarray:
        if len(self.free) == 0:
            raise ValueError("the map has no free cell to search")
        res = self.grid.resolution
        area = len(self.free) * res**2
        total = min(max(int(round(self.density * area)), count), SEARCH_MAX_CANDIDATES)
        rows, cols = np.divmod(
            self.free[rng.integers(0, len(self.free), total)], self.grid.shape[1]
        )
        along = wall_direction(signed_distance_field(self.grid), rows, cols)
        along += np.pi * rng.integers(0, 2, total) + rng.standard_normal(total) * WALL_HEADING_STD
        heading = np.where(
            rng.random(total) < ANY_HEADING_SHARE, rng.uniform(-np.pi, np.pi, total), along
        )
        x = self.grid.origin[0] + (cols + rng.random(total)) * res
        y = self.grid.origin[1] + (rows + rng.random(total)) * res
        return np.column_stack([x, y, wrap_angle(heading)])

    def _local_candidates(
        self, around: np.ndarray, rng: np.random.Generator, count: int
    ) -> np.ndarray:
        total = max(int(round(LOCAL_DENSITY * math.pi * LOCAL_RADIUS**2)), count)
        radius = LOCAL_RADIUS * np.sqrt(rng.random(total))  # uniform in the disc
        angle = rng.uniform(-np.pi, np.pi, total)
        heading = around[2] + rng.standard_normal(total) * LOCAL_HEADING_STD
        return np.column_stack(
            [
                around[0] + radius * np.cos(angle),
                around[1] + radius * np.sin(angle),
                wrap_angle(heading),
            ]
        )

    @staticmethod
    def _score_many(model: MeasurementModel, poses: np.ndarray, scan: np.ndarray) -> np.ndarray:
        """(N,) log-likelihoods of many poses, in batches of :data:`SEARCH_CHUNK`."""
        return np.concatenate(
            [
                model.score(poses[i : i + SEARCH_CHUNK], scan)[0]
                for i in range(0, len(poses), SEARCH_CHUNK)
            ]
        )
