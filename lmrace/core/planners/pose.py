"""Where a map-based planner gets its pose: the true pose, or a particle filter's estimate.

A map-based planner (``needs_map``) receives :class:`~lmrace.core.planners.base.MapObservation`,
which carries the simulator's true pose. Its configuration inherits
:class:`LocalisationOptions` (``planner.localisation: true | pf`` and ``planner.pf.*``), it
builds its pose source with :func:`make_pose_source` and asks it for the pose every step::

    self.localiser = make_pose_source(cfg, ctx)       # in the factory
    pose = self.localiser.pose(obs)                   # in plan(); reset() in reset()

and passes ``stats()``, ``metrics()`` and ``snapshot()`` on. With ``pf`` the planner sees
only the estimate: :class:`FilteredPose` reads the observed pose once per lap, to start
the filter at the lap's start pose (the paper's filter was told it too), and afterwards
only to score the estimate for the per-lap error metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from lmrace.core.localisation import ParticleFilter, ParticleFilterConfig
from lmrace.core.timing import NULL_TIMERS, Timers

if TYPE_CHECKING:
    from lmrace.core.planners.base import MapObservation, PlannerContext


@dataclass(frozen=True)
class LocalisationOptions:
    """The pose source of a map-based planner; a planner configuration inherits these
    fields (``planner.localisation``, ``planner.pf.*``) and calls
    :meth:`check_localisation` from its ``__post_init__``."""

    localisation: Literal["true", "pf"] | bool = "true"
    """Pose source: ``true``, the simulator's pose (YAML's bare ``true`` is accepted), or
    ``pf``, the particle filter's estimate (told only each lap's start pose)."""
    pf: ParticleFilterConfig = field(default_factory=ParticleFilterConfig)
    """The particle filter's parameters (used with ``localisation: pf``)."""

    def check_localisation(self) -> list[str]:
        """Normalise ``localisation`` (True -> "true"); return its problems."""
        if self.localisation is True:
            object.__setattr__(self, "localisation", "true")
        if self.localisation not in ("true", "pf"):
            return [f"localisation must be true or pf, got {self.localisation!r}"]
        return []


@dataclass(frozen=True, eq=False)
class LocalisationSnapshot:
    """The filter after one step (figures).

    Attributes:
        estimate: (3,) the pose estimate (x, y m; ψ rad).
        particles: (P, 3) float32 particles after the correction, before resampling.
        weights: (P,) float32 their normalised weights.
        reinitialised: whether this step re-initialised the filter from a search.
    """

    estimate: np.ndarray
    particles: np.ndarray
    weights: np.ndarray
    reinitialised: bool = False


class PoseSource(Protocol):
    """Where a map-based planner gets its pose from (:func:`make_pose_source`)."""

    def reset(self) -> None:
        """Forget the previous lap."""

    def pose(self, obs: MapObservation) -> np.ndarray:
        """(3,) the pose the planner must use at this observation."""

    def stats(self) -> dict[str, int]:
        """Per-lap integer counters (``laps.csv``)."""

    def metrics(self) -> dict[str, float]:
        """Per-lap float metrics (``laps.csv``)."""

    def snapshot(self) -> LocalisationSnapshot | None:
        """The state after the last :meth:`pose` call, for figures (None: nothing to show)."""


class TruePose:
    """The simulator's pose, as observed."""

    def reset(self) -> None:
        return None

    def pose(self, obs: MapObservation) -> np.ndarray:
        return np.asarray(obs.pose, dtype=float)

    def stats(self) -> dict[str, int]:
        return {}

    def metrics(self) -> dict[str, float]:
        return {}

    def snapshot(self) -> LocalisationSnapshot | None:
        return None


ERROR_PERCENTILE = 99
"""Percentile of the per-lap position error reported as ``pf_err_p99_m``."""


class FilteredPose:
    """The particle filter's estimate; the observed pose is used once per lap, to start.

    The first observation after :meth:`reset` starts the filter around its pose (the
    filter is told where the lap starts); every later call runs one filter step on the
    scan and odometry and returns the estimate. The observed pose of those later calls is
    only compared with the estimate for the per-lap error metrics, after the estimate was
    made; it never reaches the filter or the planner. The filter runs under the timer
    section ``localisation``.
    """

    def __init__(self, pf: ParticleFilter, timers: Timers = NULL_TIMERS) -> None:
        self.pf = pf
        self.timers = timers
        self.reset()

    def reset(self) -> None:
        self.pf.reset()
        self._started = False
        self._errors: list[float] = []

    def pose(self, obs: MapObservation) -> np.ndarray:
        t0 = self.timers.start()
        if self._started:
            estimate = self.pf.step(obs.scan, obs.speed, obs.steer_cmd, obs.yaw_rate)
        else:
            estimate = self.pf.start(obs.pose, obs.scan, obs.speed, obs.yaw_rate)
            self._started = True
        self.timers.stop("localisation", t0)
        true = np.asarray(obs.pose, dtype=float)  # scoring only, after the estimate
        self._errors.append(math.hypot(estimate[0] - true[0], estimate[1] - true[1]))
        return estimate.copy()

    def stats(self) -> dict[str, int]:
        return {"pf_reinits": int(self.pf.reinits)}

    def metrics(self) -> dict[str, float]:
        """Position error of the estimate (m): ``pf_err_mean_m``, ``_p99_m``, ``_max_m``."""
        err = np.asarray(self._errors, dtype=float)
        if err.size == 0 or not np.all(np.isfinite(err)):
            nan = float("nan")
            return {"pf_err_mean_m": nan, "pf_err_p99_m": nan, "pf_err_max_m": nan}
        return {
            "pf_err_mean_m": float(err.mean()),
            "pf_err_p99_m": float(np.percentile(err, ERROR_PERCENTILE)),
            "pf_err_max_m": float(err.max()),
        }

    def snapshot(self) -> LocalisationSnapshot:
        pf = self.pf
        return LocalisationSnapshot(
            estimate=pf.last_estimate.copy(),
            particles=pf.last_particles.astype(np.float32),
            weights=pf.last_weights.astype(np.float32),
            reinitialised=pf.reinitialised,
        )


def make_pose_source(
    options: LocalisationOptions,
    ctx: PlannerContext,
    seed: np.random.SeedSequence | None = None,
) -> PoseSource:
    """The pose source ``options.localisation`` selects for the planner built from ``ctx``.

    Args:
        options: the planner's configuration.
        ctx: its build context (grid, lidar configuration, period, timers).
        seed: the filter's random stream (default ``ctx.seed``; a planner that draws
            random numbers of its own passes a child of it, ``ctx.seed.spawn(1)[0]``).
    """
    if options.localisation != "pf":
        return TruePose()
    stream = ctx.seed if seed is None else seed
    pf = ParticleFilter.for_map(ctx.grid, ctx.config.lidar, options.pf, ctx.period, stream)
    return FilteredPose(pf, ctx.timers)
