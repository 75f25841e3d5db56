"""The race simulator: 100 Hz dynamics, planners at 25 Hz, collisions, laps and lap logs.

The environment API (in the spirit of Gymnasium)::

    obs = sim.reset(start_s, rng)          # car at rest on the centre line at start_s
    while True:
        step = sim.step(action)            # one planner period
        if step.status != "running":
            break
        obs = step.obs

One :meth:`Simulator.step` (``substeps * dt`` = 0.04 s by default):

1. ``substeps`` dynamics steps of ``dt`` hold the action; after **every** dynamics step the
   body is checked against the grid (a crash ends the lap at that time) and the start line
   is tested for the finishing crossing;
2. progress along the centre line is updated;
3. unless the lap has ended, a new scan is taken: the next :class:`ScanObservation`.

Steps 1-2 are one compiled call (:func:`lmrace.core.physics.planner_period`), step 3 another
(:meth:`lmrace.core.lidar.ScanSimulator.scan_at`); :class:`lmrace.core.batch.BatchSimulator`
steps many independent cars with the same kernels and the same numbers.

Lap accounting improves on the paper's simulator: a lap is complete when the car crosses
the line through its own start pose, perpendicular to the track, after covering at least
``min_lap_fraction`` of the lap; the finish time is interpolated linearly inside the dynamics
step of the crossing (no early 0.995 cut-off, no 0.04 s quantisation). A lap still running
after ``time_limit`` ends as ``timeout``.

:meth:`Simulator.run_lap` drives one planner over one lap with that API and returns a
:class:`LapLog`. A planner that declares ``needs_map`` receives a :class:`MapObservation`
(the observation plus the true pose); the others the bare :class:`ScanObservation`.

Randomness: the run seed feeds one :class:`numpy.random.SeedSequence`; its first child
draws the start positions (so every planner sees the same starts), its second spawns one
scan-noise stream per lap, its third is the planner's own stream. Same seed, same machine:
the same numbers, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lmrace.core import physics
from lmrace.core.collision import CollisionChecker
from lmrace.core.config import RunConfig
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator
from lmrace.core.physics import (
    A_COVERED,
    A_LAP_TIME,
    A_S,
    COMPLETE,
    CRASH,
    L_DX,
    L_DY,
    L_HALF,
    L_OX,
    L_OY,
    N_DYN,
    N_PENDING,
    PeriodArrays,
    advance_covered,
    planner_period,
)
from lmrace.core.planners.base import Action, MapObservation, Planner, ScanObservation
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.core.track import TRACKER_LOST_DISTANCE, ProgressTracker, Track
from lmrace.core.vehicle import S_BETA, S_DELTA, S_V, S_X, S_Y, S_YAW, S_YAW_RATE, Vehicle

LapStatus = Literal["complete", "crash", "timeout"]
StepStatus = Literal["running", "complete", "crash", "timeout"]

TRACE_COLUMNS = (
    "t", "x", "y", "yaw", "v", "delta", "steer_cmd", "speed_cmd", "s", "yaw_rate", "beta",
)  # fmt: skip
"""Columns of a lap trace: one row per planner step, the state when the command was chosen
(time s, position m, yaw rad, speed m/s, steering rad, commands, centre-line arc length m,
yaw rate rad/s, slip angle rad)."""
T_T, T_X, T_Y, T_YAW, T_V, T_DELTA, T_STEER_CMD, T_SPEED_CMD, T_S, T_YAW_RATE, T_BETA = range(
    len(TRACE_COLUMNS)
)
"""Indices of the trace columns."""

START_LINE_MARGIN = 1.0
"""The start line reaches this far beyond the widest track half-width (m)."""
POSE_INDEX = np.array([S_X, S_Y, S_YAW])
"""State entries of the pose x, y, yaw."""


@dataclass(frozen=True, slots=True)
class StepInfo:
    """What the simulator knows after a step and a planner must not (privileged).

    Attributes:
        t: simulated time since the reset (s).
        state: (7,) copy of the vehicle state (:data:`lmrace.core.vehicle.STATE_FIELDS`).
        s: arc length of the car's projection on the centre line (m).
        covered: centre-line distance covered since the start, signed (m).
        lap_time: the finish time for a complete lap, the end time otherwise (s); NaN while
            running.
    """

    t: float
    state: np.ndarray
    s: float
    covered: float
    lap_time: float = float("nan")

    @property
    def pose(self) -> np.ndarray:
        """(3,) x, y, yaw of the car."""
        return self.state[[S_X, S_Y, S_YAW]]


@dataclass(frozen=True, slots=True)
class Step:
    """The result of :meth:`Simulator.step`.

    Attributes:
        obs: the new observation; ``None`` once the lap has ended (no scan is taken).
        status: ``running``, or how the lap ended (``complete``, ``crash``, ``timeout``).
        info: the privileged state (:class:`StepInfo`).
    """

    obs: ScanObservation | None
    status: StepStatus
    info: StepInfo


@dataclass
class LapLog:
    """Everything recorded about one lap.

    Attributes:
        lap: lap index in the run (0 starts at the track's start pose).
        start_s: arc length of the start pose (m).
        status: ``complete``, ``crash`` or ``timeout``.
        lap_time: finish time for a complete lap, else the time at the end (s).
        progress: centre-line distance covered (m); the track length for a complete lap.
        trace: (steps, len(TRACE_COLUMNS)) array of :data:`TRACE_COLUMNS`.
        stats: the planner's per-lap counters (``Planner.stats()``).
        timings: per component, the planner's compute time of every step of this lap (us):
            ``planner_total`` and the planner's own sections ("perception", "planning").
        snapshots: the planner's ``snapshot()`` after every step, when asked for (figures
            of the plans it really made), else empty.
        metrics: the planner's per-lap float metrics, for planners with an optional
            ``metrics() -> dict[str, float]`` (e.g. the localisation error), else empty.
    """

    lap: int
    start_s: float
    status: LapStatus
    lap_time: float
    progress: float
    trace: np.ndarray
    stats: dict[str, int] = field(default_factory=dict)
    timings: dict[str, np.ndarray] = field(default_factory=dict)
    snapshots: list[object] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Planner steps taken."""
        return int(self.trace.shape[0])

    @property
    def mean_speed(self) -> float:
        """Mean speed over the lap's planner steps (m/s)."""
        return float(self.trace[:, T_V].mean()) if self.steps else 0.0

    @property
    def max_speed(self) -> float:
        """Highest speed at a planner step (m/s)."""
        return float(self.trace[:, T_V].max()) if self.steps else 0.0


