"""Many runs: grids of races, on this machine or a Dask cluster, and parameter sweeps.

* :class:`RunRequest` names one run (planner, track, laps, seed, overrides); :func:`execute`
  races it into its own run folder (:func:`lmrace.core.experiment.race_into`, mode
  ``reuse``: an identical finished run is not raced again) and returns a small
  :class:`RunRecord`.
* :func:`run_grid` runs many requests: in this process, in ``jobs`` joblib worker
  processes, or as tasks on a ``dask.distributed`` scheduler (``dask_address``); the
  records come back in request order and are the same whatever ran them.
* :func:`load_experiment` reads an experiment definition (``configs/experiments/*.yaml``).
* A sweep (:func:`parse_grid`, :func:`sweep_requests`) is the product of parameter values
  x tracks x seeds; :func:`summary_rows` is its ``summary.csv``: one row a run, only
  numbers that are a function of the parameters and seed (no wall-clock times), so the
  same sweep gives the same file with any executor.

Seeds of a sweep are spawned from one :class:`numpy.random.SeedSequence`: seed ``i`` is the
first 32-bit word of child ``i`` of ``SeedSequence(base)``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lmrace.core.config import ConfigError, read_yaml
from lmrace.errors import LmraceError

MAX_TASKS = 100_000
"""Most runs one sweep may ask for."""
MAX_GRID_VALUES = 1000
"""Most values one swept parameter may take."""


class SweepError(LmraceError):
    """A sweep or grid that cannot be run as asked (bad grid, executor unavailable)."""


@dataclass(frozen=True)
class RunRequest:
    """One run of a grid.

    Attributes:
        planner: registry name.
        map: track name (found on the search path given to :func:`execute`).
        laps: laps to race.
        seed: run seed.
        overrides: ``section.key=value`` strings.
        config_file: optional YAML configuration applied before the overrides.
        tag: the run folder's name (default: planner, map, overrides and seed).
    """

    planner: str
    map: str
    laps: int = 5
    seed: int = 12345
    overrides: tuple[str, ...] = ()
    config_file: str | None = None
    tag: str = ""

    def folder_name(self) -> str:
        """The run folder's name."""
        if self.tag:
            return self.tag
        parts = [self.planner, self.map, *(o.replace("planner.", "") for o in self.overrides)]
        parts.append(f"seed{self.seed}")
        return "_".join("".join(c if c.isalnum() or c in "-." else "-" for c in p) for p in parts)


@dataclass(frozen=True)
class RunRecord:
    """What a grid run returns: its folder and the numbers of its laps.

    Attributes:
        request: what was asked.
        folder: the run folder.
        laps, completed, crashes: lap counts.
        mean_lap_time: mean time of the completed laps (s; NaN without one).
        lat_acc_p99: median over the laps of their lateral-acceleration p99 (m/s^2).
        compute_ms: median over the laps of the planner's median compute per step (ms);
            a wall-clock measurement, not part of a sweep's deterministic summary.
        error: why the run failed ("" when it ran).
    """

    request: RunRequest
    folder: Path
    laps: int = 0
    completed: int = 0
    crashes: int = 0
    mean_lap_time: float = math.nan
    lat_acc_p99: float = math.nan
    compute_ms: float = math.nan
    error: str = ""


def _median(rows: Sequence[dict[str, object]], key: str) -> float:
    values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]  # type: ignore[arg-type]
    finite = [v for v in values if v == v]
    return float(np.median(finite)) if finite else math.nan


def execute(
    request: RunRequest,
    track_folders: Sequence[str | Path],
    out_root: Path,
    command: Sequence[str] | None = None,
) -> RunRecord:
    """Race one request into ``out_root/<request.folder_name()>`` (an identical finished run
    there is reused, a different one replaced) and summarise it. A user error (unknown
    track, bad parameter) is returned as the record's ``error``, not raised."""
    from lmrace.core.experiment import race_into, resolve_config
    from lmrace.core.maps import load
    from lmrace.core.planners.registry import planner_spec

    folder = Path(out_root) / request.folder_name()
    try:
        circuit = load(request.map, [Path(p) for p in track_folders])
        spec = planner_spec(request.planner)
        config_file = Path(request.config_file) if request.config_file else None
        cfg = resolve_config(spec, config_file, request.overrides, request.seed)
        outcome = race_into(
            folder, circuit, spec, cfg, request.laps, mode="reuse", command=command or ()
        )
    except LmraceError as exc:
        return RunRecord(request, folder, error=str(exc).splitlines()[0])
    rows = outcome.rows
    done = [float(r["lap_time_s"]) for r in rows if r["status"] == "complete"]  # type: ignore[arg-type]
    return RunRecord(
        request,
        folder,
        laps=len(rows),
        completed=len(done),
        crashes=sum(1 for r in rows if r["status"] == "crash"),
        mean_lap_time=float(np.mean(done)) if done else math.nan,
        lat_acc_p99=_median(rows, "lat_acc_p99_mps2"),
        compute_ms=_median(rows, "compute_median_ms"),
    )


