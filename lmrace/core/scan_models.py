r"""Measurement models of a LiDAR scan: how well does a pose on a known map explain a scan?

The correction step of Monte Carlo localisation (:mod:`lmrace.core.localisation`) scores
many poses x_i against one scan z with B of its beams. Each beam's likelihood is a mixture
of a Gaussian "hit" on an error e_j and a uniform "random" floor (Thrun, Burgard & Fox,
*Probabilistic Robotics*, §6.3–6.4)::

    p(z_j | x) = (1 − w_r) 𝒩(e_j; 0, σ²) + w_r / z_max                    (beam likelihood)

and the beams are taken as independent, log p(z | x) = Σ_j log p(z_j | x). Two errors:

* :class:`RayCastModel` (the *beam model*): e_j = ẑ_j(x) − z_j, with ẑ the range ray
  cast on the map from the pose (:meth:`lmrace.core.lidar.ScanSimulator.cast`: every pose
  and beam in one compiled call). Exact, and the more discriminative of the two (a wrong
  pose in a look-alike corridor predicts other ranges ahead and behind), but each beam
  is a ray march.
* :class:`FieldModel` (the *likelihood field*): e_j = the signed distance from the beam's
  end point x ⊕ z_j to the nearest wall, read by bilinear interpolation from a distance
  field computed once (:func:`signed_distance_field`), so a beam costs four memory reads;
  the per-beam log-likelihood is read from a table. Smooth in the pose, blind to what the
  beam passed through on the way, and it skips no-return beams (ranges at the cap).

The floor w_r keeps one odd beam (a reflection, an unmapped obstacle, a pose slightly
inside a wall) from vetoing a pose, and bounds each beam's contribution. The short and
max-range components of Thrun's beam model are left out: the simulated world holds no
unmapped obstacles, and a beam reaching the range cap is predicted at the cap by the ray
caster. Non-finite and non-positive ranges are skipped. A pose off the map or inside a
wall explains no beam (the floor on every beam).

Besides the log-likelihood, both models return each pose's *inlier fraction*: the
fraction of the valid beams whose |e_j| is below the inlier distance.
"""

from __future__ import annotations

import copy
import math
import weakref
from typing import Protocol

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator

OFF_MAP_DISTANCE = 1e3
"""Likelihood-field distance of a point off the map (m): unexplained by any wall."""
NO_RETURN_MARGIN = 0.05
"""A range within this of ``max_range`` is a no-return beam; the field model skips it (m)."""
TABLE_STEP = 1e-3
"""Spacing of the tabulated beam log-likelihood of the field model (m)."""
TABLE_SIGMAS = 8.0
"""The table reaches this many σ; beyond, the Gaussian is below 1e-13 of its peak (-)."""
SQRT_2PI = math.sqrt(2.0 * math.pi)


class BeamLikelihood:
    """The beam likelihood of the module docstring.

    log p(e) = log((1 − w_r) 𝒩(e; 0, σ²) + w_r / z_max), exactly (:meth:`log_likelihood`)
    and tabulated (``table``: every :data:`TABLE_STEP` metres of |e| up to
    :data:`TABLE_SIGMAS` σ, then the floor log(w_r / z_max); linear interpolation in it is
    within TABLE_STEP² max|f''| / 8 of the exact f = log p, and f'' peaks where the
    Gaussian meets the floor).

    Args:
        sigma: σ of the hit component (m).
        random_weight: w_r, in (0, 1).
        max_range: z_max, the range cap of the scanner (m).
        inlier_distance: a beam with |e| below this is an inlier (m).
    """

    def __init__(
        self, sigma: float, random_weight: float, max_range: float, inlier_distance: float
    ) -> None:
        if not (sigma > 0 and 0 < random_weight < 1 and max_range > 0 and inlier_distance > 0):
            raise ValueError("need sigma > 0, 0 < random_weight < 1, max_range > 0, inlier > 0")
        self.sigma = float(sigma)
        self.random_weight = float(random_weight)
        self.max_range = float(max_range)
        self.inv_var = 1.0 / sigma**2
        self.hit_coef = (1.0 - random_weight) / (sigma * SQRT_2PI)
        self.floor = random_weight / max_range
        self.inlier = float(inlier_distance)
        n = int(math.ceil(TABLE_SIGMAS * sigma / TABLE_STEP))
        self.table = np.append(self.log_likelihood(np.arange(n) * TABLE_STEP), np.log(self.floor))
        self.inv_step = 1.0 / TABLE_STEP

    def scaled(self, factor: float) -> BeamLikelihood:
        """The same likelihood with σ multiplied by ``factor``."""
        return BeamLikelihood(factor * self.sigma, self.random_weight, self.max_range, self.inlier)

    def log_likelihood(self, err: np.ndarray) -> np.ndarray:
        """Per-beam log-likelihood of errors ``err`` (m), same shape."""
        gauss = np.exp(-0.5 * self.inv_var * np.square(err))
        return np.log(self.hit_coef * gauss + self.floor)


