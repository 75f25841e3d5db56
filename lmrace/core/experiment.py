"""Running one experiment: a planner racing some laps on one track.

* :func:`run_race` races one planner for some laps on one track and returns a
  :class:`~lmrace.core.results.RaceResult` (lap 0 from the track's start pose, later laps
  from random arc lengths shared by every planner with the same seed).
* :func:`race_into` does the same into a run folder, lap by lap, interruptibly and
  resumably (:mod:`lmrace.core.runs`).

Grids of runs (sweeps, the paper's evaluation) are :mod:`lmrace.core.sweep`.

The planner's compute time is always measured (its ``perception``/``planning`` sections
and the whole ``plan`` call); the simulator's own components only when ``sim_timers``
records (``lmrace profile``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lmrace.core.config import ConfigError, RunConfig, load_run_config
from lmrace.core.planners.base import PlannerSpec, build_planner
from lmrace.core.results import RaceResult, lap_row
from lmrace.core.runs import (
    FolderMode,
    LapFigure,
    RunWriter,
    prepare_folder,
    run_fingerprint,
    source_version,
)
from lmrace.core.simulator import LapLog, Simulator, noise_generators, start_positions
from lmrace.core.timing import NULL_TIMERS, PROFILE_WARMUP, Timers
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit


def resolve_config(
    spec: PlannerSpec,
    config_file: Path | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
) -> RunConfig:
    """The run configuration of ``spec``: defaults, file, overrides, then ``seed`` if given."""
    extra = list(overrides)
    if seed is not None:
        extra.append(f"simulator.seed={int(seed)}")
    return load_run_config(spec.config_cls, config_file, extra, planner_name=spec.name)


def shared_config(
    spec: PlannerSpec,
    config_file: Path | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
) -> tuple[RunConfig, list[str]]:
    """A second planner's configuration for a side-by-side run: the same file and vehicle,
    simulator and lidar overrides, and of the planner overrides those its own parameters
    accept (``mu``, ...).

    Returns:
        (configuration, the planner overrides it ignores).
    """
    kept, ignored = [], []
    for text in overrides:
        try:
            resolve_config(spec, None, [text])
        except ConfigError:
            if not text.strip().startswith("planner."):
                raise
            ignored.append(text)
            continue
        kept.append(text)
    return resolve_config(spec, config_file, kept, seed), ignored


def run_race(
    circuit: Circuit,
    spec: PlannerSpec,
    config: RunConfig,
    laps: int,
    timers: Timers | None = None,
    sim_timers: Timers = NULL_TIMERS,
    on_step: Callable[[int, float], None] | None = None,
    on_lap: Callable[[LapLog], None] | None = None,
    snapshots: bool = False,
    first_lap: int = 0,
    warmup: int = 0,
) -> RaceResult:
    """Race ``laps`` laps of the planner ``spec`` on ``circuit``.

    Args:
        circuit: the track and its occupancy grid.
        spec: the planner to build (a map-based planner receives the track and grid).
        config: the resolved configuration; ``config.simulator.seed`` seeds the run.
        laps: number of laps; lap 0 starts at the track's start pose, later ones at random.
        timers: the planner's timers (default: a fresh, recording one).
        sim_timers: the simulator's component timers (``lmrace profile``).
        on_step: called with (lap index, simulated time) after every planner step.
        on_lap: called with each finished lap's log, in order (to write lap by lap).
        snapshots: keep the planner's ``snapshot()`` of every step of lap 0 (figures).
        first_lap: race only laps ``first_lap`` to ``laps - 1`` (a resumed run): their
            starts and noise are those of a whole run, and the planner is reset before
            every lap, so they are the laps a whole run would race.
        warmup: laps raced first with a planner of their own, untimed and discarded
            (``lmrace profile``): every code path has run once in this process (imports,
            compiled kernels loaded from numba's cache, first-call set-up), so the timed
            laps measure the planner in steady state, not a cold process's first calls.
    """
    if laps < 1 or not 0 <= first_lap <= laps or warmup < 0:
        raise ValueError("laps must be >= 1, first_lap in [0, laps] and warmup >= 0")
    if warmup:
        run_race(circuit, spec, config, warmup, timers=Timers(), on_step=on_step)
    timers = Timers() if timers is None else timers
    seed = config.simulator.seed
    starts = start_positions(seed, laps, circuit.track.length)
    check_starts(circuit, config, starts)
    sim = Simulator(circuit.track, circuit.grid, config, sim_timers)
    planner = build_planner(
        spec, config, track=circuit.track, grid=circuit.grid, timers=timers
    )
    rngs = noise_generators(seed, laps)
    logs = []
    for lap, (s0, rng) in enumerate(zip(starts, rngs, strict=True)):
        if lap < first_lap:
            continue
        callback = None if on_step is None else (lambda t, lap=lap: on_step(lap, t))
        log = sim.run_lap(
            planner,
            float(s0),
            lap=lap,
            rng=rng,
            on_step=callback,
            timers=timers,
            snapshots=snapshots and lap == 0,
        )
        logs.append(log)
        if on_lap is not None:
            on_lap(log)
    return RaceResult(spec.name, circuit.name, config, starts, logs)


class RaceInterrupted(KeyboardInterrupt):
    """A race stopped by an interrupt after its folder was closed as ``interrupted``.

    Attributes:
        folder: the run folder.
        laps_done: the finished laps it holds.
    """

    def __init__(self, folder: Path, laps_done: int) -> None:
        super().__init__(f"kept {laps_done} finished lap(s) in {folder}")
        self.folder = folder
        self.laps_done = laps_done


class StartInWallError(LmraceError):
    """A lap would start with the car's body in a wall or off the map."""


def check_starts(circuit: Circuit, config: RunConfig, starts: np.ndarray) -> None:
    """Refuse starts whose centre-line pose puts the car's body in a wall.

    Raises:
        StartInWallError: naming the first such lap and its arc length.
    """
    from lmrace.core.collision import CollisionChecker

    v, sim = config.vehicle, config.simulator
    checker = CollisionChecker(circuit.grid, v.length, v.width, sim.edge_points)
    for lap, s0 in enumerate(starts):
        if checker.check(circuit.track.pose_at(float(s0))):
            raise StartInWallError(
                f"{circuit.name}: lap {lap} would start inside a wall (centre line at "
                f"s = {float(s0):.2f} m); the centre line must run through free space"
            )


@dataclass
class RaceOutcome:
    """A race written into a run folder (:func:`race_into`).

    Attributes:
        folder: the run folder.
        result: the laps raced by this call (a resume's kept laps are on disk only).
        kept: laps kept from an earlier identical run.
        rows: every lap's ``laps.csv`` row, kept and new, in lap order.
        interrupted: the race was stopped (Ctrl-C, SIGTERM) and closed as ``interrupted``.
    """

    folder: Path
    result: RaceResult
    kept: int
    rows: list[dict[str, object]]
    interrupted: bool = False

    @property
    def unfinished_laps(self) -> list[tuple[int, str]]:
        """(lap, status) of every lap that did not complete."""
        return [(int(r["lap"]), str(r["status"])) for r in self.rows if r["status"] != "complete"]


def race_into(
    folder: Path,
    circuit: Circuit,
    spec: PlannerSpec,
    config: RunConfig,
    laps: int,
    mode: FolderMode = "new",
    kind: str = "race",
    command: Sequence[str] = (),
    lap_figure: LapFigure | None = None,
    after: Callable[[RaceResult], None] | None = None,
    is_stop: Callable[[BaseException], bool] = lambda exc: isinstance(exc, KeyboardInterrupt),
    extra: dict[str, object] | None = None,
    **race_options: Any,
) -> RaceOutcome:
    """Race into a run folder lap by lap (:mod:`lmrace.core.runs`), interruptibly.

    The folder is prepared (``mode``: new, force, resume) and the starts are checked before
    any lap; every finished lap is on disk before the next begins; ``after`` (final figures)
    runs before the folder is closed as ``complete``. On KeyboardInterrupt the folder is
    closed as ``interrupted`` holding exactly the finished laps, and
    :class:`RaceInterrupted` (a KeyboardInterrupt) says how many. Any other exception closes
    the folder as ``failed`` and propagates, unless ``is_stop`` says it is the caller's stop
    (a signal inside a compiled module's initialisation surfaces as that module's
    ImportError): then it is an interrupt too.

    Args:
        is_stop: whether an exception is the caller's stop (the command line's
            :func:`lmrace.interrupts.caused_by_stop`; default: a KeyboardInterrupt).
        extra: more entries for ``run.yaml`` (how the run was made, e.g. a profile's
            warm-up laps).
        race_options: passed to :func:`run_race` (timers, sim_timers, on_step, snapshots,
            warmup).
    """
    fingerprint = run_fingerprint(spec.name, circuit, config, source_version())
    starts = start_positions(config.simulator.seed, laps, circuit.track.length)
    check_starts(circuit, config, starts)
    kept = prepare_folder(folder, mode, fingerprint, laps)
    writer = RunWriter(
        folder, spec.name, circuit.name, config, starts, fingerprint, kind=kind,
        command=command, kept=kept, lap_figure=lap_figure, version=source_version(),
        extra={"track_yaml": str(circuit.source.yaml_path), **(extra or {})},
    )  # fmt: skip
    period = config.simulator.dt * config.simulator.substeps
    rows: list[dict[str, object]] = [dict(r) for r in kept]

    def on_lap(log: LapLog) -> None:
        row = lap_row(spec.name, circuit.name, config.simulator.seed, period, log)
        writer.add_lap(log, row)
        rows.append(row)
        if user_on_lap is not None:
            user_on_lap(log)

    user_on_lap = race_options.pop("on_lap", None)
    result = RaceResult(spec.name, circuit.name, config, starts, [])
    try:
        writer.start()
        if len(kept) < laps:
            result = run_race(
                circuit, spec, config, laps, first_lap=len(kept), on_lap=on_lap, **race_options
            )
        if after is not None:
            after(result)
    except BaseException as exc:
        if is_stop(exc):
            writer.close("interrupted")
            raise RaceInterrupted(Path(folder), writer.laps_done) from None
        writer.close("failed")
        raise
    writer.close("complete")
    return RaceOutcome(folder, result, len(kept), rows)


def progress_and_speed(log: LapLog, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(distance driven along the centre line since the start (m), speed (m/s)) per step."""
    from lmrace.core.simulator import T_S, T_V

    s = np.unwrap(log.trace[:, T_S], period=length)
    return s - s[0], log.trace[:, T_V]


def profile_into(
    folder: Path,
    circuit: Circuit,
    spec: PlannerSpec,
    config: RunConfig,
    mode: FolderMode = "new",
    command: Sequence[str] = (),
    warmup: int = PROFILE_WARMUP,
    **race_options: Any,
) -> tuple[RaceOutcome, Timers]:
    """One lap with every component timed (``lmrace profile``): the run folder of
    :func:`race_into` (kind ``profile``) plus ``timing.csv``. With ``mode="reuse"`` an
    identical finished profile is kept, timings included. ``warmup`` untimed laps come
    first (:func:`run_race`; 0: the lap of a cold process, start-up included), recorded
    in ``run.yaml`` as ``warmup_laps``.

    Returns:
        (the outcome, the timers of this call: empty when the profile was reused).
    """
    from lmrace.core.results import write_timing

    timers = Timers()
    outcome = race_into(
        folder, circuit, spec, config, 1, mode, kind="profile", command=command,
        timers=timers, sim_timers=timers, warmup=warmup, extra={"warmup_laps": warmup},
        after=lambda result: write_timing(timers.summary(), folder) if result.laps else None,
        **race_options,
    )  # fmt: skip
    return outcome, timers
