"""``lmrace race``, ``lmrace profile``, ``lmrace replay`` and ``lmrace planners``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from lmrace.cli.common import (
    INCOMPLETE_EXIT,
    ConfigOption,
    ForceOption,
    Interrupted,
    MapsDirOption,
    ResumeOption,
    SetOption,
    console,
    default_results_dir,
    err_console,
    folder_mode,
    load_circuit,
    planner_names,
    progress_bar,
    user_errors,
)
from lmrace.core.timing import PROFILE_WARMUP
from lmrace.errors import LmraceError
from lmrace.interrupts import caused_by_stop, check_stop

PROGRESS_EVERY = 25
"""Planner steps between progress-bar refreshes."""
MAX_LAPS = 1000
"""Most laps one race may ask for."""
MAX_WARMUP = 10
"""Most untimed laps a profile may race first."""

PlannerOption = Annotated[
    str,
    typer.Option(
        "--planner", "-p", metavar="NAME", help=f"Planner: {planner_names()} (`lmrace planners`)."
    ),
]
MapOption = Annotated[
    str,
    typer.Option(
        "--map", "-m", metavar="TRACK", help="Track name (`lmrace maps list`), or its map .yaml."
    ),
]
SeedOption = Annotated[
    int | None,
    typer.Option(
        "--seed", min=0, max=2**32 - 1, metavar="N", help="Run seed [default: simulator.seed]."
    ),
]
LapsOption = Annotated[
    int, typer.Option("--laps", "-n", min=1, max=MAX_LAPS, metavar="N", help="Laps to race.")
]


def out_option(default: str) -> object:
    """The ``--out`` option, its default named in the help."""
    return typer.Option("--out", metavar="DIR", help=f"Output folder [default: {default}].")


def _race_with_progress(folder, circuit, spec, config, laps, mode, profile=False, **options):
    """:func:`~lmrace.core.experiment.race_into` (or ``profile_into``) under a progress
    bar (one tick a lap); an interrupt becomes :class:`Interrupted` saying what was kept."""
    from lmrace.core.experiment import RaceInterrupted, profile_into, race_into

    with progress_bar("laps") as progress:
        task = progress.add_task(f"{spec.name} on {circuit.name}", total=laps)
        count = {"n": 0}

        def on_step(lap: int, t: float) -> None:
            check_stop()
            count["n"] += 1
            if count["n"] % PROGRESS_EVERY == 0:
                progress.update(
                    task, description=f"{spec.name} on {circuit.name}: lap {lap} t={t:5.1f} s"
                )

        def on_lap(log) -> None:
            progress.update(task, completed=log.lap + 1)

        try:
            if profile:
                return profile_into(
                    folder, circuit, spec, config, mode, sys.argv, on_step=on_step,
                    on_lap=on_lap, is_stop=caused_by_stop, **options,
                )  # fmt: skip
            return race_into(
                folder, circuit, spec, config, laps, mode, on_step=on_step, on_lap=on_lap,
                command=sys.argv, is_stop=caused_by_stop, **options,
            )  # fmt: skip
        except RaceInterrupted as exc:
            raise Interrupted(str(exc)) from None


def _finish(outcome) -> None:
    """Print the lap table and where the results are; exit 1 if some laps did not complete."""
    console.print(_lap_table(outcome))
    console.print(f"results: {outcome.folder}")
    unfinished = outcome.unfinished_laps
    if unfinished:
        laps = ", ".join(f"{lap} ({status})" for lap, status in unfinished)
        err_console.print(f"[bold yellow]incomplete:[/] laps {laps}", highlight=False)
        raise typer.Exit(INCOMPLETE_EXIT)


def _lap_table(outcome):
    from rich.table import Table

    from lmrace.core.results import COMPUTE_COLUMNS, LAP_COLUMNS, METRIC_COLUMNS

    result = outcome.result
    table = Table(title=f"{result.planner} on {result.map_name} (seed {result.seed})")
    columns = ("lap", "start s", "status", "time (s)", "mean v", "a_y p99", "ms/step", "counters")
    for col in columns:
        table.add_column(col, justify="left" if col in ("status", "counters") else "right")
    rows = outcome.rows
    styles = {"complete": "green", "crash": "red", "timeout": "yellow"}
    known = set(LAP_COLUMNS) | set(METRIC_COLUMNS) | set(COMPUTE_COLUMNS)
    for row in rows:
        counters = " ".join(f"{k}={v}" for k, v in row.items() if k not in known and v)
        table.add_row(
            str(row["lap"]),
            _num(row["start_s"], 1),
            f"[{styles[str(row['status'])]}]{row['status']}[/]",
            _num(row["lap_time_s"], 2),
            _num(row["mean_speed"], 2),
            _num(row["lat_acc_p99_mps2"], 1),
            _num(row["compute_median_ms"], 2),
            counters or "-",
        )
    done = [float(r["lap_time_s"]) for r in rows if r["status"] == "complete"]
    mean = f", mean lap time {sum(done) / len(done):.2f} s" if done else ""
    kept = f"; laps 0-{outcome.kept - 1} kept from the earlier run" if outcome.kept else ""
    table.caption = (
        f"{len(done)}/{len(rows)} complete{mean}{kept}; a_y p99: lateral acceleration "
        "(m/s^2); ms/step: planner compute, median"
    )
    return table


def _num(value: object, digits: int) -> str:
    """A table cell of a number that may come back from laps.csv as text."""
    try:
        return f"{float(value):.{digits}f}"  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "-"


def race(
    planner: PlannerOption,
    map_name: MapOption,
    laps: LapsOption = 5,
    seed: SeedOption = None,
    out: Annotated[Path | None, out_option("results/<planner>_<map>_<time>")] = None,
    force: ForceOption = False,
    resume: ResumeOption = False,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
    plots: Annotated[bool, typer.Option(help="Write a speed-coloured PNG of every lap.")] = True,
    compare_speed: Annotated[
        str | None,
        typer.Option(
            "--compare-speed",
            metavar="NAME",
            help="Also race this planner's lap 0 and plot both speeds against progress.",
        ),
    ] = None,
) -> None:
    """Race a planner for some laps on a track; write laps.csv, traces and PNGs lap by lap.

    Exit codes: 0 every lap complete; 1 some laps crashed or timed out (results written);
    2 bad input; 130 interrupted (the finished laps are kept; --resume continues).
    """
    from lmrace.core.experiment import resolve_config, shared_config
    from lmrace.core.planners.registry import planner_spec

    mode = folder_mode(force, resume)
    spec = planner_spec(planner)
    cfg = resolve_config(spec, config, set_ or [], seed)
    other = None
    if compare_speed:
        other_spec = planner_spec(compare_speed)
        other_cfg, ignored = shared_config(other_spec, config, set_ or [], seed)
        for text in ignored:
            err_console.print(f"[yellow]note:[/] {other_spec.name} ignores --set {text}")
        other = (other_spec, other_cfg)
    circuit = load_circuit(map_name, maps_dir)
    out_dir = out or default_results_dir(spec.name, circuit.name)

    def after(result) -> None:
        check_stop()
        if plots and result.laps and result.laps[0].lap == 0:
            _plan_figure(result, circuit, out_dir)
        check_stop()
        if other is not None:
            _speed_comparison(result, *other, circuit, out_dir)
        check_stop()

    outcome = _race_with_progress(
        out_dir, circuit, spec, cfg, laps, mode,
        lap_figure=_lap_figure(spec.name, circuit) if plots else None,
        after=after, snapshots=plots,
    )  # fmt: skip
    _finish(outcome)


def _lap_figure(planner: str, circuit):
    """The writer of ``lap<k>.png``: the lap's path coloured by speed over the map."""
    from lmrace.core.report.figures import plot_speed_path
    from lmrace.core.simulator import T_V, T_X, T_Y

    def write(log, path: Path) -> None:
        check_stop()
        tr = log.trace
        plot_speed_path(
            circuit.track, circuit.grid, tr[:, T_X], tr[:, T_Y], tr[:, T_V], path,
            title=f"{planner} on {circuit.name}, lap {log.lap}: {log.status} "
            f"{log.lap_time:.2f} s",
        )  # fmt: skip
        check_stop()

    return write