def _indexed(
    i: int, request: RunRequest, folders: list[str], out_root: str, command: Any
) -> tuple[int, RunRecord]:
    return i, execute(request, folders, Path(out_root), command)


def run_grid(
    requests: Sequence[RunRequest],
    track_folders: Sequence[str | Path],
    out_root: Path,
    jobs: int = 1,
    dask_address: str | None = None,
    on_done: Callable[[RunRecord], None] | None = None,
    command: Sequence[str] | None = None,
) -> list[RunRecord]:
    """Run every request and return the records in the order of ``requests``.

    Args:
        requests: the runs.
        track_folders: the track search path (every worker must see these folders).
        out_root: where the run folders go (every worker must be able to write there).
        jobs: joblib worker processes (1: in this process).
        dask_address: a ``dask.distributed`` scheduler (``tcp://host:8786``); replaces
            ``jobs`` (needs the ``cluster`` extra).
        on_done: called with each record as it finishes (in completion order).
        command: recorded in every run's ``run.yaml``.
    """
    folders = [str(p) for p in track_folders]
    out = str(out_root)
    args = [(i, r, folders, out, command) for i, r in enumerate(requests)]
    if dask_address:
        results = _dask(args, dask_address)
    elif jobs > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=jobs, return_as="generator_unordered")(
            delayed(_indexed)(*a) for a in args
        )
    else:
        results = (_indexed(*a) for a in args)
    records: list[RunRecord | None] = [None] * len(requests)
    for i, record in results:
        records[i] = record
        if on_done is not None:
            on_done(record)
    return [r for r in records if r is not None]


