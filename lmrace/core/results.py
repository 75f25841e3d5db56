"""Run folders: what a race leaves behind, and :func:`read_run`, which reads any of them back.

A run folder holds::

    run.yaml            what ran: kind, lmrace version, command, every resolved parameter,
                        seeds, start positions, the machine, status
    laps.csv            one row a lap: LAP_COLUMNS, METRIC_COLUMNS, COMPUTE_COLUMNS, then the
                        planner's counters
    traces/<planner>_<map>_lap<k>.csv   one row a planner step (TRACE_COLUMNS)
    timing.csv          per-component timers (``lmrace profile``; TIMING_COLUMNS)
    *.png               figures (written by the commands, regenerable from the files)

``lmrace extract`` folders hold ``run.yaml`` (kind ``extract``), ``localmap_steps.csv``,
``localmap_stats.csv``, ``timing.csv`` and figures. Every file is written atomically.

Determinism: everything in ``laps.csv`` is a function of the parameters, the seed and the
code version except the compute-time columns (``*_ms``), which are wall-clock measurements
of the machine; :data:`COMPUTE_COLUMNS` names them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import platform
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from lmrace import __version__
from lmrace.core.config import RunConfig
from lmrace.core.io import write_text_atomic
from lmrace.core.simulator import T_SPEED_CMD, T_STEER_CMD, T_V, T_YAW_RATE, LapLog
from lmrace.core.timing import TIMING_COLUMNS
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    import pandas as pd

    from lmrace.core.extraction import StudyResult
    from lmrace.core.trajopt import Raceline

RUN_FILE = "run.yaml"
LAPS_FILE = "laps.csv"
TRACES_DIR = "traces"
TIMING_FILE = "timing.csv"
RUN_FORMAT = 1
"""Version of the run-folder layout written into ``run.yaml``."""

LAP_COLUMNS = (
    "planner", "map", "lap", "seed", "start_s", "status", "lap_time_s", "progress_m",
    "mean_speed", "max_speed", "steps",
)  # fmt: skip
"""Leading columns of ``laps.csv``."""
METRIC_COLUMNS = (
    "lat_acc_p50_mps2", "lat_acc_p99_mps2", "brake_peak_mps2",
    "steer_change_mean_rad", "speed_change_mean_mps",
)  # fmt: skip
"""How hard and how smoothly the lap was driven (see :func:`lap_metrics`)."""
COMPUTED_SECTIONS = ("planner_total", "perception", "planning", "localisation")
"""Planner timer sections summarised per lap."""
SECTION_PREFIX = {
    "planner_total": "compute", "perception": "perception", "planning": "planning",
    "localisation": "localisation",
}  # fmt: skip
COMPUTE_COLUMNS = tuple(
    f"{SECTION_PREFIX[name]}_{stat}_ms" for name in COMPUTED_SECTIONS for stat in ("median", "p99")
)
"""Per-lap compute time of the planner (ms per step, median and p99): the whole ``plan``
call (``compute_*``) and its sections where the planner has them (blank otherwise)."""
DECIMALS = 6
"""Decimals of the rounded per-lap values."""
US_PER_MS = 1e3


class NotARunError(LmraceError):
    """A folder that is not an lmrace run folder (no readable run.yaml)."""


# --------------------------------------------------------------------------- per lap


def lap_metrics(trace: np.ndarray, period: float) -> dict[str, float]:
    """Aggressiveness and smoothness of one lap from its trace.

    * lateral acceleration a_y = v r (speed times yaw rate, the steady-state value),
      |a_y| median and 99th percentile over the planner steps (m/s^2);
    * peak braking: the largest speed drop between planner steps per period (m/s^2);
    * mean absolute change of the steering and of the speed command per planner step,
      the first from the car's zero commands at rest (a lap starts standing): a planner
      that commands its top speed at once and one that ramps up to it both count the
      launch, once.

    Args:
        trace: (steps, len(TRACE_COLUMNS)) lap trace.
        period: planner period (s).
    """
    if trace.shape[0] == 0:
        return dict.fromkeys(METRIC_COLUMNS, float("nan"))
    a_lat = np.abs(trace[:, T_V] * trace[:, T_YAW_RATE])
    dv = np.diff(trace[:, T_V])
    brake = float(max(-dv.min() / period, 0.0)) if dv.size else 0.0
    d_steer = np.abs(np.diff(trace[:, T_STEER_CMD], prepend=0.0))
    d_speed = np.abs(np.diff(trace[:, T_SPEED_CMD], prepend=0.0))
    return {
        "lat_acc_p50_mps2": float(np.median(a_lat)),
        "lat_acc_p99_mps2": float(np.percentile(a_lat, 99)),
        "brake_peak_mps2": brake,
        "steer_change_mean_rad": float(d_steer.mean()),
        "speed_change_mean_mps": float(d_speed.mean()),
    }


def compute_times(timings: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The :data:`COMPUTE_COLUMNS` of one lap from its timer samples (us); NaN if absent."""
    out = {}
    for name in COMPUTED_SECTIONS:
        us = timings.get(name)
        prefix = SECTION_PREFIX[name]
        have = us is not None and us.size > 0
        out[f"{prefix}_median_ms"] = float(np.median(us)) / US_PER_MS if have else float("nan")
        out[f"{prefix}_p99_ms"] = float(np.percentile(us, 99)) / US_PER_MS if have else float("nan")
    return out