def _plan_figure(result, circuit, out_dir: Path) -> None:
    """``local_plans.npz`` and ``.png`` for a planner with plan snapshots (two plans it
    made during lap 0), or ``localisation.png`` for a particle filter's snapshots."""
    from lmrace.core.report.figures import plan_panels, plot_local_plans, save_plan_panels
    from lmrace.core.report.localisation import write_localisation_figure

    if write_localisation_figure(result, circuit, out_dir) is not None:
        return  # the snapshots are a particle filter's (planner.localisation: pf)
    panels = plan_panels(result.laps[0])
    if panels:
        save_plan_panels(panels, out_dir / "local_plans.npz")
        title = f"{result.planner} on {circuit.name}: local racing lines it planned"
        plot_local_plans(panels, out_dir / "local_plans.png", title=title)


def _speed_comparison(result, spec, cfg, circuit, out_dir: Path) -> None:
    """Race ``spec`` for lap 0 and plot both planners' speeds against progress."""
    from lmrace.core.experiment import progress_and_speed, run_race
    from lmrace.core.report.figures import plot_speed_comparison

    if not result.laps or result.laps[0].lap != 0:
        return  # lap 0 was kept from an earlier run: its trace is on disk, not in memory
    theirs = run_race(circuit, spec, cfg, 1).laps[0]
    mine = result.laps[0]
    length = circuit.track.length
    series = {
        f"{result.planner} ({mine.lap_time:.2f} s)": progress_and_speed(mine, length),
        f"{spec.name} ({theirs.lap_time:.2f} s)": progress_and_speed(theirs, length),
    }
    plot_speed_comparison(
        series, out_dir / "speed_comparison.png", title=f"lap 0 on {circuit.name}"
    )