def _dask(args: list[tuple], address: str):
    """The tasks on a dask.distributed scheduler, yielded as they complete."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise SweepError(
            "--dask needs dask.distributed: pip install 'lmrace[cluster]'"
        ) from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    try:
        futures = [client.submit(_indexed, *a, pure=False) for a in args]
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()


# --------------------------------------------------------------------------- definitions


@dataclass
class Experiment:
    """An experiment definition: the grid of runs and where its parameters come from."""

    name: str
    requests: list[RunRequest] = field(default_factory=list)
    description: str = ""
    doc: dict[str, Any] = field(default_factory=dict)
    """The whole definition (sections other commands read: extract, profile, train)."""


def load_experiment(path: Path) -> Experiment:
    """Read an experiment definition::

        description: the paper's Table II
        config: ../paper.yaml          # optional, relative to this file
        maps: [aut, esp, gbr]
        laps: 5
        seeds: [12345]
        runs:
          - planner: local-two-stage
            set: [planner.mu=0.6]
          - planner: ftg

    Every run is raced on every map with every seed.

    Raises:
        ConfigError: a missing or malformed entry.
    """
    path = Path(path)
    doc = read_yaml(path)
    try:
        maps = [str(m) for m in doc["maps"]]
        runs = list(doc["runs"])
    except (KeyError, TypeError):
        raise ConfigError(f"{path}: an experiment needs 'maps' and 'runs' lists") from None
    laps = int(doc.get("laps", 5))
    seeds = [int(s) for s in doc.get("seeds", [12345])]
    config = doc.get("config")
    config_file = str((path.parent / config).resolve()) if config else None
    requests = []
    for entry in runs:
        if not isinstance(entry, dict) or "planner" not in entry:
            raise ConfigError(f"{path}: every run needs a 'planner'")
        sets = tuple(str(s) for s in entry.get("set", []))
        for map_name in entry.get("maps", maps):
            for seed in seeds:
                requests.append(
                    RunRequest(
                        planner=str(entry["planner"]),
                        map=str(map_name),
                        laps=int(entry.get("laps", laps)),
                        seed=seed,
                        overrides=sets,
                        config_file=config_file,
                    )
                )
    return Experiment(path.stem, requests, str(doc.get("description", "")), doc)


# --------------------------------------------------------------------------- sweeps


def parse_grid(text: str) -> tuple[str, list[str]]:
    """A swept parameter: ``section.key=lo:hi:step`` (inclusive range) or ``key=a,b,c``.

    Returns:
        (dotted key, values as override strings' right-hand sides), in order.

    Raises:
        SweepError: malformed text, an empty or endless range, too many values.
    """
    if "=" not in text:
        raise SweepError(f"--grid '{text}': expected section.key=lo:hi:step or key=a,b,c")
    key, spec = (part.strip() for part in text.split("=", 1))
    if key.count(".") < 1:
        raise SweepError(f"--grid '{text}': the key needs a section (e.g. planner.mu)")
    if ":" in spec:
        parts = spec.split(":")
        try:
            lo, hi, step = (float(p) for p in parts)
        except ValueError:
            raise SweepError(f"--grid '{text}': lo:hi:step must be three numbers") from None
        if not (step > 0 and hi >= lo and all(map(math.isfinite, (lo, hi, step)))):
            raise SweepError(f"--grid '{text}': needs step > 0 and hi >= lo")
        count = int(math.floor((hi - lo) / step + 1e-9)) + 1
        if count > MAX_GRID_VALUES:
            raise SweepError(f"--grid '{text}': {count} values (at most {MAX_GRID_VALUES})")
        digits = max(0, -int(math.floor(math.log10(step)))) + 3
        values = [repr(round(lo + i * step, digits)) for i in range(count)]
    else:
        values = [v.strip() for v in spec.split(",") if v.strip()]
    if not values:
        raise SweepError(f"--grid '{text}': no values")
    return key, values


def sweep_seeds(base: int, count: int) -> list[int]:
    """``count`` run seeds spawned from ``SeedSequence(base)`` (module docstring)."""
    children = np.random.SeedSequence(base).spawn(count)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def sweep_requests(
    planner: str,
    maps: Sequence[str],
    grids: Sequence[tuple[str, list[str]]],
    seeds: Sequence[int],
    laps: int,
    overrides: Sequence[str] = (),
    config_file: str | None = None,
) -> list[RunRequest]:
    """Every (parameter values, track, seed) of a sweep, in a fixed order.

    Raises:
        SweepError: more than :data:`MAX_TASKS` runs.
    """
    combos = list(itertools.product(*(values for _, values in grids))) or [()]
    total = len(combos) * len(maps) * len(seeds)
    if total > MAX_TASKS:
        raise SweepError(f"the sweep has {total} runs (at most {MAX_TASKS})")
    requests = []
    for combo in combos:
        sets = tuple(f"{key}={value}" for (key, _), value in zip(grids, combo, strict=True))
        for map_name in maps:
            for seed in seeds:
                requests.append(
                    RunRequest(
                        planner, map_name, laps, seed, (*overrides, *sets), config_file,
                        tag=_sweep_tag(planner, map_name, sets, seed),
                    )
                )  # fmt: skip
    return requests


def _sweep_tag(planner: str, map_name: str, sets: Sequence[str], seed: int) -> str:
    parts = [planner, map_name, *(s.split(".", 1)[-1] for s in sets), f"seed{seed}"]
    return "_".join("".join(c if c.isalnum() or c in "-.=" else "-" for c in p) for p in parts)


SUMMARY_COLUMNS = (
    "planner", "map", "seed", "laps", "completed", "completion", "crashes", "lap_time_s",
    "lat_acc_p99_mps2", "error",
)  # fmt: skip
"""Columns of a sweep's ``summary.csv`` after the swept parameters (all deterministic)."""


def summary_rows(
    records: Sequence[RunRecord], grids: Sequence[tuple[str, list[str]]]
) -> list[dict[str, object]]:
    """One row per run: the swept values, then :data:`SUMMARY_COLUMNS`."""
    keys = [key for key, _ in grids]
    rows = []
    for record in records:
        values = dict(o.split("=", 1) for o in record.request.overrides if "=" in o)
        row: dict[str, object] = {key: values.get(key, "") for key in keys}
        row.update(
            planner=record.request.planner,
            map=record.request.map,
            seed=record.request.seed,
            laps=record.laps,
            completed=record.completed,
            completion=record.completed / record.laps if record.laps else math.nan,
            crashes=record.crashes,
            lap_time_s=record.mean_lap_time,
            lat_acc_p99_mps2=record.lat_acc_p99,
            error=record.error,
        )
        rows.append(row)
    return rows
