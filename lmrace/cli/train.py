"""``lmrace train``: train an end-to-end TD3 or SAC agent (needs the rl extra)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from lmrace.cli.common import (
    ConfigOption,
    ForceOption,
    MapsDirOption,
    SetOption,
    console,
    default_results_dir,
    err_console,
    folder_mode,
    load_circuit,
    user_errors,
)

PROGRESS_EVERY = 100
"""Environment steps between progress-bar refreshes."""
RATE_EPISODES = 20
"""Episodes behind the crash rate shown in the progress bar."""
LOG_EVERY = 5000
"""Environment steps between the plain progress lines written when stderr is not a terminal."""
MAX_STEPS = 10_000_000
"""Upper bound of --steps (the paper trains for 60k; 10M is days on a CPU)."""
MAX_SEED = 2**32 - 1


def train(
    algo: Annotated[str, typer.Option("--algo", metavar="ALGO", help="td3 or sac.")] = "td3",
    map_name: Annotated[
        str,
        typer.Option(
            "--map", "-m", metavar="TRACK", help="Training track (`lmrace maps list`) or its .yaml."
        ),
    ] = "gbr",
    steps: Annotated[
        int, typer.Option("--steps", min=1, max=MAX_STEPS, metavar="N", help="Environment steps.")
    ] = 60_000,
    seed: Annotated[
        int, typer.Option("--seed", min=0, max=MAX_SEED, metavar="N", help="Seed of the run.")
    ] = 12345,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            metavar="DIR",
            help="Output folder [default: results/train_<algo>_<map>_<time>].",
        ),
    ] = None,
    force: ForceOption = False,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
    plots: Annotated[bool, typer.Option(help="Write training.png.")] = True,
) -> None:
    """Train an agent with the TAL reward; write policy.zip, training.csv/png and run.yaml.

    Sections for --config/--set: env (observation, action, reward), algo (the algorithm's
    hyper-parameters), select (the kept policy: select.every=0 keeps the final one),
    vehicle, simulator, lidar. Race the result with
    `lmrace race --planner ALGO --set planner.model=OUT/policy.zip`.
    """
    from lmrace.core.rl import require_rl

    require_rl()
    from lmrace.core.rl.train import POLICY_FILE, load_settings, write_training
    from lmrace.core.rl.train import train as run_training
    from lmrace.core.runs import prepare_folder

    settings = load_settings(algo, steps, seed, config, set_ or [])
    circuit = load_circuit(map_name, maps_dir)
    out_dir = out or default_results_dir("train", algo, circuit.name)
    prepare_folder(out_dir, folder_mode(force, False), "", 0)  # before the training, not after
    result = _train_with_progress(run_training, circuit, settings)
    write_training(result, out_dir, command=sys.argv, figures=plots)
    console.print(_summary(result))
    console.print(f"results: {out_dir}")
    console.print(
        f"race it: lmrace race --planner {algo} --map {circuit.name} "
        f"--set planner.model={out_dir / POLICY_FILE}"
    )


def _train_with_progress(run_training, circuit, settings):
    """Run the training under a Rich progress bar on stderr."""
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[episodes]}"),
        console=err_console,
        transient=True,
    )
    statuses: list[str] = []
    returns: list[float] = []
    with progress:
        name = f"{settings.algo} on {circuit.name}"
        task = progress.add_task(name, total=settings.steps, episodes="")

        def on_step(n: int) -> None:
            if n % PROGRESS_EVERY == 0 or n == settings.steps:
                progress.update(task, completed=n)
            if not err_console.is_terminal and n % LOG_EVERY == 0:  # a log file: plain lines
                err_console.print(
                    f"{name}: {n}/{settings.steps} steps, {progress.tasks[0].fields['episodes']}",
                    highlight=False,
                )

        def on_episode(episode) -> None:
            statuses.append(episode.status)
            returns.append(episode.reward)
            recent = statuses[-RATE_EPISODES:]
            crash = 100.0 * recent.count("crash") / len(recent)
            text = (
                f"ep {len(statuses)} return {episode.reward:.1f} "
                f"laps {statuses.count('complete')} crash {crash:.0f}%"
            )
            progress.update(task, episodes=text)

        return run_training(circuit, settings, on_step=on_step, on_episode=on_episode)


def _summary(result):
    from rich.table import Table

    eps = result.episodes
    done = [e.lap_time_s for e in eps if e.status == "complete"]
    crashes = sum(e.status == "crash" for e in eps)
    s = result.settings
    table = Table(title=f"{s.algo} on {result.map_name} (seed {s.seed})")
    for col in ("steps", "episodes", "laps", "crashes", "best lap (s)", "last lap (s)", "wall (s)"):
        table.add_column(col, justify="right")
    picked = result.selected
    table.caption = (
        f"kept: the policy after {picked.step} steps ({picked.completed}/{len(picked.statuses)} "
        f"evaluation laps finished on {result.map_name})"
        if picked
        else "kept: the final policy"
    )
    table.add_row(
        str(s.steps),
        str(len(eps)),
        str(len(done)),
        str(crashes),
        f"{min(done):.2f}" if done else "-",
        f"{done[-1]:.2f}" if done else "-",
        f"{result.wall_s:.0f}",
    )
    return table


def register(app: typer.Typer) -> None:
    """Add ``lmrace train`` to ``app``."""
    app.command("train")(user_errors(train))
