"""A race's run folder while it is written: prepared, filled lap by lap, closed with a status.

Life of a folder (:class:`RunWriter`):

1. :func:`prepare_folder` before any work: the folder must be new (or empty), or the caller
   says ``force`` (what an earlier lmrace run wrote there is removed first) or ``resume``
   (the laps an identical earlier run finished are kept: same :func:`run_fingerprint`).
   Writability is tested by writing, so a folder that refuses files fails here, before the
   first lap, whoever runs lmrace (mode bits say nothing for root).
2. After every lap :meth:`RunWriter.add_lap` writes that lap's trace and figure, then the
   ``laps.csv`` holding every finished lap, then ``run.yaml`` (``status: running``, the
   laps done). Each file is atomic, and a lap counts as finished once its row is in the
   ``laps.csv`` on disk; :meth:`RunWriter.close` reads that file back and removes the
   trace and figure of any lap without a row, so the folder holds exactly the finished
   laps, wherever an interrupt struck.
3. :meth:`RunWriter.close` writes the final ``run.yaml`` with ``status: complete``,
   ``interrupted`` or ``failed`` (an exception of the code ended the run).

A run's fingerprint hashes everything its numbers depend on: the code version, the
planner, the track (centre line, widths, occupancy grid), every resolved parameter and the
seed. Two runs with one fingerprint give the same laps, so ``resume`` may keep them; the
lap count is not part of it (laps are raced in order from seeded starts, so a longer run
begins with a shorter one's laps).
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from lmrace import __version__
from lmrace.core.config import RunConfig
from lmrace.core.io import write_text_atomic
from lmrace.core.results import (
    LAP_COLUMNS,
    LAPS_FILE,
    RUN_FILE,
    TRACES_DIR,
    RaceResult,
    csv_text,
    dict_rows_text,
    run_document,
    trace_name,
    write_run_yaml,
)
from lmrace.core.simulator import TRACE_COLUMNS, LapLog
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit

FolderMode = Literal["new", "force", "resume", "reuse"]
PROBE_NAME = ".lmrace-write-test"
"""File written and removed to test that a folder accepts files."""
RUN_ARTEFACTS = (RUN_FILE, LAPS_FILE, TRACES_DIR, "timing.csv")
"""What an lmrace run writes besides its PNG figures (removed by ``force``)."""


class RunFolderError(LmraceError):
    """An output folder that cannot be used as asked (exists, not writable, not resumable)."""


# --------------------------------------------------------------------------- identity


@functools.cache
def source_version() -> str:
    """lmrace's version and, from a git checkout, its commit (``0.1.0+g1a2b3c4``), with
    ``.d`` and a digest of the uncommitted changes to its tracked files when there are any
    (``0.1.0+g1a2b3c4.d5e6f7a8b``): a run fingerprinted with it is only reused by the
    same code."""
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> subprocess.CompletedProcess[str] | None:
        try:
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                  text=True, timeout=5, check=False)  # fmt: skip
        except (OSError, subprocess.SubprocessError):
            return None

    head = git("rev-parse", "--short=12", "HEAD")
    if head is None or head.returncode != 0 or not head.stdout.strip():
        return __version__
    version = f"{__version__}+g{head.stdout.strip()}"
    diff = git("diff", "HEAD", "--", "lmrace")
    if diff is not None and diff.returncode == 0 and diff.stdout:
        version += ".d" + hashlib.sha256(diff.stdout.encode()).hexdigest()[:9]
    return version


def circuit_digest(circuit: Circuit) -> str:
    """SHA-256 (hex) of a track's centre line, widths and occupancy grid."""
    digest = hashlib.sha256()
    for array in (circuit.track.points, circuit.track.widths):
        digest.update(np.ascontiguousarray(array, dtype="<f8").tobytes())
    grid = circuit.grid
    digest.update(np.packbits(grid.occupied).tobytes())
    digest.update(np.asarray([grid.resolution, *grid.origin], dtype="<f8").tobytes())
    return digest.hexdigest()


