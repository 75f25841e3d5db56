"""The local-map extraction study (the paper's Table I and its two extraction figures).

For each track, the reference driver ``centreline-pp`` (pure pursuit on the true centre
line with the true pose) drives at a low constant speed (3 m/s, as the paper) through the
normal :class:`~lmrace.core.simulator.Simulator`. At every planner step an
:class:`ExtractionProbe` wrapped around the driver extracts a local map from the scan
with :func:`lmrace.core.localmap.extract`, timed with ``perf_counter_ns`` into the
``Timers`` section ``"extraction"``, and stores it; then it returns the driver's action,
so the local map never influences the drive.

The extraction only ever sees the scan, in the vehicle frame. The true pose is used only
afterwards, to measure accuracy (vectorised over all steps of a track at once):

* **centre error** of a local centre point: its distance to the true centre line, after
  putting it in world coordinates with the true pose (``|d|`` of
  :meth:`~lmrace.core.track.Track.project`). Per step: the mean over all centre points
  (``centre_err_mean_m``), over the visible points (``centre_err_visible_m``) and over
  the projected points (``centre_err_projected_m``; empty when the part is absent).
* **width error** of a local centre point at lateral offset ``d`` from the true centre
  line at arc length ``s``: the true walls are ``w_right(s) + d`` to its right and
  ``w_left(s) - d`` to its left; the error is the mean of the two absolute differences
  to the local widths [right, left]. Per step: the mean over the visible points, whose
  widths are measured (``width_err_mean_m``), and over the projected points, whose widths
  are nominal (``width_err_projected_m``).

A step whose local map is shorter than :data:`MIN_MAP_LENGTH` (or empty) is flagged
``empty``. Table I (:func:`stats_rows`) summarises the per-step rows of each track; its
error columns are the mean and 95th percentile over the scans of the per-step means.

The outputs under one folder (every file atomic)::

    localmap_steps.csv            one row per planner step (STEP_COLUMNS)
    localmap_stats.csv / .md      Table I (STATS_COLUMNS), .md also with the paper's values
    length_vs_curvature_<map>.png visible + projected length over progress, curvature below
    extraction_<map>.png          the four-panel extraction figure of one scan
    timing.csv                    TIMING_COLUMNS of the extraction: all maps, then per map
    run.yaml                      kind "extract": configuration, seed, starts, figure steps

(written by :func:`lmrace.core.results.write_study`). This module never prints; the CLI
(``lmrace extract``) reports.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from lmrace.core.config import (
    ConfigError,
    RunConfig,
    from_dict,
    load_layers,
    merge,
    run_config_from_dict,
)
from lmrace.core.localmap import LocalMap, LocalMapParams, extract
from lmrace.core.planners.base import Action, MapObservation, Planner, build_planner
from lmrace.core.simulator import LapLog, Simulator, noise_generators, start_positions
from lmrace.core.timing import Timers

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit
    from lmrace.core.track import Track

DRIVER = "centreline-pp"
"""The reference driver of the study (pure pursuit on the true centre line)."""
LOCALMAP_SECTION = "localmap"
"""Section of the configuration holding the :class:`LocalMapParams`."""
MIN_MAP_LENGTH = 2.0
"""A local map shorter than this counts as empty (m): the issue's "longer than 2 m"."""
TIMING_SECTION = "extraction"
"""Timers section of one :func:`~lmrace.core.localmap.extract` call."""
ERROR_PERCENTILE = 95.0
"""Percentile of the per-scan centre errors reported in Table I (%)."""
NS_PER_US = 1e3
"""Nanoseconds per microsecond."""