@dataclass
class RaceResult:
    """The laps of one planner on one track, with everything needed to write them."""

    planner: str
    map_name: str
    config: RunConfig
    starts: np.ndarray
    laps: list[LapLog]
    extra: dict[str, Any] = field(default_factory=dict)
    """More entries for ``run.yaml`` (e.g. the track's source)."""

    @property
    def seed(self) -> int:
        """The run seed."""
        return self.config.simulator.seed

    @property
    def period(self) -> float:
        """Planner period (s)."""
        return self.config.simulator.dt * self.config.simulator.substeps

    def lap_rows(self) -> list[dict[str, object]]:
        """One dict per lap: LAP_COLUMNS, METRIC_COLUMNS, COMPUTE_COLUMNS, counters."""
        return [
            lap_row(self.planner, self.map_name, self.seed, self.period, log) for log in self.laps
        ]


def lap_row(
    planner: str, map_name: str, seed: int, period: float, log: LapLog
) -> dict[str, object]:
    """The ``laps.csv`` row of one lap: LAP_COLUMNS, METRIC_COLUMNS, COMPUTE_COLUMNS, then
    the planner's counters (rounded to :data:`DECIMALS`)."""
    row: dict[str, object] = {
        "planner": planner,
        "map": map_name,
        "lap": log.lap,
        "seed": seed,
        "start_s": round(log.start_s, DECIMALS),
        "status": log.status,
        "lap_time_s": round(log.lap_time, DECIMALS),
        "progress_m": round(log.progress, DECIMALS),
        "mean_speed": round(log.mean_speed, DECIMALS),
        "max_speed": round(log.max_speed, DECIMALS),
        "steps": log.steps,
    }
    for key, value in lap_metrics(log.trace, period).items():
        row[key] = round(value, DECIMALS)
    for key, value in compute_times(log.timings).items():
        row[key] = round(value, DECIMALS)
    for key, value in log.metrics.items():  # the planner's optional metrics() hook
        row[key] = round(float(value), DECIMALS)
    row.update(log.stats)
    return row


# --------------------------------------------------------------------------- writing


def csv_cell(value: object, decimals: int | None = None) -> str:
    """One CSV cell: booleans as 0/1, floats by ``repr`` (rounded to ``decimals`` when
    given), non-finite floats blank, anything else by ``str``."""
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if not np.isfinite(v):
            return ""
        return repr(v if decimals is None else round(v, decimals))
    return str(value)


def csv_text(
    header: Sequence[str], rows: Sequence[Sequence[object]], decimals: int | None = None
) -> str:
    """CSV text: a header line, then one line per row (cells by :func:`csv_cell`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([csv_cell(v, decimals) for v in row])
    return buf.getvalue()


def dict_rows_text(
    rows: Sequence[Mapping[str, object]],
    leading: Sequence[str] = (),
    decimals: int | None = None,
    only: bool = False,
) -> str:
    """CSV text of dict rows: the ``leading`` columns, then (unless ``only``) every other key
    in first-seen order; a missing key is a blank cell."""
    header = list(leading)
    if not only:
        for row in rows:
            header += [k for k in row if k not in header]
    return csv_text(header, [[row.get(h, "") for h in header] for row in rows], decimals)


def trace_name(planner: str, map_name: str, lap: int) -> str:
    """File name of a lap trace."""
    return f"{planner}_{map_name}_lap{lap}.csv"


def machine_info() -> dict[str, object]:
    """The machine a run ran on: CPU model, cores, OS, Python and NumPy versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
    }


