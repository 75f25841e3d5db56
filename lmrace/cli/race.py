"""``lmrace race``, ``lmrace profile``, ``lmrace replay`` and ``lmrace planners``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from lmrace.cli.common import (
    ConfigOption,
    MapsDirOption,
    SetOption,
    check_out_dir,
    console,
    default_results_dir,
    err_console,
    load_circuit,
    progress_bar,
    user_errors,
)
from lmrace.errors import LmraceError

PROGRESS_EVERY = 25
"""Planner steps between progress-bar refreshes."""

PlannerOption = Annotated[
    str, typer.Option("--planner", "-p", help="Planner name (see `lmrace planners`).")
]
MapOption = Annotated[str, typer.Option("--map", "-m", help="Track name.")]
SeedOption = Annotated[
    int | None, typer.Option("--seed", help="Run seed (default: simulator.seed).")
]
OutOption = Annotated[Path | None, typer.Option("--out", help="Output folder.")]


def _race_with_progress(circuit, spec, config, laps, **kwargs):
    """:func:`~lmrace.core.experiment.run_race` under a progress bar (one tick a lap)."""
    from lmrace.core.experiment import run_race

    with progress_bar("laps") as progress:
        task = progress.add_task(f"{spec.name} on {circuit.name}", total=laps)
        count = {"n": 0}

        def on_step(lap: int, t: float) -> None:
            count["n"] += 1
            if count["n"] % PROGRESS_EVERY == 0:
                progress.update(
                    task, description=f"{spec.name} on {circuit.name}: lap {lap} t={t:5.1f} s"
                )

        def on_lap(log) -> None:
            progress.update(task, completed=log.lap + 1)

        return run_race(circuit, spec, config, laps, on_step=on_step, on_lap=on_lap, **kwargs)


def _lap_table(result):
    from rich.table import Table

    from lmrace.core.results import COMPUTE_COLUMNS, LAP_COLUMNS, METRIC_COLUMNS

    table = Table(title=f"{result.planner} on {result.map_name} (seed {result.seed})")
    columns = ("lap", "start s", "status", "time (s)", "mean v", "a_y p99", "ms/step", "counters")
    for col in columns:
        table.add_column(col, justify="left" if col in ("status", "counters") else "right")
    rows = result.lap_rows()
    styles = {"complete": "green", "crash": "red", "timeout": "yellow"}
    known = set(LAP_COLUMNS) | set(METRIC_COLUMNS) | set(COMPUTE_COLUMNS)
    for row in rows:
        counters = " ".join(f"{k}={v}" for k, v in row.items() if k not in known and v)
        table.add_row(
            str(row["lap"]),
            f"{row['start_s']:.1f}",
            f"[{styles[row['status']]}]{row['status']}[/]",
            f"{row['lap_time_s']:.2f}",
            f"{row['mean_speed']:.2f}",
            f"{row['lat_acc_p99_mps2']:.1f}",
            f"{row['compute_median_ms']:.2f}",
            counters or "-",
        )
    done = [r["lap_time_s"] for r in rows if r["status"] == "complete"]
    mean = f", mean lap time {sum(done) / len(done):.2f} s" if done else ""
    table.caption = (
        f"{len(done)}/{len(rows)} complete{mean}; a_y p99: lateral acceleration (m/s^2); "
        "ms/step: planner compute, median"
    )
    return table


def race(
    planner: PlannerOption,
    map_name: MapOption,
    laps: Annotated[int, typer.Option("--laps", "-n", min=1, help="Laps to race.")] = 5,
    seed: SeedOption = None,
    out: OutOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
    plots: Annotated[bool, typer.Option(help="Write a speed-coloured PNG of every lap.")] = True,
    compare_speed: Annotated[
        str | None,
        typer.Option(
            "--compare-speed",
            help="Also race this planner's lap 0 and plot both speeds against progress.",
        ),
    ] = None,
) -> None:
    """Race a planner for some laps on a track and write laps.csv, traces and PNGs."""
    from lmrace.core.experiment import resolve_config, shared_config
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.results import write_race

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
    out_dir = check_out_dir(out or default_results_dir(spec.name, circuit.name))
    result = _race_with_progress(circuit, spec, cfg, laps, snapshots=plots)
    write_race(result, out_dir, command=sys.argv)
    if plots:
        _lap_figures(result, circuit, out_dir)
    if other is not None:
        _speed_comparison(result, *other, circuit, out_dir)
    console.print(_lap_table(result))
    console.print(f"results: {out_dir}")


def _lap_figures(result, circuit, out_dir: Path) -> None:
    """``lap<k>.png`` for every lap and, for a planner with plan snapshots, ``local_plans.png``."""
    from lmrace.core.report.figures import plot_lap_plans, plot_speed_path
    from lmrace.core.simulator import T_V, T_X, T_Y

    for log in result.laps:
        tr = log.trace
        plot_speed_path(
            circuit.track,
            circuit.grid,
            tr[:, T_X],
            tr[:, T_Y],
            tr[:, T_V],
            out_dir / f"lap{log.lap}.png",
            title=f"{result.planner} on {circuit.name}, lap {log.lap}: {log.status} "
            f"{log.lap_time:.2f} s",
        )
    title = f"{result.planner} on {circuit.name}: local racing lines it planned"
    plot_lap_plans(result.laps[0], out_dir / "local_plans.png", title=title)


def _speed_comparison(result, spec, cfg, circuit, out_dir: Path) -> None:
    """Race ``spec`` for lap 0 and plot both planners' speeds against progress."""
    from lmrace.core.experiment import progress_and_speed, run_race
    from lmrace.core.report.figures import plot_speed_comparison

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
    out: OutOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Race one lap with per-component timers and write timing.csv."""
    from rich.table import Table

    from lmrace.core.experiment import resolve_config
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.results import write_race, write_timing
    from lmrace.core.timing import TIMING_COLUMNS, Timers

    spec = planner_spec(planner)
    cfg = resolve_config(spec, config, set_ or [], seed)
    circuit = load_circuit(map_name, maps_dir)
    out_dir = check_out_dir(out or default_results_dir("profile", spec.name, circuit.name))
    timers = Timers()
    result = _race_with_progress(circuit, spec, cfg, 1, timers=timers, sim_timers=timers)
    write_race(result, out_dir, kind="profile", command=sys.argv)
    rows = timers.summary()
    write_timing(rows, out_dir)
    table = Table(title=f"profile: {spec.name} on {circuit.name} (microseconds per call)")
    for c in TIMING_COLUMNS:
        table.add_column(c, justify="right" if c != "component" else "left")
    for r in rows:
        table.add_row(r["component"], str(r["calls"]), *[f"{r[c]:.1f}" for c in TIMING_COLUMNS[2:]])
    console.print(_lap_table(result))
    console.print(table)
    console.print(f"results: {out_dir}")


def replay(
    commands: Annotated[
        Path,
        typer.Argument(
            help="CSV whose header names steer_cmd and speed_cmd (other columns are ignored); "
            "one row per planner step, e.g. a lap trace of `lmrace race`."
        ),
    ],
    map_name: MapOption,
    start: Annotated[str, typer.Option("--start", help="Start pose X,Y,YAW (m, m, rad).")],
    out: Annotated[Path, typer.Option("--out", help="Trace CSV to write.")],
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
