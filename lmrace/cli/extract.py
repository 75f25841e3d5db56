"""``lmrace extract``: the local-map extraction study (Table I and its figures).

A thin layer over :mod:`lmrace.core.extraction`: parse the options, load every track
first (so a bad name fails before any simulation), run the study with a progress bar,
write the outputs and print Table I. Heavy libraries are imported inside the command.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from lmrace.cli.common import (
    ForceOption,
    Interrupted,
    MapsDirOption,
    SetOption,
    console,
    default_results_dir,
    err_console,
    folder_mode,
    load_circuit,
    progress_bar,
    user_errors,
)
from lmrace.errors import LmraceError
from lmrace.interrupts import caused_by_stop, check_stop

DEFAULT_MAPS = "aut,esp,gbr"
"""The paper's three tracks."""
PROGRESS_EVERY = 25
"""Planner steps between progress-bar refreshes."""
NS_PER_MS = 1e6
"""Nanoseconds per millisecond."""


StudyConfigOption = Annotated[
    Path | None,
    typer.Option(
        "--config",
        metavar="FILE",
        help="YAML file with vehicle/simulator/lidar/planner (the driver)/localmap sections.",
    ),
]


def parse_maps(text: str) -> list[str]:
    """Track names of ``--maps`` (comma-separated), in order, without repeats.

    Raises:
        LmraceError: no name given.
    """
    from lmrace.core.maps import track_key

    names: dict[str, str] = {}
    for part in text.split(","):
        name = part.strip()
        if name:
            names.setdefault(track_key(name), name)
    if not names:
        raise LmraceError(f"--maps '{text}' names no track (e.g. --maps aut,esp,gbr)")
    return list(names.values())


def _study_with_progress(circuits, config, step, on_map):
    """:func:`~lmrace.core.extraction.run_study` under one progress bar per track."""
    from lmrace.core.extraction import run_study

    sim = config.run.simulator
    period = sim.dt * sim.substeps
    with progress_bar("scans") as progress:
        tasks = {
            c.name: progress.add_task(
                f"extract on {c.name}",
                total=config.laps * math.ceil(c.track.length / config.speed / period),
            )
            for c in circuits
        }
        counts = dict.fromkeys(tasks, 0)

        def on_step(name: str, lap: int, t: float) -> None:
            check_stop()
            counts[name] += 1
            if counts[name] % PROGRESS_EVERY == 0:
                progress.update(
                    tasks[name],
                    completed=counts[name],
                    description=f"extract on {name}: lap {lap} t={t:5.1f} s",
                )

        result = run_study(circuits, config, step, on_step, on_map)
        for study in result.maps:
            progress.update(tasks[study.name], completed=study.n_steps, total=study.n_steps)
    return result


def _fmt(value: object, digits: int = 2) -> str:
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.{digits}f}"
    return str(value)


def _tables(result, rows):
    """Table I (lengths) and the accuracy / timing table, each fitting 80 columns."""
    import numpy as np
    from rich.table import Table

    cfg = result.config
    lengths = Table(
        title=f"Table I: local map length per scan ({cfg.driver} at {cfg.speed:g} m/s, "
        f"{cfg.laps} lap(s), seed {cfg.seed})"
    )
    for col in ("map", "scans", "empty", "mean ± std (m)", "min, max (m)", "visible", "projected"):
        lengths.add_column(col, justify="left" if col == "map" else "right")
    accuracy = Table(
        title="Accuracy vs the true track (m, mean / p95 over scans) and extraction time"
    )
    for col in ("map", "centre", "visible", "projected", "width", "median / p99 (ms)"):
        accuracy.add_column(col, justify="left" if col == "map" else "right")
    for row, study in zip(rows, result.maps, strict=True):
        empty_style = "green" if row["n_empty"] == 0 else "red"
        lengths.add_row(
            str(row["map"]),
            str(row["n_scans"]),
            f"[{empty_style}]{row['n_empty']}[/]",
            f"{_fmt(row['mean_m'])} ± {_fmt(row['std_m'])}",
            f"{_fmt(row['min_m'])}, {_fmt(row['max_m'])}",
            _fmt(row["visible_mean_m"]),
            _fmt(row["projected_mean_m"]),
        )
        ms = study.extraction_ns / NS_PER_MS
        accuracy.add_row(
            str(row["map"]),
            f"{_fmt(row['centre_err_mean_m'], 3)} / {_fmt(row['centre_err_p95_m'], 3)}",
            f"{_fmt(row['centre_err_visible_mean_m'], 3)} / "
            f"{_fmt(row['centre_err_visible_p95_m'], 3)}",
            f"{_fmt(row['centre_err_projected_mean_m'], 3)} / "
            f"{_fmt(row['centre_err_projected_p95_m'], 3)}",
            _fmt(row["width_err_mean_m"], 3),
            f"{_fmt(float(np.median(ms)), 3)} / {_fmt(float(np.percentile(ms, 99)), 3)}"
            if ms.size
            else "-",
        )
    return lengths, accuracy