def run_document(
    kind: str,
    config: RunConfig | None,
    command: Sequence[str] | None = None,
    status: str = "complete",
    **entries: Any,
) -> dict[str, Any]:
    """The contents of ``run.yaml``: kind, version, command, status, entries, params, machine."""
    doc: dict[str, Any] = {
        "format": RUN_FORMAT,
        "kind": kind,
        "lmrace_version": __version__,
        "command": list(command) if command else [],
        "status": status,
    }
    doc.update(entries)
    if config is not None:
        doc["params"] = config.to_dict()
    doc["machine"] = machine_info()
    return doc


def write_run_yaml(out_dir: Path, doc: Mapping[str, Any]) -> Path:
    """Write ``run.yaml`` atomically."""
    return write_text_atomic(Path(out_dir) / RUN_FILE, yaml.safe_dump(dict(doc), sort_keys=False))


def timing_text(rows: Sequence[Mapping[str, object]]) -> str:
    """``timing.csv`` text: TIMING_COLUMNS, microseconds with 3 decimals."""
    lines = [",".join(TIMING_COLUMNS)]
    for r in rows:
        cells = [
            str(r[c]) if c in ("component", "calls") else f"{float(r[c]):.3f}"  # type: ignore[arg-type]
            for c in TIMING_COLUMNS
        ]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def write_timing(rows: Sequence[Mapping[str, object]], out_dir: Path) -> Path:
    """Write ``timing.csv`` (rows of :meth:`Timers.summary`) atomically."""
    return write_text_atomic(Path(out_dir) / TIMING_FILE, timing_text(rows))


STEPS_FILE = "localmap_steps.csv"
STATS_FILE = "localmap_stats.csv"
STATS_MD_FILE = "localmap_stats.md"


def file_stem(name: str) -> str:
    """``name`` for use in a file name: white space replaced by ``_``."""
    return "_".join(name.split())


def write_study(
    result: StudyResult,
    out_dir: Path,
    figures: bool | Sequence[str] = True,
    command: Sequence[str] | None = None,
    status: str = "complete",
    fingerprint: str = "",
) -> list[Path]:
    """Write a local-map study (``lmrace extract``) under ``out_dir``; return the paths.

    Files: ``run.yaml`` (kind ``extract``), ``localmap_steps.csv`` (one row a scan),
    ``localmap_stats.csv`` and ``.md`` (Table I), ``timing.csv`` (the extraction: all maps,
    then per map) and, with ``figures`` (True, or the names of the maps to draw),
    ``length_vs_curvature_<map>.png`` and ``extraction_<map>.png``.
    """
    from lmrace.core import extraction as ex
    from lmrace.core.report.localmap_tables import stats_markdown

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    per_map = {
        m.name: {
            "start_s": [float(s) for s in m.starts],
            "figure_step": m.figure.step,
            "laps": [
                {
                    "lap": log.lap,
                    "status": log.status,
                    "lap_time_s": round(log.lap_time, DECIMALS),
                    "steps": log.steps,
                }
                for log in m.laps
            ],
        }
        for m in result.maps
    }
    doc = run_document(
        "extract",
        cfg.run,
        command,
        status,
        planner=cfg.driver,
        maps=[m.name for m in result.maps],
        laps=cfg.laps,
        seed=cfg.seed,
        localmap=dataclasses.asdict(cfg.localmap),
        min_map_length_m=ex.MIN_MAP_LENGTH,
        per_map=per_map,
        fingerprint=fingerprint,
    )
    written = [write_run_yaml(out_dir, doc)]
    rows = [row for study in result.maps for row in study.step_rows()]
    steps = dict_rows_text(rows, ex.STEP_COLUMNS, DECIMALS, only=True)
    written.append(write_text_atomic(out_dir / STEPS_FILE, steps))
    table = ex.stats_rows(result)
    stats = dict_rows_text(table, ex.STATS_COLUMNS, DECIMALS, only=True)
    written.append(write_text_atomic(out_dir / STATS_FILE, stats))
    markdown = stats_markdown(
        table, cfg.driver, cfg.speed, cfg.laps, cfg.seed, ex.MIN_MAP_LENGTH, ex.ERROR_PERCENTILE
    )
    written.append(write_text_atomic(out_dir / STATS_MD_FILE, markdown))
    written.append(write_timing(ex.extraction_timers(result).summary(), out_dir))
    if figures:
        from lmrace.core.report.localmap_figures import plot_extraction, plot_length_vs_curvature

        for study in result.maps:
            if figures is not True and study.name not in figures:
                continue
            stem = file_stem(study.name)
            written.append(
                plot_length_vs_curvature(study, out_dir / f"length_vs_curvature_{stem}.png")
            )
            written.append(
                plot_extraction(study, out_dir / f"extraction_{stem}.png", cfg.localmap)
            )
    return written