class MeasurementModel(Protocol):
    """Scores poses against a scan."""

    beams: np.ndarray
    """(B,) indices of the scan's beams the model reads."""

    def score(self, poses: np.ndarray, scan: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Score (P, 3) poses against a full (num_beams,) scan.

        Returns:
            (P,) log p(z | x), (P,) inlier fractions, and the number of valid beams (0:
            the scan carries no information; both arrays are then zeros).
        """


class RayCastModel:
    """The beam model: e_j = ẑ_j(x) − z_j, ranges ray cast on the map from each pose.

    Args:
        scanner: casts the model's rays; its beam ``k`` models scan beam ``beams[k]``.
        beams: (B,) indices of the scan beams, one per beam of ``scanner``'s selection.
        likelihood: the beam likelihood.
        cast_beams: (B,) the scanner's beams to cast (default: ``beams``). A scanner of
            exactly B beams with ``cast_beams = arange(B)`` models other beam angles.
    """

    def __init__(
        self,
        scanner: ScanSimulator,
        beams: np.ndarray,
        likelihood: BeamLikelihood,
        cast_beams: np.ndarray | None = None,
    ) -> None:
        self.scanner = scanner
        self.beams = np.asarray(beams, dtype=np.int64)
        self.cast_beams = self.beams if cast_beams is None else np.asarray(cast_beams, np.int64)
        self.likelihood = likelihood

    def with_likelihood(self, likelihood: BeamLikelihood) -> RayCastModel:
        """The same model with another beam likelihood (sharing the scanner)."""
        out = copy.copy(self)
        out.likelihood = likelihood
        return out

    def score(self, poses: np.ndarray, scan: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        z = np.asarray(scan, dtype=float)[self.beams]
        valid = np.isfinite(z) & (z > 0.0)
        n = int(valid.sum())
        count = len(poses)
        if n == 0:
            return np.zeros(count), np.zeros(count), 0
        err = self.scanner.cast(poses, self.cast_beams[valid]) - z[valid]
        loglik = self.likelihood.log_likelihood(err).sum(axis=1)
        inliers = (np.abs(err) < self.likelihood.inlier).mean(axis=1)
        return loglik, inliers, n


_SDF_CACHE: weakref.WeakKeyDictionary[OccupancyGrid, np.ndarray] = weakref.WeakKeyDictionary()
"""Distance fields already computed, per grid (a grid is immutable)."""


def signed_distance_field(grid: OccupancyGrid) -> np.ndarray:
    """(H, W) float64, read-only: signed distance from each cell centre to the walls (m).

    Positive in free cells (the distance to the nearest occupied cell centre minus half a
    cell), negative in occupied ones (minus the distance to the nearest free cell centre,
    plus half a cell): interpolated between centres, the zero crossing lies on the cell
    edges of the boundary, where the scan simulator's rays stop. :data:`OFF_MAP_DISTANCE`
    everywhere on a grid without walls. Computed once per grid (two Euclidean distance
    transforms) and shared.
    """
    field = _SDF_CACHE.get(grid)
    if field is None:
        res = grid.resolution
        occ = grid.occupied
        if not occ.any():
            field = np.full(grid.shape, OFF_MAP_DISTANCE)
        else:
            field = distance_transform_edt(~occ) * res - 0.5 * res
            if (~occ).any():
                inside = distance_transform_edt(occ) * res - 0.5 * res
                field[occ] = -inside[occ]
        field = np.ascontiguousarray(field)
        field.setflags(write=False)
        _SDF_CACHE[grid] = field
    return field


@njit(cache=True)
def field_scores(
    poses: np.ndarray,
    ranges: np.ndarray,
    cos_b: np.ndarray,
    sin_b: np.ndarray,
    sdf: np.ndarray,
    res: float,
    ox: float,
    oy: float,
    table: np.ndarray,
    inv_step: float,
    inlier: float,
    loglik: np.ndarray,
    inliers: np.ndarray,
) -> None:
    """Likelihood-field log-likelihood and inlier fraction of every pose.

    Args:
        poses: (P, 3) x, y (m), ψ (rad).
        ranges: (B,) the valid measured ranges (m).
        cos_b, sin_b: (B,) cos and sin of their beam angles relative to the heading.
        sdf: (H, W) :func:`signed_distance_field` (m).
        res, ox, oy: the grid's cell size and lower-left corner (m).
        table: the beam log-likelihood every 1 / inv_step metres of |e|; its last entry,
            the floor, applies beyond (:class:`BeamLikelihood`).
        inv_step: 1 / table spacing (1/m).
        inlier: the inlier distance (m).
        loglik, inliers: (P,) outputs.
    """
    h, w = sdf.shape
    nb = ranges.shape[0]
    last = table.shape[0] - 1
    log_floor = table[last]
    for p in range(poses.shape[0]):
        x, y, yaw = poses[p, 0], poses[p, 1], poses[p, 2]
        finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)
        col = math.floor((x - ox) / res) if finite else -1.0
        row = math.floor((y - oy) / res) if finite else -1.0
        if not (0 <= row < h and 0 <= col < w) or sdf[int(row), int(col)] < 0.0:
            loglik[p] = nb * log_floor  # off the map or inside a wall: no beam explained
            inliers[p] = 0.0
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        total = 0.0
        hits = 0
        for b in range(nb):
            r = ranges[b]
            # the end point in cell-centre coordinates, for bilinear interpolation
            u = (x + r * (c * cos_b[b] - s * sin_b[b]) - ox) / res - 0.5
            v = (y + r * (s * cos_b[b] + c * sin_b[b]) - oy) / res - 0.5
            fu, fv = math.floor(u), math.floor(v)
            j, i = int(fu), int(fv)
            if not (0 <= i < h - 1 and 0 <= j < w - 1):
                total += log_floor
                continue
            a, bb = u - fu, v - fv
            d = abs(
                (1.0 - bb) * ((1.0 - a) * sdf[i, j] + a * sdf[i, j + 1])
                + bb * ((1.0 - a) * sdf[i + 1, j] + a * sdf[i + 1, j + 1])
            )
            t = d * inv_step
            k = int(t)
            if k < last:
                total += table[k] + (t - k) * (table[k + 1] - table[k])
            else:
                total += log_floor
            if d < inlier:
                hits += 1
        loglik[p] = total
        inliers[p] = hits / nb if nb else 0.0


class FieldModel:
    """The likelihood field: e_j = signed distance from the beam's end point to a wall.

    Args:
        grid: the map.
        beams: (B,) indices of the scan beams read.
        angles: (B,) the angles the model gives those beams, relative to the heading (rad).
        likelihood: the beam likelihood.
        max_range: the scanner's range cap (m); ranges within :data:`NO_RETURN_MARGIN` of
            it are no-return beams and skipped.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        beams: np.ndarray,
        angles: np.ndarray,
        likelihood: BeamLikelihood,
        max_range: float,
    ) -> None:
        self.beams = np.asarray(beams, dtype=np.int64)
        self.likelihood = likelihood
        self._cos = np.ascontiguousarray(np.cos(angles), dtype=np.float64)
        self._sin = np.ascontiguousarray(np.sin(angles), dtype=np.float64)
        self._sdf = signed_distance_field(grid)
        self._res = float(grid.resolution)
        self._origin = (float(grid.origin[0]), float(grid.origin[1]))
        self._no_return = float(max_range) - NO_RETURN_MARGIN

    def with_likelihood(self, likelihood: BeamLikelihood) -> FieldModel:
        """The same model with another beam likelihood (sharing the distance field)."""
        out = copy.copy(self)
        out.likelihood = likelihood
        return out

    def score(self, poses: np.ndarray, scan: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        z = np.asarray(scan, dtype=float)[self.beams]
        valid = np.isfinite(z) & (z > 0.0) & (z < self._no_return)
        n = int(valid.sum())
        poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
        count = len(poses)
        if n == 0:
            return np.zeros(count), np.zeros(count), 0
        loglik, inliers = np.empty(count), np.empty(count)
        lik = self.likelihood
        field_scores(
            poses, np.ascontiguousarray(z[valid]), self._cos[valid], self._sin[valid],
            self._sdf, self._res, *self._origin, lik.table, lik.inv_step, lik.inlier,
            loglik, inliers,
        )  # fmt: skip
        return loglik, inliers, n