def extract(
    maps: Annotated[
        str, typer.Option("--maps", metavar="A,B,...", help="Comma-separated track names.")
    ] = DEFAULT_MAPS,
    speed: Annotated[
        float | None,
        typer.Option(
            "--speed", min=0.1, max=20.0, metavar="M/S",
            help="Driver speed (m/s) [default: planner.speed = 3].",
        ),
    ] = None,
    laps: Annotated[
        int, typer.Option("--laps", "-n", min=1, max=100, metavar="N", help="Laps per track.")
    ] = 1,
    step: Annotated[
        int | None,
        typer.Option(
            "--step", min=0, max=10**6, metavar="K",
            help="Step of the extraction figure [default: chosen per map].",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", metavar="DIR", help="Output folder [default: results/extract_<time>]."
        ),
    ] = None,
    force: ForceOption = False,
    config: StudyConfigOption = None,
    set_: SetOption = None,
    seed: Annotated[
        int | None,
        typer.Option(
            "--seed", min=0, max=2**32 - 1, metavar="N",
            help="Run seed [default: simulator.seed].",
        ),
    ] = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Extract a local map from every scan of a slow centre-line lap (Table I, figures).

    Writes the per-scan statistics, Table I, the length-vs-curvature and extraction
    figures, the extraction timing and its accuracy against the true track.

    --config FILE may hold the sections vehicle, simulator, lidar, planner (the
    centreline-pp driver) and localmap; --set localmap.w_max=2.2 changes one value.
    """
    from lmrace.core.extraction import resolve_study_config, stats_rows
    from lmrace.core.results import write_study
    from lmrace.core.runs import prepare_folder

    cfg = resolve_study_config(config, set_ or [], seed=seed, speed=speed, laps=laps)
    circuits = [load_circuit(name, maps_dir) for name in parse_maps(maps)]
    out_dir = out or default_results_dir("extract")
    prepare_folder(out_dir, folder_mode(force, False), "", 0)

    done = {}

    def on_map(partial) -> None:  # every finished map is on disk before the next starts
        check_stop()
        write_study(partial, out_dir, [partial.maps[-1].name], sys.argv, status="running")
        done["study"] = partial
        check_stop()

    try:
        result = _study_with_progress(circuits, cfg, step, on_map)
    except BaseException as exc:
        if not caused_by_stop(exc):
            raise
        if "study" in done:
            write_study(done["study"], out_dir, False, sys.argv, status="interrupted")
        kept = len(done["study"].maps) if "study" in done else 0
        raise Interrupted(f"kept {kept} finished map(s) in {out_dir}") from None
    write_study(result, out_dir, False, sys.argv)  # the final run.yaml: status complete
    for study in result.maps:
        if study.note:
            err_console.print(f"[yellow]warning:[/] {study.note}", highlight=False)
        for log in study.laps:
            if log.status != "complete":
                err_console.print(
                    f"[yellow]warning:[/] {study.name} lap {log.lap}: the driver's lap ended "
                    f"with {log.status} after {log.progress:.1f} m",
                    highlight=False,
                )
    for table in _tables(result, stats_rows(result)):
        console.print(table)
    console.print(f"results: {out_dir}")


def register(app: typer.Typer) -> None:
    """Add ``lmrace extract`` to ``app``."""
    app.command("extract")(user_errors(extract))