RACELINE_COLUMNS = "s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2"
"""Column header of the f1tenth racetracks collection's raceline format."""
RACELINE_ROW_FORMAT = "%.7f"
"""Number format of its values."""


def raceline_csv_text(raceline: Raceline, title: str) -> str:
    """A raceline in the racetracks-collection format: two comment lines (``title``, the
    column names), then one ``;``-separated row per point (:meth:`Raceline.rows`)."""
    lines = [f"# {title}", f"# {RACELINE_COLUMNS}"]
    for row in raceline.rows():
        lines.append("; ".join(RACELINE_ROW_FORMAT % value for value in row))
    return "\n".join(lines) + "\n"


def write_raceline(raceline: Raceline, path: Path, title: str) -> Path:
    """Write :func:`raceline_csv_text` atomically."""
    return write_text_atomic(path, raceline_csv_text(raceline, title))


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """Read a trace CSV into columns by its header (older traces have fewer columns)."""
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {name: data[:, i] for i, name in enumerate(header)}


# --------------------------------------------------------------------------- reading


@dataclass(eq=False)
class Run:
    """A run folder read back (:func:`read_run`).

    Attributes:
        folder: the folder.
        meta: the whole ``run.yaml``.
        laps: ``laps.csv`` as a DataFrame (None when the kind has none, e.g. extract).
        timing: ``timing.csv`` as a DataFrame, or None.
    """

    folder: Path
    meta: dict[str, Any]
    laps: pd.DataFrame | None
    timing: pd.DataFrame | None

    @property
    def kind(self) -> str:
        """``race``, ``profile``, ``extract``, ..."""
        return str(self.meta.get("kind", ""))

    @property
    def planner(self) -> str:
        return str(self.meta.get("planner", ""))

    @property
    def map_name(self) -> str:
        return str(self.meta.get("map", ""))

    @property
    def seed(self) -> int | None:
        seed = self.meta.get("seed")
        return None if seed is None else int(seed)

    @property
    def status(self) -> str:
        return str(self.meta.get("status", ""))

    @property
    def params(self) -> dict[str, Any]:
        """The resolved parameters as a nested dict (sections vehicle, simulator, lidar,
        planner)."""
        return dict(self.meta.get("params") or {})

    def param(self, dotted: str, default: Any = None) -> Any:
        """One parameter by its dotted name, e.g. ``planner.mu``."""
        node: Any = self.params
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return default
            node = node[part]
        return node

    def config(self) -> RunConfig:
        """The parameters as a :class:`RunConfig` (the planner section typed by the registry)."""
        from lmrace.core.config import run_config_from_dict
        from lmrace.core.planners.registry import planner_spec

        return run_config_from_dict(planner_spec(self.planner).config_cls, self.params)

    def trace_path(self, lap: int) -> Path:
        return self.folder / TRACES_DIR / trace_name(self.planner, self.map_name, lap)

    def trace(self, lap: int) -> pd.DataFrame:
        """The trace of lap ``lap`` as a DataFrame (TRACE_COLUMNS)."""
        import pandas as pd

        path = self.trace_path(lap)
        if not path.is_file():
            raise NotARunError(f"{self.folder}: no trace for lap {lap}")
        return pd.DataFrame(read_trace(path))

    def table(self, name: str) -> pd.DataFrame:
        """Any CSV file of the folder by name (``localmap_stats.csv``, ...)."""
        import pandas as pd

        path = self.folder / name
        if not path.is_file():
            raise NotARunError(f"{self.folder}: no {name}")
        return pd.read_csv(path, keep_default_na=False, na_values=[""])


def read_run(folder: str | os.PathLike[str]) -> Run:
    """Read a run folder written by ``lmrace race``, ``profile`` or ``extract``.

    Raises:
        NotARunError: no ``run.yaml``, or one that is not an lmrace run document.
    """
    import pandas as pd

    folder = Path(folder)
    path = folder / RUN_FILE
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        raise NotARunError(f"{folder}: not an lmrace run folder (no readable {RUN_FILE})") from None
    if not isinstance(meta, dict) or "kind" not in meta or "lmrace_version" not in meta:
        raise NotARunError(f"{folder}: {RUN_FILE} is not an lmrace run document")
    laps = timing = None
    if (folder / LAPS_FILE).is_file():
        laps = pd.read_csv(folder / LAPS_FILE, keep_default_na=False, na_values=[""])
    if (folder / TIMING_FILE).is_file():
        timing = pd.read_csv(folder / TIMING_FILE)
    return Run(folder=folder, meta=meta, laps=laps, timing=timing)
