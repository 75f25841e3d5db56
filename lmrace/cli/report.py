"""``lmrace report``, ``lmrace sweep`` and ``lmrace reproduce``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from lmrace.cli.common import (
    INCOMPLETE_EXIT,
    ConfigOption,
    MapsDirOption,
    SetOption,
    console,
    default_results_dir,
    err_console,
    keeps_on_stop,
    track_folders,
    user_errors,
)
from lmrace.errors import LmraceError
from lmrace.interrupts import check_stop

MAX_JOBS = 256
"""Most worker processes one command may ask for."""
MAX_SEEDS = 10_000
"""Most seeds one sweep may ask for."""

JobsOption = Annotated[
    int,
    typer.Option("--jobs", "-j", min=1, max=MAX_JOBS, metavar="N",
                 help="Worker processes on this machine (joblib)."),
]  # fmt: skip
DaskOption = Annotated[
    str | None,
    typer.Option("--dask", metavar="ADDRESS",
                 help="Run the runs on a dask.distributed scheduler, e.g. tcp://host:8786 "
                      "(needs the cluster extra); replaces --jobs."),
]  # fmt: skip


def _grid_progress(total: int, what: str):
    """A progress bar over runs with completed / failed counts and the time left."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs, {task.fields[failed]} failed"),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
    )
    task = progress.add_task(what, total=total, failed=0)
    failed = {"n": 0}

    def on_done(record) -> None:
        check_stop()
        failed["n"] += bool(record.error)
        progress.update(task, advance=1, failed=failed["n"])

    return progress, on_done


def report(
    results: Annotated[
        list[Path],
        typer.Argument(
            metavar="RESULTS...",
            help="Run folders, or folders holding run folders (searched below).",
        ),
    ],  # fmt: skip
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", metavar="DIR", help="Report folder [default: results/report_<time>]."
        ),
    ] = None,  # fmt: skip
    readme: Annotated[
        Path | None,
        typer.Option(
            "--readme",
            metavar="FILE",
            help="Also rewrite the results table between the report markers of this README.",
        ),
    ] = None,  # fmt: skip
) -> None:
    """Write report.md and its figures from run folders (nothing is raced).

    Tables: the paper's Table II and Table I, each lmrace number beside the paper's for the
    same planner and friction; the % difference from the local two-stage planner; every
    planner's lateral acceleration, smoothness and compute. Figures: normalised lap
    times, trajectories, speed profiles, computation, local racing lines, aggressiveness.
    """
    from lmrace.core.report.build import readme_table, update_readme, write_report

    out_dir = out or default_results_dir("report")
    built = write_report(results, out_dir)
    if readme is not None:
        if built.summary is None:
            raise LmraceError("--readme: the results hold no race to tabulate")
        try:
            update_readme(readme, readme_table(built.summary, sources=built.sources))
        except ValueError as exc:
            raise LmraceError(str(exc)) from None
    for line in built.absent:
        err_console.print(f"[yellow]absent:[/] {line}", highlight=False, soft_wrap=True)
    console.print(f"report: {built.files[0]} ({len(built.files) - 1} more files)")


