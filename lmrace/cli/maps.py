"""``lmrace maps``: list, show, fetch and generate tracks.

Where tracks are searched, in order: ``--maps-dir`` (repeatable), ``$LMRACE_MAPS``
(colon-separated), ``./maps``, the tracks bundled in the package, the track cache.
The cache is ``--cache-dir``, else ``$LMRACE_DATA_DIR/tracks``, else the user cache
(``platformdirs.user_cache_dir("lmrace")/tracks``). Only ``maps fetch`` uses the network;
its base URL can be replaced with ``$LMRACE_FETCH_URL`` (a pattern with ``{repository}``,
``{commit}`` and ``{path}``, e.g. a mirror).

Every command builds that search path with :func:`lmrace.cli.common.track_folders`.
The heavy libraries (scipy, matplotlib, pooch) are imported inside the commands.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from lmrace.cli.common import (
    CWD_MAPS,
    RESULTS_DIR,
    MapsDirOption,
    console,
    default_cache_dir,
    err_console,
    track_folders,
    user_errors,
)

if TYPE_CHECKING:
    from lmrace.core.maps import CatalogueFile

ENV_FETCH_URL = "LMRACE_FETCH_URL"
"""Replaces the download URL pattern of ``maps fetch``."""
DEFAULT_SHOW_DIR = RESULTS_DIR / "maps"
"""Where ``maps show`` writes ``NAME.png`` by default."""
DEFAULT_GENERATE_DIR = Path(CWD_MAPS)
"""Where ``maps generate`` writes by default (``./maps``, searched by every command)."""
SHOW_DPI = 150
MAX_DPI = 600
"""Highest ``maps show --dpi``: a figure of about 5000 x 6000 pixels."""
MAX_TIMEOUT = 600.0
"""Longest ``maps fetch --timeout`` (s)."""

app = typer.Typer(
    name="maps",
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Find, show, fetch and generate tracks.",
)

CacheDirOption = Annotated[
    Path | None,
    typer.Option(
        "--cache-dir",
        help="Track cache folder (default $LMRACE_DATA_DIR/tracks, else the user cache).",
        show_default=False,
    ),
]


def _display_folder(folder: Path) -> str:
    """``folder`` relative to the working directory when inside it, else absolute."""
    try:
        return str(folder.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(folder)


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


@app.command("list")
@user_errors
def list_command(maps_dir: MapsDirOption = None, cache_dir: CacheDirOption = None) -> None:
    """List every track lmrace can find or fetch: name, where, length, widths, direction."""
    from rich.markup import escape
    from rich.table import Table

    from lmrace.core.maps import list_tracks

    rows = list_tracks(track_folders(maps_dir, cache_dir))
    table = Table(title="tracks", title_justify="left")
    table.add_column("name", no_wrap=True)
    table.add_column("where", no_wrap=True)
    table.add_column("length m", justify="right", no_wrap=True)
    table.add_column("width m", justify="right", no_wrap=True)
    table.add_column("dir", no_wrap=True)
    table.add_column("folder", overflow="fold")
    for row in rows:
        if row.width_min is None:
            width = "-"
        elif round(row.width_min, 2) == round(row.width_max or 0.0, 2):
            width = f"{row.width_min:.2f}"
        else:
            width = f"{row.width_min:.2f}-{row.width_max:.2f}"
        direction = "-" if row.clockwise is None else ("cw" if row.clockwise else "ccw")
        folder = "" if row.source is None else _display_folder(row.source.yaml_path.parent)
        length = "unreadable" if row.error else _fmt(row.length)
        table.add_row(row.name, row.where, length, width, direction, folder)
    console.print(table)
    for row in rows:
        if row.error:
            err_console.print(
                f"[yellow]warning:[/] {escape(row.error)}", highlight=False, soft_wrap=True
            )


@app.command("show")
@user_errors
def show_command(
    name: Annotated[str, typer.Argument(help="Track name (see `lmrace maps list`).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="PNG to write (default results/maps/NAME.png)."),
    ] = None,
    dpi: Annotated[
        int, typer.Option(help="Resolution of the PNG (dots per inch).", min=30, max=MAX_DPI)
    ] = SHOW_DPI,
    maps_dir: MapsDirOption = None,
    cache_dir: CacheDirOption = None,
) -> None:
    """Draw a track: occupancy image, centre line, boundaries, start pose and direction."""
    import matplotlib

    matplotlib.use("Agg")
    from lmrace.core.io import save_figure_atomic
    from lmrace.core.maps import find_track, load_circuit
    from lmrace.core.report.maps import circuit_figure
    from lmrace.errors import LmraceError

    circuit = load_circuit(find_track(name, track_folders(maps_dir, cache_dir)))
    target = out if out is not None else DEFAULT_SHOW_DIR / f"{circuit.name}.png"
    figure = circuit_figure(circuit)
    formats = figure.canvas.get_supported_filetypes()
    suffix = target.suffix.lstrip(".").lower()
    if suffix not in formats:
        raise LmraceError(
            f"cannot write {target}: the file name must end with one of "
            + ", ".join(f".{f}" for f in sorted(formats))
        )
    try:
        save_figure_atomic(figure, target, dpi=dpi)
    except OSError as exc:
        raise LmraceError(f"cannot write {target} ({exc.strerror or exc})") from None
    track = circuit.track
    console.print(
        f"{circuit.name}: {track.length:.1f} m, "
        f"{'clockwise' if track.clockwise else 'counter-clockwise'}, from "
        f"{circuit.source.yaml_path.parent} -> wrote {target}",
        highlight=False,
        soft_wrap=True,
    )


@app.command("fetch")
@user_errors
def fetch_command(
    names: Annotated[
        list[str] | None, typer.Argument(help="Catalogue track names (see `maps list`).")
    ] = None,
    all_: Annotated[bool, typer.Option("--all", help="Fetch every catalogue track.")] = False,
    cache_dir: CacheDirOption = None,
    timeout: Annotated[
        float | None,
        typer.Option(
            help="Seconds to wait for the server (default 30).",
            show_default=False,
            min=0.1,
            max=MAX_TIMEOUT,
        ),
    ] = None,
) -> None:
    """Download tracks from their public sources into the cache (sha256 verified)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from lmrace.core.maps import DEFAULT_BASE_URL, DEFAULT_TIMEOUT, fetch, load_catalogue
    from lmrace.errors import LmraceError

    catalogue = load_catalogue()
    if all_ and names:
        raise LmraceError("give track names or --all, not both")
    wanted = catalogue.names() if all_ else list(names or [])
    if not wanted:
        raise LmraceError("name the tracks to fetch (see `lmrace maps list`) or use --all")
    cache = cache_dir or default_cache_dir()
    base_url = os.environ.get(ENV_FETCH_URL) or DEFAULT_BASE_URL
    total = sum(len(catalogue.files_for(n)) for n in wanted)
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    ) as progress:
        task = progress.add_task("fetching", total=total)

        def report(item: CatalogueFile, event: str) -> None:
            if event in ("cached", "downloaded"):
                progress.update(task, advance=1, description=f"{item.track}: {event}")

        sources = fetch(
            wanted,
            cache,
            base_url,
            timeout or DEFAULT_TIMEOUT,
            catalogue=catalogue,
            progress=report,
        )
    for source in sources:
        console.print(f"{source.name}: {source.yaml_path.parent}", highlight=False, soft_wrap=True)