STEP_COLUMNS = (
    "map",
    "lap",
    "step",
    "t_s",
    "s_m",
    "progress_m",
    "curvature_per_m",
    "visible_m",
    "projected_m",
    "total_m",
    "n_points",
    "centre_err_mean_m",
    "centre_err_visible_m",
    "centre_err_projected_m",
    "width_err_mean_m",
    "width_err_projected_m",
    "empty",
    "reason",
)
"""Columns of ``localmap_steps.csv``: one row per planner step.

``step`` counts the planner steps of a map over all its laps (0, 1, ...); ``t_s`` is the
lap time of the step; ``s_m`` the car's arc length on the true centre line;
``progress_m`` the distance driven along it since the lap's start; ``curvature_per_m``
the signed centre-line curvature at ``s_m`` (1/m, > 0 left); ``n_points`` the number of
local centre points; ``empty`` 1 when ``total_m < MIN_MAP_LENGTH``; ``reason`` the
extraction's note (empty when both walls were seen and paired). Errors are blank where
the part they average over is absent."""

STATS_COLUMNS = (
    "map",
    "n_scans",
    "n_empty",
    "mean_m",
    "std_m",
    "min_m",
    "max_m",
    "visible_mean_m",
    "projected_mean_m",
    "centre_err_mean_m",
    "centre_err_p95_m",
    "centre_err_visible_mean_m",
    "centre_err_visible_p95_m",
    "centre_err_projected_mean_m",
    "centre_err_projected_p95_m",
    "width_err_mean_m",
    "width_err_projected_mean_m",
)
"""Columns of ``localmap_stats.csv`` (Table I plus the accuracy the paper never measured).

Lengths are over all scans of the map (``total_m``; ``std_m`` is the population standard
deviation). Error columns are the mean and the :data:`ERROR_PERCENTILE` percentile over
the scans of the per-step means, ignoring scans where the part is absent."""