def start_positions(seed: int, laps: int, length: float) -> np.ndarray:
    """Arc lengths of the lap starts (m): 0 for lap 0, then uniform on [0, length).

    Drawn from the first child of ``SeedSequence(seed)``, a stream used for nothing else,
    so every planner run with the same seed gets the same starts.
    """
    starts_seq, _ = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(starts_seq)
    draws = rng.uniform(0.0, length, size=max(laps - 1, 0))
    return np.concatenate([[0.0], draws])[:laps]


def noise_generators(seed: int, laps: int) -> list[np.random.Generator]:
    """One scan-noise generator per lap, from the second child of ``SeedSequence(seed)``."""
    _, noise_seq = np.random.SeedSequence(seed).spawn(2)
    return [np.random.default_rng(s) for s in noise_seq.spawn(laps)]


class Simulator:
    """One car on one track: :meth:`reset`, :meth:`step`, and :meth:`run_lap` on top.

    Args:
        track: the centre line (progress, start poses, lap line).
        grid: the occupancy grid (scans, collisions).
        config: the resolved run configuration.
        timers: the simulator's own component timers: "physics" (the dynamics substeps,
            collision checks, lap line and progress of a step: one compiled call), "scan"
            and "sim_step" (the whole step); :data:`NULL_TIMERS` (default) records nothing.
    """

    def __init__(
        self,
        track: Track,
        grid: OccupancyGrid,
        config: RunConfig,
        timers: Timers = NULL_TIMERS,
    ) -> None:
        self.track = track
        self.grid = grid
        self.config = config
        self.timers = timers
        sim = config.simulator
        self.vehicle = Vehicle(config.vehicle, sim.dt, sim.integrator)
        self.scanner = ScanSimulator(grid, config.lidar)
        self.collision = CollisionChecker(
            grid, config.vehicle.length, config.vehicle.width, sim.edge_points
        )
        self.tracker = ProgressTracker(track)
        self.max_steps = int(np.ceil(sim.time_limit / (sim.dt * sim.substeps) - 1e-9))
        self.line_half_length = float(track.widths.max()) + START_LINE_MARGIN
        self._min_cover = sim.min_lap_fraction * track.length
        self._dt = float(sim.dt)
        self._rng: np.random.Generator | None = None
        self._running = False
        # The compiled step's arguments: live arrays of the car, the tracker and the lap.
        points, arc, ds, half, length = self.tracker.arrays
        state, steer_buf, buf_head, params, method = self.vehicle.kernel_arrays
        constants = PeriodArrays.build(
            dt=self._dt, substeps=sim.substeps, integrator=method,
            resolution=grid.resolution, origin=grid.origin, min_cover=self._min_cover,
            tracker_ds=ds, tracker_half=half, length=length,
            lost_distance=TRACKER_LOST_DISTANCE,
        )  # fmt: skip
        self._line = np.zeros(len(physics.LINE_FIELDS))
        self._line[L_HALF] = self.line_half_length
        self._lap = np.zeros(len(physics.LAP_FIELDS))
        self._counters = np.zeros(len(physics.COUNTER_FIELDS), dtype=np.int64)
        self._period_args = (
            state, steer_buf, buf_head, params, self.collision.points, grid.occupied,
            points, arc, self.tracker.index_array, constants.config, constants.int_config,
            self._line, self._lap, self._counters,
        )  # fmt: skip

    # ------------------------------------------------------------------ environment API
    def reset(self, start_s: float, rng: np.random.Generator | None = None) -> ScanObservation:
        """Place the car at rest on the centre line at arc length ``start_s`` (m).

        Args:
            start_s: arc length of the start pose; the lap line runs through it.
            rng: the lap's scan-noise generator; ``None`` gives noise-free scans. Every
                scan draws ``rng.normal(0, noise_std, num_beams)`` from it, nothing else.

        Returns:
            The first observation.
        """
        pose = self.track.pose_at(start_s)
        line = self._line
        line[L_OX], line[L_OY] = pose[0], pose[1]
        line[L_DX], line[L_DY] = np.cos(pose[2]), np.sin(pose[2])
        self.vehicle.reset(pose)
        self.tracker.reset(start_s)
        self._rng = rng
        self._k = 0  # planner steps taken
        # t = n_dyn * dt (dynamics steps taken) without accumulated rounding
        self._counters[:] = 0
        self._lap[A_COVERED], self._lap[A_S], self._lap[A_LAP_TIME] = 0.0, start_s, np.nan
        self._running = True
        self._scan = self.scanner.scan_at(float(pose[0]), float(pose[1]), float(pose[2]), rng)
        return self._observation(Action(0.0, 0.0))

    def step(self, action: Action) -> Step:
        """Hold ``action`` for one planner period (module docstring); return the :class:`Step`."""
        if not self._running:
            raise RuntimeError("step() after the lap ended: call reset() first")
        timers = self.timers
        t_step = timers.start()
        self._k += 1
        t0 = timers.start()
        code = planner_period(float(action.steer), float(action.speed), *self._period_args)
        state = self.vehicle.state
        if code != CRASH and self._counters[N_PENDING]:  # the car left the tracker's window
            s_now = self.tracker.relocate(float(state[S_X]), float(state[S_Y]))
            advance_covered(self._lap, s_now, self.track.length)
        timers.stop("physics", t0)
        t = self.t
        status: StepStatus = "running"
        lap_time = float("nan")
        if code == CRASH:
            status, lap_time = "crash", float(self._lap[A_LAP_TIME])
        elif code == COMPLETE:
            status, lap_time = "complete", float(self._lap[A_LAP_TIME])
        elif self._k >= self.max_steps:
            status, lap_time = "timeout", t
        obs = None
        if status == "running":
            t0 = timers.start()
            self._scan = self.scanner.scan_at(state[S_X], state[S_Y], state[S_YAW], self._rng)
            timers.stop("scan", t0)
            obs = self._observation(action)
        else:
            self._running = False
        timers.stop("sim_step", t_step)
        return Step(obs, status, StepInfo(t, state.copy(), self.s, self.covered, lap_time))

    @property
    def t(self) -> float:
        """Simulated time since the reset (s)."""
        return int(self._counters[N_DYN]) * self._dt

    @property
    def pose(self) -> np.ndarray:
        """(3,) true pose of the car: x, y (m), yaw (rad)."""
        return self.vehicle.pose

    @property
    def state(self) -> np.ndarray:
        """(7,) live read-only view of the vehicle state."""
        return self.vehicle.state

    @property
    def s(self) -> float:
        """Arc length of the car's projection on the centre line at the last step (m)."""
        return float(self._lap[A_S])

    @property
    def covered(self) -> float:
        """Centre-line distance covered since the reset, signed (m)."""
        return float(self._lap[A_COVERED])

    def _observation(self, last: Action) -> ScanObservation:
        state = self.vehicle.state
        scan = self._scan
        scan.flags.writeable = False
        return ScanObservation(
            scan=scan,
            speed=float(state[S_V]),
            yaw_rate=float(state[S_YAW_RATE]),
            steer_cmd=float(last.steer),
            speed_cmd=float(last.speed),
        )

    # ------------------------------------------------------------------ one lap
    def run_lap(
        self,
        planner: Planner,
        start_s: float,
        lap: int = 0,
        rng: np.random.Generator | None = None,
        on_step: Callable[[float], None] | None = None,
        timers: Timers = NULL_TIMERS,
        snapshots: bool = False,
    ) -> LapLog:
        """Drive one lap of ``planner`` from the centre-line pose at ``start_s``.

        Args:
            planner: the planner; one that declares ``needs_map`` gets the pose too.
            start_s: arc length of the start pose (m).
            lap: lap index (only recorded).
            rng: scan-noise generator; ``None`` gives noise-free scans.
            on_step: called with the simulated time after every planner step (progress bars).
            timers: where the planner's step time goes ("planner_total"); pass the timers
                the planner was built with so that :attr:`LapLog.timings` holds its sections.
            snapshots: record ``planner.snapshot()`` after every step (planners that have
                one: an immutable record of the plan just made).
        """
        needs_map = bool(getattr(type(planner), "needs_map", False))
        mark = timers.mark() if timers.enabled else {}
        obs = self.reset(start_s, rng)
        planner.reset()
        trace = np.empty((self.max_steps, len(TRACE_COLUMNS)))
        snapshot = getattr(planner, "snapshot", None) if snapshots else None
        kept: list[object] = []
        k = 0
        state = self.vehicle.state
        while True:
            seen = self._with_pose(obs) if needs_map else obs
            t0 = timers.start()
            action = planner.plan(seen)
            timers.stop("planner_total", t0)
            if snapshot is not None:
                kept.append(snapshot())
            x = state.tolist()
            trace[k] = (
                self.t, x[S_X], x[S_Y], x[S_YAW], x[S_V], x[S_DELTA],
                float(action.steer), float(action.speed), self.s, x[S_YAW_RATE], x[S_BETA],
            )  # fmt: skip
            k += 1
            step = self.step(action)
            if on_step is not None:
                on_step(step.info.t)
            if step.status != "running":
                break
            obs = step.obs
        status: LapStatus = step.status  # type: ignore[assignment]
        metrics = getattr(planner, "metrics", None)
        progress = self.track.length if status == "complete" else max(self.covered, 0.0)
        return LapLog(
            lap=lap,
            start_s=float(start_s),
            status=status,
            lap_time=float(step.info.lap_time),
            progress=float(progress),
            trace=trace[:k].copy(),
            stats=dict(planner.stats()),
            metrics=dict(metrics()) if callable(metrics) else {},
            timings=timers.since(mark) if timers.enabled else {},
            snapshots=kept,
        )

    def _with_pose(self, obs: ScanObservation) -> MapObservation:
        return MapObservation(
            scan=obs.scan,
            speed=obs.speed,
            yaw_rate=obs.yaw_rate,
            steer_cmd=obs.steer_cmd,
            speed_cmd=obs.speed_cmd,
            pose=self.vehicle.state.take(POSE_INDEX),
        )