@app.command("generate")
@user_errors
def generate_command(
    name: Annotated[
        str | None, typer.Argument(help="Name of the new track (a file stem).", show_default=False)
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option(
            "--seed", "-s", help="Random seed (same seed, same track).", show_default=False
        ),
    ] = None,
    length: Annotated[
        float | None,
        typer.Option(
            help="Centre-line length in m (default 100).", show_default=False, min=20, max=2000
        ),
    ] = None,
    width: Annotated[
        float | None,
        typer.Option(help="Track width in m (default 2).", show_default=False, min=0.5, max=10),
    ] = None,
    resolution: Annotated[
        float | None,
        typer.Option(
            help="Map resolution in m/pixel (default 0.05).",
            show_default=False,
            min=0.01,
            max=1.0,
        ),
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option(
            "--recipe",
            help="A NAME.recipe.yaml giving the name, seed, length, width and resolution "
            "(instead of NAME and the options): remakes that track exactly.",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Folder to write NAME.yaml/.png/_centerline.csv "
            "(default ./maps; with --recipe, the recipe's folder).",
            show_default=False,
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
) -> None:
    """Generate a smooth, closed, non-self-intersecting track in the paper layout, from
    NAME and --seed or from a recipe file (maps/README.md)."""
    from lmrace.core.maps import load_track, read_recipe, write_track
    from lmrace.errors import LmraceError

    given = {"length": length, "width": width, "resolution": resolution}
    options = {key: value for key, value in given.items() if value is not None}
    if recipe is not None:
        if name is not None or seed is not None or options:
            raise LmraceError(
                "--recipe gives the name, seed, length, width and resolution: "
                "give none of them with it"
            )
        made = read_recipe(recipe)
        name = made.name
        folder = out if out is not None else recipe.parent
        source = write_track(
            folder, name, made.seed, made.length, made.width, made.resolution, overwrite=force
        )
    elif name is None or seed is None:
        raise LmraceError("give the track NAME and --seed, or --recipe FILE")
    else:
        folder = out if out is not None else DEFAULT_GENERATE_DIR
        source = write_track(folder, name, seed, overwrite=force, **options)
    track = load_track(source)
    radius = 1.0 / float(abs(track.curvature).max())
    console.print(
        f"{name}: {track.length:.1f} m, {'cw' if track.clockwise else 'ccw'}, "
        f"min radius {radius:.2f} m -> {source.yaml_path}, {source.centerline_path}",
        highlight=False,
        soft_wrap=True,
    )
