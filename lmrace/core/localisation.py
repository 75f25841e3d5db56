r"""Monte Carlo localisation: a particle filter that tracks the car's pose on a known map.

The paper's global planners do not get the true pose: a particle filter localises them
every planner step from the LiDAR scan against the known map. :class:`ParticleFilter` is
that filter (:mod:`lmrace.core.planners.pose` is the glue a map-based planner uses). With
P particles x_i = (x, y, ψ) and log-weights ℓ_i, one step after one planner period Δt:

1. **Prediction** (:func:`bicycle_motion`). With v the wheel speed (the mean of the
   measurements at both ends of the period) and the yaw rate ω, every particle moves along
   the arc of a kinematic bicycle: the chord v Δt sinc(ω Δt / 2) at the heading
   ψ + ω Δt / 2, then ψ += ω Δt. ω is the IMU's yaw rate averaged over the period
   (``turn_rate: imu``) or the bicycle's ω = v tan δ / L from the commanded steering δ
   (``turn_rate: steering``, the paper author's). Then Gaussian noise
   𝒩(0, diag(σ_long², σ_lat², σ_ψ²)) is added, along and across each particle's heading.
2. **Correction.** B beams (``beams``, spread evenly over the scan at their exact angles)
   score every particle with the beam likelihood of :mod:`lmrace.core.scan_models`:
   ℓ_i += Σ_j log((1 − w_r) 𝒩(e_ij; 0, σ²) + w_r / z_max), where e_ij is the distance
   from beam j's end point to the nearest wall (``model: field``, the likelihood field)
   or the ray-cast range error (``model: beam``).
3. **Estimate**: the weighted mean of the positions and the circular mean of the headings,
   ψ̂ = atan2(Σ w_i sin ψ_i, Σ w_i cos ψ_i), with w = softmax(ℓ) (:func:`weighted_pose`),
   over the particles within :data:`ESTIMATE_RADIUS` of the most likely one: all of them
   while the filter tracks; one mode of a cloud split by a global re-initialisation.
4. **Resampling** (low-variance / systematic, :func:`systematic_resample`) when the
   effective sample size 1 / Σ w_i² drops below ``resample_threshold`` · P; the weights
   then become uniform.

Choices, with the measurements behind them (``benchmarks/bench_localisation.py`` prints
them):

* *Likelihood field by default.* On this simulator's scans it localises better than the
  ray-cast beam model (a smooth likelihood keeps more particles alive) and costs a few
  memory reads per beam instead of a ray march, which lets 100 particles x 45 beams run
  in a fraction of a millisecond. The ray-cast model remains available and is what the
  recovery (below) uses, because it tells look-alike corridors apart.
* *Measured yaw rate by default.* The commanded steering is a poor yaw-rate model on this
  car (a 0.02 s steering delay, a 3.2 rad/s steering-rate limit, tyre slip): its heading
  error per planner period is an order of magnitude above the IMU's (``--parts motion``
  of the benchmark), so ``turn_rate: steering`` needs σ_ψ ≈ 0.03 rad where ``imu`` needs
  0.01 rad.
* *Anisotropic motion noise.* The wheel speed measures the distance driven to millimetres
  per period, but the car slips sideways by centimetres in fast corners. The paper
  author's isotropic 0.05 m per period lets the cloud random-walk along straights that
  the scan cannot localise along (parallel walls, the far end beyond the range cap, as on
  esp's main straight), tens of centimetres off. The defaults are σ_long = 0.01 m,
  σ_lat = 0.03 m, σ_ψ = 0.01 rad per period.

Initialisation and recovery. The filter is told where each lap starts: the particles are
drawn from 𝒩(start pose, diag(``init_std``²)) (the paper author's filter was initialised
at the true start pose the same way). The filter is *lost* when neither its estimate nor
its most likely particle explains ``lost_inliers`` of the valid beams: a beam is explained
when the range ray cast from the pose lies within ``inlier_distance`` of the measured one.
After ``lost_steps`` lost steps in a row (the filter diverged, or the car was moved,
"kidnapped") it re-initialises from a search on the current scan alone
(:meth:`ParticleFilter.reinitialise`, :class:`~lmrace.core.global_search.GlobalSearch`):
over the free space connected to the lap's start pose and densely around its estimate;
the likelihood picks among the candidates. Every re-initialisation is counted
(:attr:`ParticleFilter.reinits`). A car moved between look-alike places (two straights
of the same width) explains the scan at the old estimate as well: no single scan tells
them apart, and the filter finds out at the next corner.

Randomness comes only from the :class:`numpy.random.SeedSequence` the filter is given;
:meth:`ParticleFilter.reset` restarts that stream, so the same seed and observations give
the same estimates, and every lap is a function of its own observations only.

Against the paper author's filter: exact beam angles (his model used a 4.7/44 rad step
for beams 24 · 4.7/1079 rad apart, 0.10 rad off at the last beam; ``beam_angles: author``
restores it), a fixed σ instead of his per-beam RMS over the particles, log-weights,
systematic resampling on a low effective sample size instead of multinomial resampling
every step, a circular heading mean, the mean of both speed measurements, the motion
noise above, recovery, and a dedicated random stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lmrace.core.config import LidarConfig
from lmrace.core.global_search import GlobalSearch
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator
from lmrace.core.particles import (
    effective_sample_size,
    normalised_weights,
    systematic_resample,
    weighted_pose,
    wrap_angle,
)
from lmrace.core.scan_models import (
    BeamLikelihood,
    FieldModel,
    MeasurementModel,
    RayCastModel,
)

ESTIMATE_RADIUS = 1.0
"""The estimate averages the particles within this distance of the most likely one (m)."""


@dataclass(frozen=True)
class ParticleFilterConfig:
    """Parameters of the particle filter (module docstring; the paper's P and B)."""

    particles: int = 100
    """Number of particles P (the paper's runs: 100) (-)."""
    beams: int = 45
    """Beams B of the measurement model, spread evenly over the scan (paper: 45) (-)."""
    beam_angles: Literal["exact", "author"] = "exact"
    """``exact``: each used beam at its true angle; ``author``: every (num_beams // B)-th
    beam modelled at -fov/2 + j fov/(B - 1), the paper author's bug (up to 0.10 rad off)."""
    model: Literal["field", "beam"] = "field"
    """Measurement model: ``field`` (likelihood field) or ``beam`` (ray cast from every
    particle); see :mod:`lmrace.core.scan_models`."""
    sigma_hit: float = 0.1
    """σ of the Gaussian hit component (m): the sensor noise (0.01 m) plus what the finite
    particle cloud and the map's 0.05 m cells add."""
    random_weight: float = 0.05
    """Weight w_r of the uniform random component of the beam likelihood (-)."""
    turn_rate: Literal["imu", "steering"] = "imu"
    """Yaw rate of the motion model: the measured (IMU) yaw rate averaged over the
    period, or ω = v tan δ / L from the commanded steering (the author's)."""
    motion_std: tuple[float, float, float] = (0.01, 0.03, 0.01)
    """Motion noise σ_long, σ_lat (m, along and across each particle's heading) and σ_ψ
    (rad) per planner period (the author's isotropic Q: 0.05, 0.05, 0.05)."""
    init_std: tuple[float, float, float] = (0.112, 0.112, 0.112)
    """Spread σ_x, σ_y (m), σ_ψ (rad) of the initial cloud around the start pose (the
    author's 5 Q: √5 · 0.05)."""
    wheelbase: float = 0.33
    """Wheelbase L of the motion model with ``turn_rate: steering`` (m)."""
    resample_threshold: float = 0.5
    """Resample when the effective sample size falls below this fraction of P (1: every
    step, as the author) (-)."""
    inlier_distance: float = 0.1
    """A beam is explained by a pose when its error is below this (m)."""
    lost_inliers: float = 0.8
    """The filter is lost when neither its estimate nor its best particle explains this
    fraction of the valid beams (ray cast) (-)."""
    lost_steps: int = 3
    """Consecutive lost steps that trigger a global re-initialisation (0: never) (-)."""
    reinit_density: float = 100.0
    """Candidate poses per m² of free space scored at a global re-initialisation (1/m²)."""
    reinit_clearance: float = 0.15
    """Candidates keep at least this distance to every wall: half the car's width (m)."""

    def __post_init__(self) -> None:
        problems = []
        if self.particles < 1 or self.beams < 1:
            problems.append("particles and beams must be >= 1")
        if not self.sigma_hit > 0 or not self.wheelbase > 0 or not self.inlier_distance > 0:
            problems.append("sigma_hit, wheelbase and inlier_distance must be > 0")
        if not 0.0 < self.random_weight < 1.0:
            problems.append("random_weight must be in (0, 1)")
        for name in ("motion_std", "init_std"):
            values = getattr(self, name)
            if len(values) != 3 or any(not v >= 0 for v in values):
                problems.append(f"{name} must be three values >= 0")
        if not 0.0 <= self.resample_threshold <= 1.0 or not 0.0 <= self.lost_inliers <= 1.0:
            problems.append("resample_threshold and lost_inliers must be in [0, 1]")
        if self.lost_steps < 0 or not self.reinit_density > 0 or self.reinit_clearance < 0:
            problems.append("need lost_steps >= 0, reinit_density > 0, reinit_clearance >= 0")
        if problems:
            raise ValueError("; ".join(problems))

    def likelihood(self, max_range: float) -> BeamLikelihood:
        """The beam likelihood these parameters define, for a scanner capped at ``max_range``."""
        return BeamLikelihood(self.sigma_hit, self.random_weight, max_range, self.inlier_distance)


# --------------------------------------------------------------------------- pure functions


def bicycle_motion(particles: np.ndarray, speed: float, yaw_rate: float, dt: float) -> np.ndarray:
    """Move poses along the arc of a kinematic bicycle (noise-free).

    Args:
        particles: (P, 3) x, y (m), ψ (rad).
        speed: speed v over the period (m/s).
        yaw_rate: ω (rad/s).
        dt: the period Δt (s).

    Returns:
        (P, 3): the chord v Δt sinc(ω Δt / 2) at heading ψ + ω Δt / 2, then ψ += ω Δt
        (wrapped to [-π, π)); exact for a constant v and ω.
    """
    turn = yaw_rate * dt
    chord = speed * dt * np.sinc(turn / (2.0 * np.pi))  # np.sinc(x) = sin(πx) / (πx)
    mid = particles[:, 2] + 0.5 * turn
    out = np.empty_like(particles)
    out[:, 0] = particles[:, 0] + chord * np.cos(mid)
    out[:, 1] = particles[:, 1] + chord * np.sin(mid)
    out[:, 2] = wrap_angle(particles[:, 2] + turn)
    return out


def beam_selection(
    lidar: LidarConfig, used: int, angles: str = "exact"
) -> tuple[np.ndarray, np.ndarray]:
    """The beams a measurement model reads, and the angles it gives them.

    Args:
        lidar: the scanner.
        used: number of beams B.
        angles: ``exact`` (B beams spread evenly over the scan, ends included, at their
            true angles) or ``author`` (every (num_beams // B)-th beam from beam 0, at
            -fov/2 + j fov/(B - 1): the paper author's angles).

    Returns:
        (B,) int beam indices, (B,) model angles relative to the heading (rad).
    """
    n = lidar.num_beams
    used = min(used, n)
    if angles == "author":
        idx = np.arange(used, dtype=np.int64) * max(n // used, 1)
        return idx, np.linspace(-lidar.fov / 2.0, lidar.fov / 2.0, used)
    idx = np.unique(np.round(np.linspace(0, n - 1, used)).astype(np.int64))
    return idx, lidar.angles()[idx]


def measurement_model(
    grid: OccupancyGrid, lidar: LidarConfig, cfg: ParticleFilterConfig
) -> MeasurementModel:
    """The measurement model ``cfg.model`` selects, on the beams of :func:`beam_selection`."""
    beams, angles = beam_selection(lidar, cfg.beams, cfg.beam_angles)
    likelihood = cfg.likelihood(lidar.max_range)
    if cfg.model == "field":
        return FieldModel(grid, beams, angles, likelihood, lidar.max_range)
    if cfg.beam_angles == "author":  # a scanner whose own beams sit at the author's angles
        own = LidarConfig(num_beams=len(beams), fov=lidar.fov, max_range=lidar.max_range)
        return RayCastModel(ScanSimulator(grid, own), beams, likelihood, np.arange(len(beams)))
    return RayCastModel(ScanSimulator(grid, lidar), beams, likelihood)


# --------------------------------------------------------------------------- the filter


class ParticleFilter:
    """Monte Carlo localisation on a known map (see the module docstring).

    Args:
        model: the measurement model (:func:`measurement_model`).
        cfg: the filter's parameters.
        period: the planner period Δt between two :meth:`step` calls (s).
        seed: the filter's random stream; :meth:`reset` restarts it.
        recovery: lost-filter detection and global search (None: never re-initialise).

    Attributes:
        particles: (P, 3) x, y (m), ψ (rad) of the particles.
        log_weights: (P,) their log-weights (any offset).
        last_particles, last_weights, last_estimate: the particles and normalised weights
            of the last correction (before resampling) and the estimate made from them.
        fit: the fraction of the valid beams the last estimate explained (ray cast), or
            None (no recovery, or no valid beam).
        reinits, resamples: re-initialisations and resamplings since :meth:`reset`.
        reinitialised: whether the last step re-initialised the filter.
    """

    def __init__(
        self,
        model: MeasurementModel,
        cfg: ParticleFilterConfig,
        period: float,
        seed: np.random.SeedSequence,
        recovery: GlobalSearch | None = None,
    ) -> None:
        self.model = model
        self.cfg = cfg
        self.period = float(period)
        self.recovery = recovery
        self._seed = seed
        self._q = np.asarray(cfg.motion_std, dtype=float)
        self.reset()

    @classmethod
    def for_map(
        cls,
        grid: OccupancyGrid,
        lidar: LidarConfig,
        cfg: ParticleFilterConfig,
        period: float,
        seed: np.random.SeedSequence,
    ) -> ParticleFilter:
        """A filter on ``grid`` for scans of ``lidar``, with recovery unless ``lost_steps`` is 0."""
        recovery = None
        if cfg.lost_steps > 0:
            beams, _ = beam_selection(lidar, cfg.beams)  # exact angles, whatever the model's
            likelihood = cfg.likelihood(lidar.max_range)
            recovery = GlobalSearch.for_map(
                grid, lidar, beams, likelihood, cfg.reinit_clearance, cfg.reinit_density
            )
        return cls(measurement_model(grid, lidar, cfg), cfg, period, seed, recovery)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Restart the random stream and the counters; the particles wait for :meth:`start`."""
        self.rng = np.random.default_rng(self._seed)
        self.particles = np.zeros((self.cfg.particles, 3))
        self.log_weights = np.zeros(self.cfg.particles)
        self.last_particles = self.particles
        self.last_weights = self.weights
        self.last_estimate = np.zeros(3)
        self.fit: float | None = None
        self.reinits = 0
        self.resamples = 0
        self.reinitialised = False
        self._lost = 0
        self._speed = 0.0
        self._yaw_rate = 0.0

    @property
    def weights(self) -> np.ndarray:
        """(P,) normalised weights."""
        return normalised_weights(self.log_weights)

    def start(
        self, pose: np.ndarray, scan: np.ndarray, speed: float = 0.0, yaw_rate: float = 0.0
    ) -> np.ndarray:
        """Draw the particles around the lap's start ``pose``, then correct with ``scan``.

        Args:
            pose: (3,) the start pose the filter is told (x, y m; ψ rad).
            scan: the first (num_beams,) scan (m).
            speed, yaw_rate: the first odometry readings (m/s, rad/s).

        Returns:
            (3,) the estimate.
        """
        spread = self.rng.standard_normal((self.cfg.particles, 3)) * np.asarray(self.cfg.init_std)
        self.particles = np.asarray(pose, dtype=float).reshape(1, 3) + spread
        self.particles[:, 2] = wrap_angle(self.particles[:, 2])
        self.log_weights = np.zeros(self.cfg.particles)
        self._speed, self._yaw_rate = float(speed), float(yaw_rate)
        if self.recovery is not None:
            self.recovery.confine(pose)
        return self._correct(scan)

    def step(
        self, scan: np.ndarray, speed: float, steer: float, yaw_rate: float = 0.0
    ) -> np.ndarray:
        """One filter step after one planner period: predict, correct, estimate, resample.

        Args:
            scan: the new (num_beams,) scan (m).
            speed: the wheel speed measured now (m/s).
            steer: the steering commanded over the period (rad; ``turn_rate: steering``).
            yaw_rate: the yaw rate measured now (rad/s; ``turn_rate: imu``).

        Returns:
            (3,) the estimate of the pose at which ``scan`` was taken.
        """
        v = 0.5 * (self._speed + float(speed))
        if self.cfg.turn_rate == "imu":
            omega = 0.5 * (self._yaw_rate + float(yaw_rate))
        else:
            omega = v * math.tan(float(steer)) / self.cfg.wheelbase
        self._speed, self._yaw_rate = float(speed), float(yaw_rate)
        self.predict(v, omega)
        return self._correct(scan)

    # ------------------------------------------------------------------ the steps
    def predict(self, speed: float, yaw_rate: float) -> None:
        """Move every particle by :func:`bicycle_motion` over one period, then add the
        motion noise along and across its heading."""
        if not (math.isfinite(speed) and math.isfinite(yaw_rate)):
            speed, yaw_rate = 0.0, 0.0  # no usable odometry: only the noise moves them
        moved = bicycle_motion(self.particles, speed, yaw_rate, self.period)
        noise = self.rng.standard_normal(moved.shape) * self._q
        cos, sin = np.cos(moved[:, 2]), np.sin(moved[:, 2])
        moved[:, 0] += cos * noise[:, 0] - sin * noise[:, 1]
        moved[:, 1] += sin * noise[:, 0] + cos * noise[:, 1]
        moved[:, 2] = wrap_angle(moved[:, 2] + noise[:, 2])
        self.particles = moved

    def update(self, scan: np.ndarray) -> int:
        """Add the measurement log-likelihood of ``scan`` to the log-weights.

        Returns:
            The number of valid beams used (0: the scan carried no information and the
            weights are unchanged).
        """
        loglik, _, valid = self.model.score(self.particles, scan)
        if valid:
            self.log_weights = self.log_weights + loglik
            self.log_weights -= self.log_weights.max()
        return valid

    def resample(self, weights: np.ndarray | None = None) -> bool:
        """Systematic resampling when the effective sample size is below the threshold.

        Args:
            weights: the normalised weights, if already at hand (default: computed).

        Returns:
            Whether the particles were resampled.
        """
        weights = self.weights if weights is None else weights
        if effective_sample_size(weights) >= self.cfg.resample_threshold * len(weights):
            return False
        idx = systematic_resample(weights, float(self.rng.random()))
        self.particles = self.particles[idx]
        self.log_weights = np.zeros(len(idx))
        self.resamples += 1
        return True

    def _correct(self, scan: np.ndarray) -> np.ndarray:
        """Update, estimate, check for a collapse (then re-initialise), resample."""
        self.update(scan)
        self.reinitialised = False
        self.last_particles = self.particles
        self.last_weights = self.weights
        self._estimate()
        if self.recovery is not None:
            best = self.last_particles[int(np.argmax(self.last_weights))]
            self.fit = self.recovery.fit(np.vstack([self.last_estimate, best]), scan)
            lost = self.fit is not None and self.fit < self.cfg.lost_inliers
            self._lost = self._lost + 1 if lost else 0
            if self._lost >= self.cfg.lost_steps:
                self.reinitialise(scan)
                return self.last_estimate
        self.resample(self.last_weights)
        return self.last_estimate

    def _estimate(self) -> None:
        self.last_estimate = weighted_pose(self.last_particles, self.last_weights, ESTIMATE_RADIUS)

    def reinitialise(self, scan: np.ndarray) -> None:
        """Re-initialise from the recovery's search on ``scan`` alone, over the whole
        map and densely around the last estimate; the weights become uniform and the
        estimate is made from the new particles."""
        if self.recovery is None:
            raise ValueError("this filter has no recovery (lost_steps = 0)")
        self.particles = self.recovery.search(
            scan, self.rng, self.cfg.particles, around=self.last_estimate
        )
        self.log_weights = np.zeros(self.cfg.particles)
        self.last_particles = self.particles
        self.last_weights = self.weights
        self._estimate()
        self.reinits += 1
        self.reinitialised = True
        self._lost = 0