class ExtractionError(ConfigError):
    """An invalid request to the extraction study (e.g. bad speed or laps)."""


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class StudyConfig:
    """Everything one extraction study uses.

    Attributes:
        run: the run configuration; ``run.planner`` holds the driver's parameters and
            ``run.simulator.seed`` the seed of the starts and the scan noise.
        localmap: the extraction's thresholds.
        laps: laps per map (lap 0 starts at the track's start, later ones at random).
        driver: registry name of the reference driver.
    """

    run: RunConfig
    localmap: LocalMapParams
    laps: int = 1
    driver: str = DRIVER

    @property
    def seed(self) -> int:
        """The run seed."""
        return self.run.simulator.seed

    @property
    def speed(self) -> float:
        """The driver's constant speed (m/s)."""
        return float(getattr(self.run.planner, "speed", float("nan")))

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of every value."""
        return {
            "driver": self.driver,
            "laps": self.laps,
            "seed": self.seed,
            "config": self.run.to_dict(),
            LOCALMAP_SECTION: dataclasses.asdict(self.localmap),
        }


def resolve_study_config(
    config_file: Path | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
    speed: float | None = None,
    laps: int = 1,
    driver: str = DRIVER,
) -> StudyConfig:
    """Resolve the study's configuration: defaults, then the file, then the overrides.

    Args:
        config_file: optional YAML with any of the sections ``vehicle``, ``simulator``,
            ``lidar``, ``planner`` (the driver) and ``localmap``.
        overrides: ``section.key=value`` strings (``localmap.w_max=2.2``,
            ``planner.lookahead_const=1.2``), applied in order after the file.
        seed: run seed; replaces ``simulator.seed`` when given.
        speed: the driver's constant speed (m/s); replaces ``planner.speed`` when given.
        laps: laps per map (>= 1).
        driver: registry name of the reference driver.

    Raises:
        ConfigError: unknown section or key, wrong type, invalid value, speed <= 0,
            laps < 1, or ``localmap.max_range`` above ``lidar.max_range`` (no-return
            beams would then be taken for walls).
    """
    from lmrace.core.planners.registry import planner_spec

    if laps < 1:
        raise ExtractionError(f"laps must be >= 1, got {laps}")
    spec = planner_spec(driver)
    layers = load_layers(config_file, overrides, driver, extra_sections=(LOCALMAP_SECTION,))
    run = run_config_from_dict(spec.config_cls, layers)
    localmap = from_dict(LocalMapParams, layers[LOCALMAP_SECTION], LOCALMAP_SECTION)
    if speed is not None:
        run = merge(run, {"planner": {"speed": float(speed)}})
    if seed is not None:
        run = merge(run, {"simulator": {"seed": int(seed)}})
    config = StudyConfig(run=run, localmap=localmap, laps=int(laps), driver=driver)
    if not config.speed > 0.0:
        raise ExtractionError(f"the driver's speed must be > 0 m/s, got {config.speed}")
    if localmap.max_range > run.lidar.max_range:
        raise ConfigError(
            f"localmap.max_range ({localmap.max_range:g} m) exceeds lidar.max_range "
            f"({run.lidar.max_range:g} m): no-return beams would be taken for walls"
        )
    return config


# --------------------------------------------------------------------------- the probe


class ExtractionProbe:
    """A planner wrapping the reference driver: extracts and keeps one local map per step.

    It receives the driver's :class:`MapObservation` (scan, speed, true pose), extracts
    the local map from the scan alone (timed into ``timers`` under
    :data:`TIMING_SECTION`), records the scan, the true pose and the map, and returns the
    driver's action unchanged. Records accumulate over laps until :meth:`take`.

    Args:
        driver: the reference driver (a map-based planner).
        angles: (num_beams,) beam angles of the scans (rad).
        params: extraction thresholds.
        timers: where the extraction times go.
    """

    needs_map: ClassVar[bool] = True

    def __init__(
        self, driver: Planner, angles: np.ndarray, params: LocalMapParams, timers: Timers
    ) -> None:
        self.driver = driver
        self.angles = np.asarray(angles, dtype=float)
        self.params = params
        self.timers = timers
        self.scans: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []
        self.maps: list[LocalMap] = []

    def reset(self) -> None:
        """Reset the driver for a new lap (the records are kept)."""
        self.driver.reset()

    def plan(self, obs: MapObservation) -> Action:
        """Extract the local map of ``obs.scan``, record it, return the driver's action."""
        t0 = self.timers.start()
        local_map = extract(obs.scan, self.angles, self.params)
        self.timers.stop(TIMING_SECTION, t0)
        self.scans.append(np.array(obs.scan, dtype=float, copy=True))
        self.poses.append(np.array(obs.pose, dtype=float, copy=True))
        self.maps.append(local_map)
        return self.driver.plan(obs)

    def stats(self) -> dict[str, int]:
        """The driver's counters."""
        return self.driver.stats()

    def take(self) -> tuple[list[np.ndarray], np.ndarray, list[LocalMap]]:
        """Return (scans, poses (n, 3), local maps) recorded so far and forget them."""
        scans, maps = self.scans, self.maps
        poses = np.array(self.poses, dtype=float).reshape(-1, 3)
        self.scans, self.poses, self.maps = [], [], []
        return scans, poses, maps


# --------------------------------------------------------------------------- accuracy


