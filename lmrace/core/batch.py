"""Many independent cars on one track, stepped together: :class:`BatchSimulator`.

For sweeps and training: N cars share the track, the occupancy grid and its clearance
field, and nothing else; each has its own start, noise stream, state, steering buffer,
progress and lap. One :meth:`BatchSimulator.step` advances every running car by one planner
period and casts its scan in one compiled call (:func:`batch_step`: per car
:func:`lmrace.core.physics.planner_period`, then :func:`lmrace.core.lidar.draw_normals` from
its generator and :func:`lmrace.core.lidar.noisy_scan_into`) instead of two calls per car.

Per car the numbers are those of a :class:`lmrace.core.simulator.Simulator` given the same
start, generator and actions, bit for bit: the kernels are the same functions, and each
car's generator is drawn from exactly as the single car's (``num_beams`` standard normals
per scan, nothing else).

A car whose lap ended (complete, crash, timeout) is frozen: later steps skip it until it is
reset, and its row of a step's scans is NaN. Cars can be reset one by one
(``reset(starts, rngs, cars=...)``), as a vectorised environment needs.

With ``workers`` > 1 the step's loop over the cars is a ``prange`` on numba's threads, each
car with its own scratch arrays and its own generator, so nothing of a step but its Python
bookkeeping is serial. The generators live in a ``numba.typed.List``, passed on its own:
numba unboxes a ``Generator`` argument at ~7 us a call and a typed list inside a tuple at
~30 us, where the list alone costs ~1 us (its first use in a process compiles it, ~0.7 s).
Measured on 2 cores (``benchmarks/bench_simulator.py``), these did not pay: Python threads
each taking a block of cars (they hand the GIL back and forth at every call), NumPy's draws
split over two Python threads (the dispatch costs as much as a draw), NumPy's draws in the
calling thread while the parallel cast runs on a thread of its own (three busy threads on
two cores), and NumPy's draws made ahead in blocks on Python threads (a step that
filled the blocks took as long as with serial draws). Threads change the speed only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numba.typed import List as TypedList

from lmrace.core import physics
from lmrace.core.collision import body_points
from lmrace.core.config import RunConfig
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import WORK_ROWS, ScanSimulator, draw_normals, noisy_scan_into
from lmrace.core.physics import (
    A_COVERED,
    A_LAP_TIME,
    A_S,
    C_DT,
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
from lmrace.core.planners.base import ScanObservation
from lmrace.core.simulator import START_LINE_MARGIN
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.core.track import TRACKER_LOST_DISTANCE, ProgressTracker, Track
from lmrace.core.vehicle import (
    S_V,
    S_X,
    S_Y,
    S_YAW,
    S_YAW_RATE,
    STATE_SIZE,
    integrator_code,
    params_array,
)

STATUS_NAMES = ("running", "complete", "crash", "timeout", "idle")
"""The values of :attr:`BatchStep.status`: those of ``Simulator.step``, and "idle" for a car
never reset."""
_RUNNING, _COMPLETE, _CRASH, _TIMEOUT, _IDLE = range(len(STATUS_NAMES))
_NO_NOISE = np.random.default_rng(0)
"""The generator slot of a noise-free car (never drawn from: its ``noisy`` flag is off)."""


@njit(cache=True, nogil=True)
def _period_car(
    i: int,
    actions: np.ndarray,
    status: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    last: np.ndarray,
    times: np.ndarray,
    lost: np.ndarray,
    cars: tuple,
    shared: tuple,
) -> None:
    """Car ``i``'s planner period in :func:`batch_step`."""
    states, steer_bufs, buf_heads, tracker_indices, lines, laps, counters = cars
    vehicle_params, body, occupied, tracker_points, tracker_arc, config, int_config = shared
    lost[i] = False
    if status[i] == _RUNNING:
        steps[i] += 1
        code = planner_period(
            actions[i, 0], actions[i, 1], states[i], steer_bufs[i], buf_heads[i],
            vehicle_params, body, occupied, tracker_points, tracker_arc, tracker_indices[i],
            config, int_config, lines[i], laps[i], counters[i],
        )  # fmt: skip
        last[i, 0] = actions[i, 0]
        last[i, 1] = actions[i, 1]
        lost[i] = code != CRASH and counters[i, N_PENDING] == 1
        if code == CRASH:
            status[i] = _CRASH
        elif code == COMPLETE:
            status[i] = _COMPLETE
        elif steps[i] >= max_steps:
            status[i] = _TIMEOUT
            laps[i, A_LAP_TIME] = counters[i, N_DYN] * config[C_DT]
    times[i] = counters[i, N_DYN] * config[C_DT]