def run_fingerprint(planner: str, circuit: Circuit, config: RunConfig, version: str) -> str:
    """SHA-256 (hex) of what a race's laps depend on (module docstring)."""
    payload = {
        "version": version,
        "planner": planner,
        "track": circuit_digest(circuit),
        "params": config.to_dict(),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


# --------------------------------------------------------------------------- the folder


def _probe_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / PROBE_NAME
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RunFolderError(
            f"--out {folder}: cannot write there ({exc.strerror or exc})"
        ) from None


def _read_meta(folder: Path) -> dict[str, Any] | None:
    import yaml

    try:
        meta = yaml.safe_load((folder / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    return meta if isinstance(meta, dict) else None


def _remove_run(folder: Path) -> None:
    """Remove what an lmrace run wrote in ``folder`` (run files, traces, PNG figures)."""
    for name in RUN_ARTEFACTS:
        path = folder / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    for png in folder.glob("*.png"):
        png.unlink()


def _read_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of ``folder``'s ``laps.csv`` as text, as written (none if it is missing)."""
    import csv

    try:
        with open(folder / LAPS_FILE, encoding="utf-8", newline="") as fh:
            return list(csv.DictReader(fh))
    except OSError:
        return []


def _kept_rows(folder: Path, meta: dict[str, Any], laps: int) -> list[dict[str, str]]:
    """The rows of ``laps.csv`` whose trace is on disk, at most ``laps`` of them."""
    kept = []
    for k, row in enumerate(_read_rows(folder)[:laps]):
        trace = folder / TRACES_DIR / trace_name(meta["planner"], meta["map"], k)
        if row.get("lap") != str(k) or not trace.is_file():
            break
        kept.append(row)
    return kept


def prepare_folder(
    folder: Path, mode: FolderMode, fingerprint: str, laps: int
) -> list[dict[str, str]]:
    """Make ``folder`` ready for a run; return the ``laps.csv`` rows a resume keeps.

    Args:
        folder: the output folder.
        mode: ``new`` (it must not exist or be empty), ``force`` (an earlier lmrace run's
            files are removed), ``resume`` (an identical earlier run's finished laps kept),
            ``reuse`` (``resume`` for an identical run, ``force`` for another: grids).
        fingerprint: the new run's :func:`run_fingerprint`.
        laps: laps the new run asks for (a resume keeps at most that many).

    Raises:
        RunFolderError: a file in the folder's place; an existing, non-empty folder without
            ``force``/``resume``; ``force`` on a folder that holds other things than an lmrace
            run; ``resume`` of a different run; a folder that cannot be written.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise RunFolderError(f"--out {folder}: exists and is not a folder")
    kept: list[dict[str, str]] = []
    if folder.is_dir() and any(p.name != PROBE_NAME for p in folder.iterdir()):
        meta = _read_meta(folder)
        if mode == "new":
            raise RunFolderError(
                f"--out {folder}: exists and is not empty (use --force to replace the run "
                "there, or --resume to continue it)"
            )
        if meta is None:
            raise RunFolderError(f"--out {folder}: holds files that are not an lmrace run")
        if mode == "reuse":
            mode = "resume" if meta.get("fingerprint") == fingerprint else "force"
        if mode == "force":
            _remove_run(folder)
        else:
            if meta.get("fingerprint") != fingerprint:
                raise RunFolderError(
                    f"--out {folder}: the run there has other parameters, track, seed or "
                    "code version; --resume continues only an identical run"
                )
            kept = _kept_rows(folder, meta, laps)
    _probe_writable(folder)
    return kept


# --------------------------------------------------------------------------- lap by lap


LapFigure = Callable[[LapLog, Path], object]
"""Writes one lap's figure: (lap log, destination PNG) -> anything."""


@dataclass
class RunWriter:
    """Writes a race's folder lap by lap (module docstring).

    Attributes:
        folder: the prepared folder (:func:`prepare_folder`).
        planner, map_name: the run's planner and track names.
        config: the resolved configuration.
        starts: (laps,) start arc lengths of every lap (m).
        fingerprint: the run's :func:`run_fingerprint`.
        kind: ``race`` or ``profile``.
        command: the command line that started the run.
        kept: rows of an earlier identical run kept by ``resume`` (laps 0..k-1).
        lap_figure: writes ``lap<k>.png`` (None: no lap figures).
        extra: more entries for ``run.yaml``.
    """

    folder: Path
    planner: str
    map_name: str
    config: RunConfig
    starts: np.ndarray
    fingerprint: str
    kind: str = "race"
    command: Sequence[str] = ()
    kept: list[dict[str, str]] = field(default_factory=list)
    lap_figure: LapFigure | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    version: str = __version__
    _rows: list[dict[str, object]] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self._rows = [dict(row) for row in self.kept]

    @property
    def laps_done(self) -> int:
        """Laps whose files are complete on disk."""
        return len(self._rows)

    def _document(self, status: str) -> dict[str, Any]:
        return run_document(
            self.kind,
            self.config,
            self.command,
            status,
            planner=self.planner,
            map=self.map_name,
            laps=len(self.starts),
            laps_done=self.laps_done,
            laps_complete=sum(1 for r in self._rows if r.get("status") == "complete"),
            seed=self.config.simulator.seed,
            start_s=[float(s) for s in self.starts],
            fingerprint=self.fingerprint,
            source_version=self.version,
            **self.extra,
        )

    def start(self) -> None:
        """Write ``run.yaml`` with ``status: running`` (before the first new lap), then make
        the traces folder: an interrupt leaves either nothing or a folder with its run.yaml."""
        write_run_yaml(self.folder, self._document("running"))
        (self.folder / TRACES_DIR).mkdir(exist_ok=True)

    def add_lap(self, log: LapLog, row: dict[str, object]) -> None:
        """Write one finished lap: its trace and figure, then ``laps.csv`` and ``run.yaml``."""
        trace = self.folder / TRACES_DIR / trace_name(self.planner, self.map_name, log.lap)
        write_text_atomic(trace, csv_text(TRACE_COLUMNS, log.trace.tolist()))
        if self.lap_figure is not None:
            self.lap_figure(log, self.folder / f"lap{log.lap}.png")
        rows = [*self._rows, row]
        write_text_atomic(self.folder / LAPS_FILE, dict_rows_text(rows, LAP_COLUMNS))
        self._rows = rows
        write_run_yaml(self.folder, self._document("running"))

    def close(self, status: Literal["complete", "interrupted", "failed"]) -> None:
        """Make the folder hold exactly the laps in ``laps.csv`` on disk (the files of a lap
        cut short are removed), then write the final ``run.yaml``."""
        self._rows = _read_rows(self.folder)
        for lap in range(len(self._rows), len(self.starts)):
            (self.folder / TRACES_DIR / trace_name(self.planner, self.map_name, lap)).unlink(
                missing_ok=True
            )
            (self.folder / f"lap{lap}.png").unlink(missing_ok=True)
        write_run_yaml(self.folder, self._document(status))


def write_race(
    result: RaceResult,
    folder: Path,
    kind: str = "race",
    command: Sequence[str] | None = None,
    fingerprint: str = "",
) -> list[Path]:
    """Write a whole finished race into ``folder`` at once (grids, benchmarks, tests)."""
    folder = Path(folder)
    (folder / TRACES_DIR).mkdir(parents=True, exist_ok=True)
    writer = RunWriter(
        folder, result.planner, result.map_name, result.config, result.starts, fingerprint,
        kind=kind, command=command or (), extra=dict(result.extra), version=source_version(),
    )  # fmt: skip
    for log, row in zip(result.laps, result.lap_rows(), strict=True):
        writer.add_lap(log, row)
    writer.close("complete")
    traces = [folder / TRACES_DIR / trace_name(result.planner, result.map_name, log.lap)
              for log in result.laps]  # fmt: skip
    return [folder / RUN_FILE, folder / LAPS_FILE, *traces]