def _per_step(values: np.ndarray, owner: np.ndarray, mask: np.ndarray, n: int) -> np.ndarray:
    """Mean of ``values[mask]`` per step ``owner[mask]`` (n,); NaN where a step has none."""
    total = np.bincount(owner[mask], weights=values[mask], minlength=n)
    count = np.bincount(owner[mask], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def accuracy(track: Track, poses: np.ndarray, maps: Sequence[LocalMap]) -> dict[str, np.ndarray]:
    """Per-step accuracy of local maps against the true track (module doc for the maths).

    All centre points of all steps are put in world coordinates and projected onto the
    true centre line in one call.

    Args:
        track: the true track.
        poses: (n, 3) true poses (x, y, yaw) at which the scans were taken.
        maps: the n local maps (vehicle frame).

    Returns:
        (n,) arrays ``centre_err_mean_m``, ``centre_err_visible_m``,
        ``centre_err_projected_m``, ``width_err_mean_m``, ``width_err_projected_m`` (NaN
        where the part is absent) and ``n_points``.
    """
    n = len(maps)
    counts = np.array([m.n for m in maps], dtype=np.intp)
    names = (
        "centre_err_mean_m",
        "centre_err_visible_m",
        "centre_err_projected_m",
        "width_err_mean_m",
        "width_err_projected_m",
    )
    out = {name: np.full(n, np.nan) for name in names}
    out["n_points"] = counts
    if counts.sum() == 0:
        return out
    owner = np.repeat(np.arange(n), counts)
    local = np.concatenate([m.centre for m in maps if m.n])
    widths = np.concatenate([m.widths for m in maps if m.n])
    projected = np.concatenate([m.projected for m in maps if m.n])
    pose = np.asarray(poses, dtype=float)[owner]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    world = np.column_stack(
        [
            pose[:, 0] + c * local[:, 0] - s * local[:, 1],
            pose[:, 1] + s * local[:, 0] + c * local[:, 1],
        ]
    )
    s_true, d_true = track.project(world)
    err = np.abs(d_true)
    true_w = track.widths_at(s_true)
    w_err = 0.5 * (
        np.abs(widths[:, 0] - (true_w[:, 0] + d_true))
        + np.abs(widths[:, 1] - (true_w[:, 1] - d_true))
    )
    every = np.ones(owner.shape[0], dtype=bool)
    out["centre_err_mean_m"] = _per_step(err, owner, every, n)
    out["centre_err_visible_m"] = _per_step(err, owner, ~projected, n)
    out["centre_err_projected_m"] = _per_step(err, owner, projected, n)
    out["width_err_mean_m"] = _per_step(w_err, owner, ~projected, n)
    out["width_err_projected_m"] = _per_step(w_err, owner, projected, n)
    return out


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class FigureScan:
    """The scan of the extraction figure and everything drawn from it.

    Attributes:
        step: its step index (``localmap_steps.csv``).
        scan: (num_beams,) ranges (m).
        angles: (num_beams,) beam angles (rad).
        pose: true pose (x, y, yaw) when it was taken (for the true-track overlay).
        local_map: its local map.
    """

    step: int
    scan: np.ndarray
    angles: np.ndarray
    pose: np.ndarray
    local_map: LocalMap


@dataclass(eq=False)
class MapStudy:
    """The study on one track.

    Attributes:
        circuit: the track and its grid.
        columns: :data:`STEP_COLUMNS` (except ``map``) -> (n_steps,) arrays; ``reason``
            holds strings.
        laps: the driver's lap logs.
        starts: start arc length of every lap (m).
        figure: the scan of the extraction figure.
        extraction_ns: (n_steps,) wall-clock time of every extraction (ns).
        note: why the requested figure step was not used ("" when it was).
    """

    circuit: Circuit
    columns: dict[str, np.ndarray]
    laps: list[LapLog]
    starts: np.ndarray
    figure: FigureScan
    extraction_ns: np.ndarray
    note: str = ""

    @property
    def name(self) -> str:
        """The track's name."""
        return self.circuit.name

    @property
    def n_steps(self) -> int:
        """Planner steps (= scans) over all laps."""
        return int(self.columns["step"].shape[0])

    def step_rows(self) -> list[dict[str, object]]:
        """One dict per step with :data:`STEP_COLUMNS`."""
        keys = [c for c in STEP_COLUMNS if c != "map"]
        rows = []
        for i in range(self.n_steps):
            row: dict[str, object] = {"map": self.name}
            for key in keys:
                value = self.columns[key][i]
                row[key] = value.item() if isinstance(value, np.generic) else value
            rows.append(row)
        return rows


@dataclass(eq=False)
class StudyResult:
    """The study on every track, with its configuration."""

    config: StudyConfig
    maps: list[MapStudy] = field(default_factory=list)


def default_figure_step(columns: dict[str, np.ndarray]) -> int:
    """The step of the default extraction figure: the first-lap step, among those where
    both walls were seen and paired, with the longest shorter part of visible and
    projected length (so both kinds of segment are well represented). Without such a
    step, the longest map."""
    both = (
        (columns["lap"] == 0)
        & (columns["visible_m"] > 0.0)
        & (columns["projected_m"] > 0.0)
        & (columns["reason"] == "")
    )
    if both.any():
        score = np.where(both, np.minimum(columns["visible_m"], columns["projected_m"]), -1.0)
        return int(np.argmax(score))
    return int(np.argmax(columns["total_m"]))


def _progress(s: np.ndarray, start_s: float, length: float) -> np.ndarray:
    """Distance driven along the centre line since ``start_s`` for the arc lengths ``s``
    of successive steps (unwrapped across the start line) (m)."""
    half = 0.5 * length
    first = (s[:1] - start_s + half) % length - half
    steps = (np.diff(s) + half) % length - half
    return np.concatenate([first, first + np.cumsum(steps)]) if s.size else s


def run_map(
    circuit: Circuit,
    config: StudyConfig,
    figure_step: int | None = None,
    on_step: Callable[[int, float], None] | None = None,
) -> MapStudy:
    """Drive ``config.laps`` laps of ``circuit`` with the driver and study every scan.

    Args:
        circuit: the track and its occupancy grid.
        config: the resolved study configuration.
        figure_step: step of the extraction figure; None (or out of range, see
            ``MapStudy.note``) picks :func:`default_figure_step`.
        on_step: called with (lap, simulated time) after every planner step.
    """
    from lmrace.core.planners.registry import planner_spec

    run = config.run
    track = circuit.track
    spec = planner_spec(config.driver)
    sim = Simulator(track, circuit.grid, run)
    driver = build_planner(spec, run, track=track, grid=circuit.grid)
    angles = run.lidar.angles()
    map_timers = Timers()
    probe = ExtractionProbe(driver, angles, config.localmap, map_timers)
    starts = start_positions(run.simulator.seed, config.laps, track.length)
    rngs = noise_generators(run.simulator.seed, config.laps)
    logs: list[LapLog] = []
    scans: list[np.ndarray] = []
    maps: list[LocalMap] = []
    pose_parts, lap_parts, t_parts, s_parts, progress_parts = [], [], [], [], []
    for lap, (s0, rng) in enumerate(zip(starts, rngs, strict=True)):
        callback = None if on_step is None else (lambda t, lap=lap: on_step(lap, t))
        log = sim.run_lap(probe, float(s0), lap=lap, rng=rng, on_step=callback)
        lap_scans, lap_poses, lap_maps = probe.take()
        if len(lap_maps) != log.steps:
            raise RuntimeError(f"{len(lap_maps)} local maps for {log.steps} planner steps")
        logs.append(log)
        scans += lap_scans
        maps += lap_maps
        pose_parts.append(lap_poses)
        lap_parts.append(np.full(log.steps, lap, dtype=np.intp))
        t_parts.append(log.trace[:, 0])
        s_lap = np.atleast_1d(track.project(lap_poses[:, :2])[0])
        s_parts.append(s_lap)
        progress_parts.append(_progress(s_lap, float(s0), track.length))
    poses = np.concatenate(pose_parts)
    n = poses.shape[0]  # >= 1: every lap plans at least once
    s_car = np.concatenate(s_parts)
    total = np.array([m.total_m for m in maps])
    columns: dict[str, np.ndarray] = {
        "lap": np.concatenate(lap_parts),
        "step": np.arange(n),
        "t_s": np.concatenate(t_parts),
        "s_m": s_car,
        "progress_m": np.concatenate(progress_parts),
        "curvature_per_m": np.asarray(track.curvature_at(s_car)),
        "visible_m": np.array([m.visible_m for m in maps]),
        "projected_m": np.array([m.projected_m for m in maps]),
        "total_m": total,
        "empty": (total < MIN_MAP_LENGTH).astype(np.intp),
        "reason": np.array([m.reason for m in maps], dtype=object),
    }
    columns.update(accuracy(track, poses, maps))
    note = ""
    if figure_step is not None and not 0 <= figure_step < n:
        note = (
            f"figure step {figure_step} is outside 0..{n - 1} on {circuit.name}: "
            "the default step is used"
        )
        figure_step = None
    step = default_figure_step(columns) if figure_step is None else int(figure_step)
    figure = FigureScan(step, scans[step], angles, poses[step], maps[step])
    samples_ns = np.rint(map_timers.samples_us(TIMING_SECTION) * NS_PER_US).astype(np.int64)
    return MapStudy(
        circuit=circuit,
        columns=columns,
        laps=logs,
        starts=starts,
        figure=figure,
        extraction_ns=samples_ns,
        note=note,
    )


def run_study(
    circuits: Sequence[Circuit],
    config: StudyConfig,
    figure_step: int | None = None,
    on_step: Callable[[str, int, float], None] | None = None,
    on_map: Callable[[StudyResult], None] | None = None,
) -> StudyResult:
    """:func:`run_map` on every circuit, in order.

    ``on_step`` is called with (map name, lap, simulated time) after every planner step,
    ``on_map`` with the study so far after every map (to write what is finished).
    """
    result = StudyResult(config=config)
    for circuit in circuits:
        callback = None
        if on_step is not None:
            callback = lambda lap, t, name=circuit.name: on_step(name, lap, t)  # noqa: E731
        result.maps.append(run_map(circuit, config, figure_step, callback))
        if on_map is not None:
            on_map(result)
    return result


# --------------------------------------------------------------------------- Table I


def _mean_p(values: np.ndarray) -> tuple[float, float]:
    """(mean, ERROR_PERCENTILE percentile) of the finite ``values``; NaN when none."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return float("nan"), float("nan")
    return float(finite.mean()), float(np.percentile(finite, ERROR_PERCENTILE))


def stats_row(study: MapStudy) -> dict[str, object]:
    """Table I row of one track (:data:`STATS_COLUMNS`)."""
    col = study.columns
    total = col["total_m"]
    centre = _mean_p(col["centre_err_mean_m"])
    visible = _mean_p(col["centre_err_visible_m"])
    projected = _mean_p(col["centre_err_projected_m"])
    n = study.n_steps
    return {
        "map": study.name,
        "n_scans": n,
        "n_empty": int(col["empty"].sum()),
        "mean_m": float(total.mean()) if n else float("nan"),
        "std_m": float(total.std()) if n else float("nan"),
        "min_m": float(total.min()) if n else float("nan"),
        "max_m": float(total.max()) if n else float("nan"),
        "visible_mean_m": float(col["visible_m"].mean()) if n else float("nan"),
        "projected_mean_m": float(col["projected_m"].mean()) if n else float("nan"),
        "centre_err_mean_m": centre[0],
        "centre_err_p95_m": centre[1],
        "centre_err_visible_mean_m": visible[0],
        "centre_err_visible_p95_m": visible[1],
        "centre_err_projected_mean_m": projected[0],
        "centre_err_projected_p95_m": projected[1],
        "width_err_mean_m": _mean_p(col["width_err_mean_m"])[0],
        "width_err_projected_mean_m": _mean_p(col["width_err_projected_m"])[0],
    }


def stats_rows(result: StudyResult) -> list[dict[str, object]]:
    """Table I: one row per track."""
    return [stats_row(study) for study in result.maps]


def extraction_timers(result: StudyResult) -> Timers:
    """Timers holding every extraction time: :data:`TIMING_SECTION` for all maps, then
    ``"extraction/<map>"`` per map (the rows of ``timing.csv``, in that order)."""
    timers = Timers()
    for study in result.maps:
        for ns in study.extraction_ns.tolist():
            timers.add(TIMING_SECTION, int(ns))
    for study in result.maps:
        for ns in study.extraction_ns.tolist():
            timers.add(f"{TIMING_SECTION}/{study.name}", int(ns))
    return timers


__all__ = [
    "DRIVER",
    "MIN_MAP_LENGTH",
    "STATS_COLUMNS",
    "STEP_COLUMNS",
    "ExtractionError",
    "ExtractionProbe",
    "FigureScan",
    "MapStudy",
    "StudyConfig",
    "StudyResult",
    "accuracy",
    "default_figure_step",
    "extraction_timers",
    "resolve_study_config",
    "run_map",
    "run_study",
    "stats_row",
    "stats_rows",
]
