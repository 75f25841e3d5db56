"""The planner contract: observations, actions, the build context and the registry entry.

A planner declares what it may see with the class attribute ``needs_map`` (the one source
of truth; :class:`PlannerSpec` reads it from the class):

* ``needs_map = False`` (mapless and local-map planners): it is built from a
  :class:`PlannerContext` whose ``track`` and ``grid`` raise :class:`MapAccessError`, and it
  receives a :class:`ScanObservation`, which has no pose. It cannot see the map, by
  construction.
* ``needs_map = True`` (global planners): its context holds the track and the occupancy
  grid, and it receives a :class:`MapObservation`, which adds the pose.

Every observation carries what the real car measures: the scan, the wheel speed, the yaw
rate (IMU) and the command it sent last (the odometry a particle filter or an MPCC needs).

Contract of ``plan``: called once per planner step (every ``substeps * dt`` seconds) with
the newest observation; returns an :class:`Action`; must not do I/O nor change the
observation. ``reset`` is called before every lap and makes the next lap independent of the
previous ones. ``stats`` returns per-lap integer counters (e.g. ``qp_failures``) that go to
``laps.csv``. :func:`lmrace.core.planners.checker.check_planner` tests all of it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from lmrace.core.config import PlannerConfig, RunConfig
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from lmrace.core.grid import OccupancyGrid
    from lmrace.core.track import Track


@dataclass(frozen=True, slots=True)
class Action:
    """A planner command: steering angle (rad, positive left) and speed set-point (m/s)."""

    steer: float
    speed: float


@dataclass(frozen=True, slots=True)
class ScanObservation:
    """What every planner sees: the scan and the car's odometry.

    Attributes:
        scan: (num_beams,) LiDAR ranges (m), beam 0 rightmost (noisy, read-only).
        speed: wheel speed, the longitudinal speed of the car (m/s).
        yaw_rate: yaw rate from the IMU (rad/s, positive left).
        steer_cmd: the steering angle commanded at the previous step (rad; 0 at a lap start).
        speed_cmd: the speed commanded at the previous step (m/s; 0 at a lap start).
    """

    scan: np.ndarray
    speed: float
    yaw_rate: float = 0.0
    steer_cmd: float = 0.0
    speed_cmd: float = 0.0


@dataclass(frozen=True, slots=True)
class MapObservation(ScanObservation):
    """What a map-based planner sees: a :class:`ScanObservation` plus the pose.

    Attributes:
        pose: (3,) x, y (m, map frame) and yaw (rad) of the car.
    """

    pose: np.ndarray = field(kw_only=True)


Observation = ScanObservation | MapObservation


@runtime_checkable
class Planner(Protocol):
    """Maps observations to actions. See the module docstring for the contract."""

    needs_map: ClassVar[bool]

    def reset(self) -> None:
        """Forget everything from the previous lap (called before every lap)."""

    def plan(self, obs: Any) -> Action:
        """Return the command for the next planner step."""

    def stats(self) -> dict[str, int]:
        """Per-lap counters written to ``laps.csv`` (e.g. ``{"qp_failures": 0}``)."""


class MapAccessError(LmraceError):
    """A mapless planner asked its context for the track or the grid."""


@dataclass(frozen=True, eq=False)
class PlannerContext:
    """Everything a planner factory may use.

    Attributes:
        config: the resolved run configuration (``config.planner`` is the planner's own).
        timers: where the planner times its components ("perception", "planning", ...).
        seed: the planner's own random stream (a :class:`numpy.random.SeedSequence` spawned
            from the run seed), for planners that draw random numbers.
        name: the registry name being built (for messages).
    """

    config: RunConfig
    timers: Timers = NULL_TIMERS
    seed: np.random.SeedSequence = field(default_factory=lambda: np.random.SeedSequence(0))
    name: str = ""
    _track: Track | None = None
    _grid: OccupancyGrid | None = None

    @property
    def track(self) -> Track:
        """The track (map-based planners only; a mapless planner gets MapAccessError)."""
        if self._track is None:
            raise MapAccessError(f"planner '{self.name}' does not declare needs_map: no track")
        return self._track

    @property
    def grid(self) -> OccupancyGrid:
        """The occupancy grid (map-based planners only)."""
        if self._grid is None:
            raise MapAccessError(f"planner '{self.name}' does not declare needs_map: no grid")
        return self._grid

    @property
    def period(self) -> float:
        """Time between two planner calls, ``dt * substeps`` (s)."""
        sim = self.config.simulator
        return sim.dt * sim.substeps

    @property
    def beam_angles(self) -> np.ndarray:
        """(num_beams,) beam angles relative to the heading (rad)."""
        return self.config.lidar.angles()


@dataclass(frozen=True)
class PlannerSpec:
    """A registry entry: how to configure and build one planner.

    Attributes:
        name: the registry name (``--planner NAME``).
        planner_cls: the planner class; its ``needs_map`` says what the planner may see.
        config_cls: the dataclass of the planner's parameters (defaults defined there).
        factory: builds the planner from a :class:`PlannerContext`.
        summary: one line for ``lmrace planners``.
    """

    name: str
    planner_cls: type
    config_cls: type[PlannerConfig]
    factory: Callable[[PlannerContext], Planner]
    summary: str = ""

    @property
    def needs_map(self) -> bool:
        """Whether the planner is built with the track and receives the pose."""
        return bool(getattr(self.planner_cls, "needs_map", False))


class UnknownPlannerError(LmraceError):
    """No planner of that name is registered."""


def build_planner(
    spec: PlannerSpec,
    config: RunConfig,
    *,
    track: Track | None = None,
    grid: OccupancyGrid | None = None,
    timers: Timers = NULL_TIMERS,
    seed: np.random.SeedSequence | None = None,
) -> Planner:
    """Construct a planner; only a map-based one can reach the track and grid.

    Args:
        spec: the registry entry.
        config: the resolved run configuration.
        track, grid: the map; required for a map-based planner, withheld from the others.
        timers: where the planner times its components.
        seed: the planner's random stream (default: spawned from ``simulator.seed``).
    """
    if spec.needs_map and track is None:
        raise LmraceError(f"planner '{spec.name}' needs a track")
    context = PlannerContext(
        config=config,
        timers=timers,
        seed=seed if seed is not None else planner_seed(config.simulator.seed),
        name=spec.name,
        _track=track if spec.needs_map else None,
        _grid=grid if spec.needs_map else None,
    )
    return spec.factory(context)


PLANNER_STREAM = 2
"""Index of the planner's stream among the children of ``SeedSequence(seed)`` (0: starts,
1: scan noise)."""


def planner_seed(seed: int) -> np.random.SeedSequence:
    """The planner's own random stream of run ``seed``."""
    return np.random.SeedSequence(seed).spawn(PLANNER_STREAM + 1)[PLANNER_STREAM]