def sweep(
    planner: Annotated[str, typer.Option("--planner", "-p", metavar="NAME", help="Planner.")],
    maps: Annotated[str, typer.Option("--maps", metavar="A,B,...", help="Comma-separated tracks.")],
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="KEY=LO:HI:STEP|KEY=A,B",
            help="A swept parameter, e.g. planner.mu=0.5:0.8:0.05 or "
            "lidar.noise_std=0,0.01 (repeatable: the runs are the product).",
        ),
    ] = None,  # fmt: skip
    seeds: Annotated[
        int,
        typer.Option(
            "--seeds",
            min=1,
            max=MAX_SEEDS,
            metavar="N",
            help="Seeds per setting, spawned from --seed.",
        ),
    ] = 1,  # fmt: skip
    seed: Annotated[
        int,
        typer.Option(
            "--seed",
            min=0,
            max=2**32 - 1,
            metavar="N",
            help="The SeedSequence the run seeds are spawned from.",
        ),
    ] = 12345,  # fmt: skip
    laps: Annotated[
        int, typer.Option("--laps", "-n", min=1, max=1000, metavar="N", help="Laps per run.")
    ] = 5,
    out: Annotated[
        Path | None,
        typer.Option("--out", metavar="DIR", help="Sweep folder [default: results/sweep_<time>]."),
    ] = None,  # fmt: skip
    jobs: JobsOption = 1,
    dask: DaskOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Race a planner over a grid of parameters x tracks x seeds; write summary.csv and
    figures (lap time and completion against each swept parameter).

    Every run writes its own folder under DIR/runs (a finished identical run is reused, so
    an interrupted sweep continues where it stopped).
    """
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.report.sweep import write_sweep
    from lmrace.core.sweep import parse_grid, run_grid, summary_rows, sweep_requests, sweep_seeds

    planner_spec(planner)  # an unknown name fails before any run
    grids = [parse_grid(text) for text in grid or []]
    names = [m.strip() for m in maps.split(",") if m.strip()]
    if not names:
        raise LmraceError(f"--maps '{maps}' names no track")
    folders = track_folders(maps_dir)
    out_dir = out or default_results_dir("sweep", planner)
    requests = sweep_requests(
        planner, names, grids, sweep_seeds(seed, seeds), laps, tuple(set_ or ()),
        str(config.resolve()) if config else None,
    )  # fmt: skip
    progress, on_done = _grid_progress(len(requests), f"sweep {planner}")
    with keeps_on_stop(f"finished runs are in {out_dir / 'runs'} (run again to continue)"):
        with progress:
            records = run_grid(requests, folders, out_dir / "runs", jobs, dask, on_done, sys.argv)
    written = write_sweep(summary_rows(records, grids), grids, out_dir)
    failed = [r for r in records if r.error]
    for record in failed[:5]:
        err_console.print(f"[red]failed:[/] {record.request.folder_name()}: {record.error}",
                          highlight=False, soft_wrap=True)  # fmt: skip
    console.print(f"{len(records)} runs, {len(failed)} failed: {written[0]}")
    if failed or any(r.completed < r.laps for r in records):
        raise typer.Exit(INCOMPLETE_EXIT)


def reproduce(
    out: Annotated[
        Path, typer.Option("--out", metavar="DIR", help="Where every run and the report go.")
    ] = Path("results/reproduce"),
    laps: Annotated[
        int | None,
        typer.Option(
            "--laps",
            "-n",
            min=1,
            max=1000,
            metavar="N",
            help="Laps per race [default: the definition's, 5].",
        ),
    ] = None,  # fmt: skip
    experiment: Annotated[
        Path, typer.Option("--experiment", metavar="FILE", help="The experiment definition.")
    ] = Path("configs/experiments/paper.yaml"),
    jobs: JobsOption = 1,
    dask: DaskOption = None,
    skip_train: Annotated[
        bool,
        typer.Option(
            "--skip-train",
            help="Do not train the learning agents (race policies trained before, if any).",
        ),
    ] = False,  # fmt: skip
    maps_dir: MapsDirOption = None,
) -> None:
    """Run the paper's whole evaluation (races, Table I, profiles, agents) and report it.

    Resumable: a run whose folder already holds the identical finished run is not run
    again, so running it twice only re-writes the report.
    """
    from lmrace.core.reproduce import load_plan
    from lmrace.core.reproduce import reproduce as run_all

    if not experiment.is_file():
        raise LmraceError(f"--experiment {experiment}: no such file (run from the repository, "
                          "or give the path of configs/experiments/paper.yaml)")  # fmt: skip
    plan = load_plan(experiment, laps)
    progress, on_done = _grid_progress(len(plan.races), "reproduce: races")

    def notify(message: str) -> None:
        check_stop()
        progress.console.print(f"[dim]{message}[/]", highlight=False)

    with keeps_on_stop(f"finished runs are kept in {out} (run again to continue)"), progress:
        outcome = run_all(plan, out, track_folders(maps_dir), jobs, dask, skip_train,
                          notify, on_done, sys.argv)  # fmt: skip
    for line in outcome.skipped:
        err_console.print(f"[yellow]skipped:[/] {line}", highlight=False, soft_wrap=True)
    failed = [r for r in outcome.records if r.error]
    for record in failed:
        err_console.print(f"[red]failed:[/] {record.request.folder_name()}: {record.error}",
                          highlight=False, soft_wrap=True)  # fmt: skip
    console.print(f"report: {outcome.report / 'report.md'}")


def frontier(
    planner: Annotated[
        list[str],
        typer.Option("--planner", "-p", metavar="NAME",
                     help="Planner (repeatable): its aggressiveness knob is swept."),
    ],  # fmt: skip
    maps: Annotated[
        str, typer.Option("--maps", metavar="A,B,...", help="Comma-separated tracks.")
    ] = "aut,esp,gbr",
    road_mu: Annotated[
        list[float] | None,
        typer.Option("--road-mu", min=0.1, max=2.0, metavar="MU",
                     help="Road friction with saturating tyres (repeatable) [default: 0.7]."),
    ] = None,  # fmt: skip
    values: Annotated[
        str | None,
        typer.Option("--values", metavar="A,B,...",
                     help="Settings of the knob to try [default: the planner's own list]."),
    ] = None,  # fmt: skip
    seeds: Annotated[
        int, typer.Option("--seeds", min=1, max=MAX_SEEDS, metavar="N", help="Seeds per setting.")
    ] = 5,
    laps: Annotated[
        int, typer.Option("--laps", "-n", min=1, max=1000, metavar="N", help="Laps per run.")
    ] = 5,
    out: Annotated[
        Path | None,
        typer.Option("--out", metavar="DIR", help="Folder [default: results/frontier_<time>]."),
    ] = None,  # fmt: skip
    jobs: JobsOption = 1,
    dask: DaskOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Each planner's best safe setting on physical friction (saturating tyres).

    For every road friction, sweeps each planner's aggressiveness knob (the friction its
    speed profile assumes; FTG's lateral acceleration; a learned policy's speed scale) over
    tracks x seeds x laps and reports the fastest setting that completes every lap, with its
    lateral acceleration and the gap to the physical limit (the raceline's planned lap at
    the road friction).
    """
    from lmrace.core.frontier import KNOBS, best_settings, frontier_requests, physical_limit
    from lmrace.core.maps import load
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.report.frontier import write_frontier
    from lmrace.core.sweep import run_grid, summary_rows

    names = [m.strip() for m in maps.split(",") if m.strip()]
    for name in planner:
        planner_spec(name)
        if name not in KNOBS:
            raise LmraceError(f"--planner {name}: no aggressiveness knob known for it")
    folders = track_folders(maps_dir)
    limits = {}
    mus = road_mu or [0.7]
    for mu in mus:
        for m in names:
            circuit = load(m, folders)
            limits[(m, mu)] = physical_limit(circuit.track, mu, grid=circuit.grid)
    out_dir = out or default_results_dir("frontier")
    plan = []
    for mu in mus:
        for name in planner:
            given = values.split(",") if values else None
            keys, requests = frontier_requests(name, names, mu, given, seeds, laps,
                                               overrides=tuple(set_ or ()))  # fmt: skip
            plan.append((mu, name, keys, requests))
    total = sum(len(r) for *_, r in plan)
    progress, on_done = _grid_progress(total, "frontier")
    results = []
    with keeps_on_stop(f"finished runs are in {out_dir / 'runs'} (run again to continue)"):
        with progress:
            for mu, name, keys, requests in plan:
                root = out_dir / "runs" / f"road{mu:g}"
                records = run_grid(requests, folders, root, jobs, dask, on_done, sys.argv)
                rows = summary_rows(records, [(key, []) for key in keys])
                results.append((mu, name, keys, rows, best_settings(rows, keys)))
    written = write_frontier(results, limits, out_dir)
    console.print(f"frontier: {written[0]}")


def register(app: typer.Typer) -> None:
    """Add ``report``, ``sweep``, ``frontier`` and ``reproduce`` to ``app``."""
    app.command("report")(user_errors(report))
    app.command("sweep")(user_errors(sweep))
    app.command("frontier")(user_errors(frontier))
    app.command("reproduce")(user_errors(reproduce))