def profile(
    planner: PlannerOption,
    map_name: MapOption,
    seed: SeedOption = None,
    warmup: Annotated[
        int,
        typer.Option(
            "--warmup", min=0, max=MAX_WARMUP, metavar="N",
            help="Untimed laps raced first, so the timed lap measures the planner in steady "
            "state (0: the first lap of a cold process, start-up included).",
        ),
    ] = PROFILE_WARMUP,
    out: Annotated[Path | None, out_option("results/profile_<planner>_<map>_<time>")] = None,
    force: ForceOption = False,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Race one lap with per-component timers and write timing.csv (microseconds per call).

    Components: the simulator's (scan, dynamics, collision, progress, sim_step), the whole
    planner step (planner_total) and the planner's own sections (perception, planning,
    localisation). The warm-up laps run every code path once first (imports, compiled
    kernels loaded from their cache, first-call set-up).
    """
    from rich.table import Table

    from lmrace.core.experiment import resolve_config
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.timing import TIMING_COLUMNS

    mode = folder_mode(force, False)
    spec = planner_spec(planner)
    cfg = resolve_config(spec, config, set_ or [], seed)
    circuit = load_circuit(map_name, maps_dir)
    out_dir = out or default_results_dir("profile", spec.name, circuit.name)
    outcome, timers = _race_with_progress(
        out_dir, circuit, spec, cfg, 1, mode, profile=True, warmup=warmup
    )
    rows = timers.summary()
    table = Table(title=f"profile: {spec.name} on {circuit.name} (microseconds per call)")
    for c in TIMING_COLUMNS:
        table.add_column(c, justify="right" if c != "component" else "left")
    for r in rows:
        table.add_row(r["component"], str(r["calls"]), *[f"{r[c]:.1f}" for c in TIMING_COLUMNS[2:]])
    console.print(table)
    _finish(outcome)


def replay(
    commands: Annotated[
        Path,
        typer.Argument(
            metavar="COMMANDS",
            help="CSV whose header names steer_cmd and speed_cmd (other columns are ignored); "
            "one row per planner step, held for simulator.substeps dynamics steps, e.g. a lap "
            "trace of `lmrace race`.",
        ),
    ],
    map_name: MapOption,
    start: Annotated[
        str, typer.Option("--start", metavar="X,Y,YAW", help="Start pose (m, m, rad).")
    ],
    out: Annotated[Path, typer.Option("--out", metavar="FILE", help="Trace CSV to write.")],
    walls: Annotated[
        bool, typer.Option("--walls/--no-walls", help="Stop at the first collision.")
    ] = True,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Replay a command log through the vehicle model; write the state after every dynamics step."""
    import numpy as np

    from lmrace.core.config import PlannerConfig, load_run_config
    from lmrace.core.io import write_text_atomic
    from lmrace.core.replay import read_commands, replay_csv_text, replay_with_walls

    try:
        pose = np.array([float(v) for v in start.split(",")])
    except ValueError:
        raise LmraceError(f"--start '{start}' is not X,Y,YAW") from None
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise LmraceError(f"--start '{start}' is not X,Y,YAW")
    cmds = read_commands(commands)
    cfg = load_run_config(PlannerConfig, config, set_ or [])
    circuit = load_circuit(map_name, maps_dir)
    states, collision = replay_with_walls(cmds, pose, cfg, circuit.grid, stop_at_wall=walls)
    write_text_atomic(out, replay_csv_text(states, collision, cfg.simulator.dt))
    hit = f", collision at step {int(np.argmax(collision))}" if collision.any() else ""
    console.print(f"{states.shape[0]} states written to {out}{hit}")


def planners() -> None:
    """List the registered planners (lmrace's and those of other installed packages)."""
    from rich.table import Table

    from lmrace.core.planners.registry import planner_registry, registry_problems

    table = Table(title="planners")
    table.add_column("name")
    table.add_column("input")
    table.add_column("description")
    for name, spec in sorted(planner_registry().items()):
        table.add_row(name, "track + pose" if spec.needs_map else "scan + odometry", spec.summary)
    console.print(table)
    for line in registry_problems():
        err_console.print(f"[yellow]not loaded:[/] {line}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the commands of this module to ``app``."""
    app.command("race")(user_errors(race))
    app.command("profile")(user_errors(profile))
    app.command("replay")(user_errors(replay))
    app.command("planners")(user_errors(planners))
