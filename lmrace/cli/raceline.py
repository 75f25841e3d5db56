"""``lmrace raceline``: the global planner's offline raceline of one track, as files.

Computes the raceline with the ``global-two-stage`` planner's parameters (its defaults,
then ``--config`` and ``--set planner.KEY=V``)
and writes, under ``--out`` (default ``results/raceline_<map>_<timestamp>/``):

* ``<map>_raceline.csv``: the 7-column ``;``-separated format of the f1tenth racetracks
  collection — two comment lines (what it is, then the column names
  ``s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2``), one row per point every
  0.2 m; psi is the TUMFTM heading (0 = +y, counter-clockwise);
* ``<map>_raceline.png``: the path coloured by planned speed over the track's map.

Heavy libraries are imported inside the command.
"""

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
    folder_mode,
    load_circuit,
    user_errors,
)
from lmrace.errors import LmraceError

PLANNER = "global-two-stage"
"""The planner whose parameters the raceline uses."""

MapOption = Annotated[
    str, typer.Option("--map", "-m", metavar="TRACK", help="Track name, or its map .yaml.")
]
OutOption = Annotated[
    Path | None,
    typer.Option(
        "--out", metavar="DIR", help="Output folder [default: results/raceline_<map>_<time>]."
    ),
]


class RacelineFailedError(LmraceError):
    """The raceline optimisation found no solution on this track."""


def raceline(
    map_name: MapOption,
    out: OutOption = None,
    force: ForceOption = False,
    config: ConfigOption = None,
    set_: SetOption = None,
    maps_dir: MapsDirOption = None,
) -> None:
    """Compute a track's raceline and speed profile; write the CSV and a speed PNG."""
    import numpy as np
    from rich.table import Table

    from lmrace.core.experiment import resolve_config
    from lmrace.core.planners.registry import planner_spec
    from lmrace.core.report.figures import plot_speed_path
    from lmrace.core.results import run_document, write_raceline, write_run_yaml
    from lmrace.core.runs import prepare_folder
    from lmrace.core.trajopt import TrajoptError, compute_raceline

    spec = planner_spec(PLANNER)
    cfg = resolve_config(spec, config, set_ or [])
    params = cfg.planner.raceline_params()  # type: ignore[attr-defined]
    circuit = load_circuit(map_name, maps_dir)
    out_dir = out or default_results_dir("raceline", circuit.name)
    prepare_folder(out_dir, folder_mode(force, False), "", 0)
    try:
        line = compute_raceline(circuit.track, params, circuit.grid)
    except TrajoptError as exc:
        raise RacelineFailedError(f"no raceline on '{circuit.name}': {exc}") from None
    stem = "".join(c if c.isalnum() else "_" for c in circuit.name)
    mu = params.speed.mu
    title = (
        f"lmrace raceline of {circuit.name}: mu {mu:g}, v_max {params.speed.v_max:g} m/s, "
        f"length {line.length:.2f} m, planned lap {line.lap_time:.2f} s ({params.profile})"
    )
    csv_path = write_raceline(line, out_dir / f"{stem}_raceline.csv", title)
    closed_x = np.append(line.points[:, 0], line.points[0, 0])
    closed_y = np.append(line.points[:, 1], line.points[0, 1])
    closed_v = np.append(line.v, line.v[0])
    png_path = plot_speed_path(
        circuit.track,
        circuit.grid,
        closed_x,
        closed_y,
        closed_v,
        out_dir / f"{stem}_raceline.png",
        title=f"{circuit.name} raceline, mu {mu:g}: {line.lap_time:.2f} s",
    )
    write_run_yaml(
        out_dir,
        run_document("raceline", cfg, sys.argv, planner=PLANNER, map=circuit.name,
                     planned_lap_s=round(line.lap_time, 6), length_m=round(line.length, 6)),
    )  # fmt: skip
    res = line.result
    table = Table(title=f"raceline of {circuit.name}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("points", str(line.points.shape[0]))
    table.add_row("length (m)", f"{line.length:.2f}")
    table.add_row(f"planned lap, mu {mu:g} (s)", f"{line.lap_time:.2f}")
    table.add_row(
        "  periodic / author's open estimate (s)",
        f"{line.lap_time_closed:.2f} / {line.lap_time_open:.2f}",
    )
    table.add_row("speed range (m/s)", f"{line.v.min():.2f} - {line.v.max():.2f}")
    table.add_row("max |kappa| (1/m)", f"{np.abs(line.kappa).max():.3f}")
    if res is not None:
        table.add_row("offset range (m)", f"{res.alpha.min():+.2f} .. {res.alpha.max():+.2f}")
        table.add_row("linearisation error (1/m)", f"{res.linearisation_error:.3f}")
        table.add_row(f"QP solve, {res.backend} (s)", f"{res.solve_time:.3f}")
    console.print(table)
    console.print(f"raceline: {csv_path}")
    console.print(f"figure:   {png_path}")


def register(app: typer.Typer) -> None:
    """Add ``lmrace raceline`` to ``app``."""
    app.command("raceline")(user_errors(raceline))