@njit(cache=True, nogil=True)
def _scan_car(
    i: int,
    scanning: bool,
    states: np.ndarray,
    scanner: tuple,
    rngs: TypedList,
    noise: tuple,
    out: np.ndarray,
    works: np.ndarray,
    actives: np.ndarray,
) -> None:
    """Car ``i``'s scan into ``out[i]`` when ``scanning`` (else a NaN row), with its
    generator's next normals when it is noisy."""
    if not scanning:
        out[i, :] = np.nan
        return
    cos_beams, sin_beams, field, resolution, origin_x, origin_y, max_range, noise_std = scanner
    noisy, normals = noise
    row = np.empty(0)
    if noisy[i]:
        row = normals[i]
        draw_normals(rngs[np.int64(i)], row)  # a prange index is unsigned
    noisy_scan_into(
        states[i, S_X], states[i, S_Y], states[i, S_YAW], cos_beams, sin_beams, field,
        resolution, origin_x, origin_y, max_range, row, noise_std, out[i], works[i],
        actives[i],
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _step_car(
    i: int,
    actions: np.ndarray,
    status: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    last: np.ndarray,
    times: np.ndarray,
    lost: np.ndarray,
    cars: tuple,
    shared: tuple,
    scanner: tuple,
    rngs: TypedList,
    noise: tuple,
    out: np.ndarray,
    works: np.ndarray,
    actives: np.ndarray,
) -> None:
    """Car ``i`` of :func:`batch_step`: its period, then its scan if it still runs."""
    _period_car(i, actions, status, steps, max_steps, last, times, lost, cars, shared)
    _scan_car(i, status[i] == _RUNNING, cars[0], scanner, rngs, noise, out, works, actives)


@njit(cache=True, nogil=True)
def batch_step(
    actions: np.ndarray,
    status: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    last: np.ndarray,
    times: np.ndarray,
    lost: np.ndarray,
    cars: tuple,
    shared: tuple,
    scanner: tuple,
    rngs: TypedList,
    noise: tuple,
    out: np.ndarray,
    works: np.ndarray,
    actives: np.ndarray,
) -> None:
    """One planner period and scan of every running car, as
    :meth:`lmrace.core.simulator.Simulator.step` does them for one.

    Args:
        actions: (N, 2) steer (rad), speed (m/s) per car.
        status: (N,) int64 status codes (:data:`STATUS_NAMES`); running cars are stepped
            and get their new status.
        steps: (N,) int64 planner steps since each car's reset; ``max_steps``: the step
            that ends a running lap as a timeout.
        last: (N, 2) the commands of the previous step, set to ``actions`` for stepped cars.
        times: (N,) receives t = n_dyn * dt of every car (s).
        lost: (N,) bool, receives which stepped cars left their tracker's window (their
            progress is left to the caller, as ``Simulator.step`` does).
        cars: per car, row i as ``planner_period`` takes them, updated in place: (states,
            steer_bufs, buf_heads, tracker_indices, lines, laps, counters).
        shared: shared by all cars: (vehicle_params, body_points, occupied, tracker_points,
            tracker_arc, config, int_config).
        scanner: the scanner's constants (:attr:`lmrace.core.lidar.ScanSimulator.kernel_args`).
        rngs: a typed list of the N cars' generators (``numba.typed.List``: inside a
            tuple it would cost ~30 us a call to unbox).
        noise: (noisy, (N,) bool: the cars whose scans draw from theirs; normals, (N, B)
            scratch for the draws).
        out: (N, B) receives the scans of the cars still running, NaN rows for the others.
        works, actives: per car scratch of :func:`lmrace.core.lidar.noisy_scan_into`.
    """
    for i in range(actions.shape[0]):
        _step_car(
            i, actions, status, steps, max_steps, last, times, lost, cars, shared, scanner,
            rngs, noise, out, works, actives,
        )  # fmt: skip


@njit(cache=True, nogil=True, parallel=True)
def batch_step_parallel(
    actions: np.ndarray,
    status: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    last: np.ndarray,
    times: np.ndarray,
    lost: np.ndarray,
    cars: tuple,
    shared: tuple,
    scanner: tuple,
    rngs: TypedList,
    noise: tuple,
    out: np.ndarray,
    works: np.ndarray,
    actives: np.ndarray,
) -> None:
    """:func:`batch_step` with the cars spread over numba's threads
    (``numba.set_num_threads``). A function of its own, not ``batch_step`` jitted a second
    time with ``parallel=True``: numba's cache keys ignore the target options, so both
    would load one cached version (numba issue 6845)."""
    for i in prange(actions.shape[0]):
        _step_car(
            i, actions, status, steps, max_steps, last, times, lost, cars, shared, scanner,
            rngs, noise, out, works, actives,
        )  # fmt: skip


@njit(cache=True, nogil=True)
def batch_scan(
    scanning: np.ndarray,
    states: np.ndarray,
    scanner: tuple,
    rngs: TypedList,
    noise: tuple,
    out: np.ndarray,
    works: np.ndarray,
    actives: np.ndarray,
) -> None:
    """The scans of the cars with ``scanning[i]`` into ``out[i]``, NaN rows for the others
    (arguments as :func:`batch_step`): the first scans after a reset."""
    for i in range(states.shape[0]):
        _scan_car(i, scanning[i], states, scanner, rngs, noise, out, works, actives)


@dataclass(frozen=True)
class BatchObservation:
    """What the N cars' planners see (row i: car i), as :class:`ScanObservation` fields.

    Attributes:
        scan: (N, num_beams) ranges (m), read-only; NaN rows for cars that did not scan.
        speed, yaw_rate: (N,) odometry (m/s, rad/s).
        steer_cmd, speed_cmd: (N,) the commands of the previous step (rad, m/s).
    """

    scan: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    steer_cmd: np.ndarray
    speed_cmd: np.ndarray

    def car(self, i: int) -> ScanObservation:
        """Car ``i``'s observation, as a single-car planner takes it."""
        return ScanObservation(
            scan=self.scan[i],
            speed=float(self.speed[i]),
            yaw_rate=float(self.yaw_rate[i]),
            steer_cmd=float(self.steer_cmd[i]),
            speed_cmd=float(self.speed_cmd[i]),
        )


@dataclass(frozen=True)
class BatchStep:
    """The result of :meth:`BatchSimulator.step` (row i: car i).

    Attributes:
        obs: the new observations (NaN scan rows for cars that are not running).
        status: (N,) str, :data:`STATUS_NAMES`; a frozen car keeps the status its lap ended
            with.
        t: (N,) simulated time since each car's reset (s).
        state: (N, 7) copies of the vehicle states (:data:`lmrace.core.vehicle.STATE_FIELDS`).
        s: (N,) arc length of each car's projection on the centre line (m).
        covered: (N,) centre-line distance covered since the reset, signed (m).
        lap_time: (N,) finish time of a complete lap, end time of another ended lap (s);
            NaN while running.
    """

    obs: BatchObservation
    status: np.ndarray
    t: np.ndarray
    state: np.ndarray
    s: np.ndarray
    covered: np.ndarray
    lap_time: np.ndarray

    @property
    def pose(self) -> np.ndarray:
        """(N, 3) x, y, yaw of the cars."""
        return self.state[:, [S_X, S_Y, S_YAW]]


class BatchSimulator:
    """``n`` independent cars on one track (see the module docstring).

    Args:
        track, grid, config: as :class:`lmrace.core.simulator.Simulator`, shared by the cars.
        n: number of cars (>= 1).
        timers: "sim_step" per batch step (all cars together).
        workers: numba threads the cars are spread over (1: all in the calling thread;
            at most ``numba.config.NUMBA_NUM_THREADS``, the machine's cores).
    """

    def __init__(
        self,
        track: Track,
        grid: OccupancyGrid,
        config: RunConfig,
        n: int,
        timers: Timers = NULL_TIMERS,
        workers: int = 1,
    ) -> None:
        if n < 1:
            raise ValueError(f"a batch needs at least one car, got {n}")
        if workers < 1:
            raise ValueError(f"a batch needs at least one worker, got {workers}")
        self.track, self.grid, self.config, self.n, self.timers = track, grid, config, n, timers
        sim, veh = config.simulator, config.vehicle
        self.scanner = ScanSimulator(grid, config.lidar)
        self._tracker_indices = np.zeros((n, 1), dtype=np.int64)
        self.trackers = [ProgressTracker(track, index=row) for row in self._tracker_indices]
        self.max_steps = int(np.ceil(sim.time_limit / (sim.dt * sim.substeps) - 1e-9))
        self._dt = float(sim.dt)
        beams = config.lidar.num_beams
        self._states = np.zeros((n, STATE_SIZE))
        self._bufs = np.zeros((n, veh.steer_delay_steps))
        self._heads = np.zeros((n, 1), dtype=np.int64)
        self._lines = np.zeros((n, len(physics.LINE_FIELDS)))
        self._lines[:, L_HALF] = float(track.widths.max()) + START_LINE_MARGIN
        self._laps = np.zeros((n, len(physics.LAP_FIELDS)))
        self._counters = np.zeros((n, len(physics.COUNTER_FIELDS)), dtype=np.int64)
        self._lost = np.zeros(n, dtype=bool)
        self._status_names = np.array(STATUS_NAMES)
        self._status = np.full(n, _IDLE, dtype=np.int64)
        self._k = np.zeros(n, dtype=np.int64)
        self._last = np.zeros((n, 2))  # the commands of the previous step
        # Each car's generator (a placeholder, never drawn from, for a noise-free car),
        # typed for the compiled loop.
        self._rngs = TypedList([_NO_NOISE] * n)
        self._generators: list[np.random.Generator | None] = [None] * n  # as given
        self._noisy = np.zeros(n, dtype=bool)
        self._noise = (self._noisy, np.empty((n, beams)))
        self.workers = min(workers, numba.config.NUMBA_NUM_THREADS)
        self._works = np.empty((n, WORK_ROWS, beams))
        self._actives = np.empty((n, beams), dtype=np.uint64)
        points, arc, ds, half, length = self.trackers[0].arrays
        constants = PeriodArrays.build(
            dt=self._dt, substeps=sim.substeps, integrator=integrator_code(sim.integrator),
            resolution=grid.resolution, origin=grid.origin,
            min_cover=sim.min_lap_fraction * track.length, tracker_ds=ds, tracker_half=half,
            length=length, lost_distance=TRACKER_LOST_DISTANCE,
        )  # fmt: skip
        body = body_points(veh.length, veh.width, sim.edge_points)
        self._cars = (
            self._states, self._bufs, self._heads, self._tracker_indices, self._lines,
            self._laps, self._counters,
        )  # fmt: skip
        self._shared = (
            params_array(veh), body, grid.occupied, points, arc, constants.config,
            constants.int_config,
        )  # fmt: skip
        self._scan_constants = self.scanner.kernel_args

    # ------------------------------------------------------------------ environment API
    def reset(
        self,
        starts: Sequence[float] | np.ndarray,
        rngs: Sequence[np.random.Generator | None],
        cars: Sequence[int] | np.ndarray | None = None,
    ) -> BatchObservation:
        """Place cars at rest on the centre line, each at its start arc length (m).

        Args:
            starts: one start arc length per car reset (m).
            rngs: one scan-noise generator (or None: noise-free) per car reset; no two cars
                may hold the same one (ValueError).
            cars: the cars to reset (default all, in order); the others go on.

        Returns:
            The observations of all cars: fresh scans of the reset cars, NaN rows for the
            others (their last scans were returned by the step that took them).
        """
        cars = np.arange(self.n) if cars is None else np.asarray(cars, dtype=np.int64)
        if not len(starts) == len(rngs) == len(cars):
            raise ValueError("reset needs one start and one generator per car")
        resetting = set(cars.tolist())
        owners = {id(g): i for i, g in enumerate(self._generators) if i not in resetting}
        for i, rng in zip(cars, rngs, strict=True):
            if rng is not None and owners.setdefault(id(rng), int(i)) != i:
                raise ValueError(
                    f"cars {owners[id(rng)]} and {i} share a generator: give each car its own "
                    "(the parallel step would draw from it on two threads at once)"
                )
        scanning = np.zeros(self.n, dtype=bool)
        for i, start_s, rng in zip(cars, starts, rngs, strict=True):
            pose = self.track.pose_at(start_s)
            self._lines[i, L_OX], self._lines[i, L_OY] = pose[0], pose[1]
            self._lines[i, L_DX], self._lines[i, L_DY] = np.cos(pose[2]), np.sin(pose[2])
            self._states[i] = 0.0
            self._states[i, S_X], self._states[i, S_Y], self._states[i, S_YAW] = pose
            self._bufs[i] = 0.0
            self._heads[i] = 0
            self.trackers[i].reset(start_s)
            self._counters[i] = 0
            self._laps[i] = (0.0, start_s, np.nan)
            self._status[i] = _RUNNING
            self._k[i] = 0
            self._last[i] = 0.0
            self._rngs[i] = _NO_NOISE if rng is None else rng
            self._generators[i] = rng
            self._noisy[i] = rng is not None
            scanning[i] = True
        scans = np.empty((self.n, self.scanner.num_beams))
        batch_scan(scanning, self._states, self._scan_constants, self._rngs, self._noise,
                   scans, self._works, self._actives)  # fmt: skip
        scans.setflags(write=False)
        return self._observation(scans)

    def step(self, actions: np.ndarray) -> BatchStep:
        """Hold ``actions[i]`` (steer rad, speed m/s) for one planner period on every running
        car ``i``; the rows of frozen cars are ignored."""
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        if actions.shape != (self.n, 2):
            raise ValueError(f"actions must have shape ({self.n}, 2), got {actions.shape}")
        t_step = self.timers.start()
        times = np.empty(self.n)
        scans = np.empty((self.n, self.scanner.num_beams))
        kernel = batch_step
        if self.workers > 1:
            numba.set_num_threads(self.workers)
            kernel = batch_step_parallel
        kernel(
            actions, self._status, self._k, self.max_steps, self._last, times, self._lost,
            self._cars, self._shared, self._scan_constants, self._rngs, self._noise, scans,
            self._works, self._actives,
        )  # fmt: skip
        for i in np.flatnonzero(self._lost):  # cars that left their tracker's window
            state = self._states[i]
            s_now = self.trackers[i].relocate(float(state[S_X]), float(state[S_Y]))
            advance_covered(self._laps[i], s_now, self.track.length)
        scans.setflags(write=False)
        self.timers.stop("sim_step", t_step)
        return BatchStep(
            obs=self._observation(scans),
            status=self._status_names[self._status],
            t=times,
            state=self._states.copy(),
            s=self._laps[:, A_S].copy(),
            covered=self._laps[:, A_COVERED].copy(),
            lap_time=self._laps[:, A_LAP_TIME].copy(),
        )

    @property
    def running(self) -> np.ndarray:
        """(N,) bool: the cars whose lap is still running."""
        return self._status == _RUNNING

    def _observation(self, scans: np.ndarray) -> BatchObservation:
        return BatchObservation(
            scan=scans,
            speed=self._states[:, S_V].copy(),
            yaw_rate=self._states[:, S_YAW_RATE].copy(),
            steer_cmd=self._last[:, 0].copy(),
            speed_cmd=self._last[:, 1].copy(),
        )
