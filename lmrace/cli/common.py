"""Pieces every command shares: option types, exit codes, the error boundary, consoles.

Exit codes of every command: 0, it did what was asked; 1, the experiment ran but some laps
did not complete (crash or timeout; results written); 2, bad input (one line on stderr);
130, interrupted (Ctrl-C or SIGTERM; what finished is kept).
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from lmrace.errors import LmraceError
from lmrace.interrupts import caused_by_stop

INCOMPLETE_EXIT = 1
"""Exit code of a run in which some laps did not complete."""
USER_ERROR_EXIT = 2
"""Exit code of every error caused by user input."""
INTERRUPTED_EXIT = 130
"""Exit code of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT, the shell convention)."""

console = Console()
"""Tables and results (stdout)."""
err_console = Console(stderr=True)
"""Diagnostics and progress (stderr), so stdout stays machine-readable."""

MapsDirOption = Annotated[
    list[Path] | None,
    typer.Option(
        "--maps-dir", metavar="DIR", help="Folder to search for tracks first (repeatable)."
    ),
]
ConfigOption = Annotated[
    Path | None,
    typer.Option(
        "--config",
        metavar="FILE",
        help="YAML with vehicle/simulator/lidar/planner/planners sections, e.g. "
        "configs/paper.yaml.",
    ),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Override one value, e.g. planner.mu=0.7 (repeatable, applied last).",
    ),
]
ForceOption = Annotated[
    bool,
    typer.Option("--force", help="Replace the lmrace run already in the output folder."),
]
ResumeOption = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Keep the laps an identical earlier run finished in the output folder and race "
        "the rest.",
    ),
]

F = TypeVar("F", bound=Callable[..., Any])

RESULTS_DIR = Path("results")
"""Where commands write when ``--out`` is not given (relative to the current folder)."""


def default_results_dir(*parts: str) -> Path:
    """``results/<part>_<part>_..._<timestamp>/``, with other characters than letters,
    digits, ``-`` and ``_`` in the parts replaced by ``_``."""
    import datetime as dt

    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    safe = ["".join(c if c.isalnum() or c in "-_" else "_" for c in p) for p in parts]
    return RESULTS_DIR / "_".join([*safe, stamp])


def fail(message: str) -> typer.Exit:
    """Print ``error: message`` as one line on stderr and return the exit to raise."""
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(USER_ERROR_EXIT)


class Interrupted(Exception):
    """A command stopped by Ctrl-C or SIGTERM; the message says what was kept."""


@contextlib.contextmanager
def keeps_on_stop(kept: str) -> Iterator[None]:
    """Turn the stop (:func:`lmrace.interrupts.caused_by_stop`: Ctrl-C, SIGTERM, or an
    exception it surfaced as) inside the block into :class:`Interrupted` saying ``kept``."""
    try:
        yield
    except BaseException as exc:
        if not caused_by_stop(exc):
            raise
        raise Interrupted(kept) from None


_ANNOUNCED = {"done": False}


def announce_interrupt(detail: str = "") -> None:
    """Print the one line of a stopped run, ``interrupted[: detail]``, on stderr (once a
    process: the command's boundary says what was kept, the entry point only that it stopped;
    Typer turns a KeyboardInterrupt outside a command into exit 130 without a word)."""
    if _ANNOUNCED["done"]:
        return
    _ANNOUNCED["done"] = True
    message = f": {escape(detail)}" if detail else ""
    err_console.print(f"[bold yellow]interrupted[/]{message}", highlight=False, soft_wrap=True)


def user_errors(func: F) -> F:
    """The error boundary of a command: an :class:`LmraceError` (or an OSError) becomes one
    line and exit code 2; an interrupt one line and exit code 130."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (KeyboardInterrupt, Interrupted) as exc:
            announce_interrupt(str(exc) if isinstance(exc, Interrupted) else "")
            raise typer.Exit(INTERRUPTED_EXIT) from None
        except LmraceError as exc:
            raise fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
        except OSError as exc:  # a file that cannot be written or read, the disk full, ...
            where = f"{exc.filename}: " if exc.filename else ""
            raise fail(f"{where}{exc.strerror or exc}") from None

    return wrapper  # type: ignore[return-value]


def progress_bar(unit: str):
    """A transient Rich progress bar on stderr: spinner, description, bar, ``n/total unit``."""
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    return Progress(
        SpinnerColumn(),
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn(f"{{task.completed}}/{{task.total}} {unit}"),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    )


def folder_mode(force: bool, resume: bool) -> str:
    """``new``, ``force`` or ``resume`` from the two flags (both: an error)."""
    if force and resume:
        raise LmraceError("--force and --resume exclude each other")
    return "force" if force else "resume" if resume else "new"


def planner_names() -> str:
    """The registered planner names, comma-separated, read from the package metadata alone
    (no planner module is imported, so ``--help`` stays fast)."""
    from importlib.metadata import entry_points

    from lmrace.core.planners.registry import ENTRY_POINT_GROUP

    return ", ".join(sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)}))


ENV_MAPS = "LMRACE_MAPS"
"""Colon-separated (os.pathsep) folders searched after ``--maps-dir``."""
ENV_DATA_DIR = "LMRACE_DATA_DIR"
"""Data root; the track cache is ``$LMRACE_DATA_DIR/tracks``."""
CACHE_SUBDIR = "tracks"
"""The track cache inside the data root or the user cache folder."""
CWD_MAPS = "maps"
"""The ``./maps`` folder of the working directory."""


def default_cache_dir() -> Path:
    """The track cache: ``$LMRACE_DATA_DIR/tracks`` or the platform's user cache."""
    root = os.environ.get(ENV_DATA_DIR)
    if root:
        return Path(root).expanduser() / CACHE_SUBDIR
    from lmrace.core.paths import user_cache_dir

    return user_cache_dir(CACHE_SUBDIR)


def env_maps_dirs() -> list[Path]:
    """Folders named by ``$LMRACE_MAPS`` (empty entries ignored)."""
    return [Path(p) for p in os.environ.get(ENV_MAPS, "").split(os.pathsep) if p.strip()]


def track_folders(maps_dir: list[Path] | None, cache_dir: Path | None = None) -> list[Path]:
    """The search path of every command: --maps-dir, $LMRACE_MAPS, ./maps, bundled, cache.

    Raises:
        LmraceError: a ``--maps-dir`` that is not a folder.
    """
    from lmrace.core.maps import BUNDLED_MAPS_DIR, search_path

    for folder in maps_dir or []:
        if not Path(folder).expanduser().is_dir():
            raise LmraceError(f"--maps-dir {folder}: not a folder")
    return search_path(
        maps_dir or [],
        env_maps_dirs(),
        Path.cwd() / CWD_MAPS,
        BUNDLED_MAPS_DIR,
        cache_dir or default_cache_dir(),
    )


def load_circuit(name: str, maps_dir: list[Path] | None):
    """Find and load a track the way every command does: by name on the search path
    (incl. $LMRACE_MAPS), or by the path of its map ``.yaml``."""
    from lmrace.core.maps import load, load_file
    from lmrace.core.maps.layouts import yaml_stem

    path = Path(name).expanduser()
    if yaml_stem(path.name) is not None:
        if not path.is_file():
            raise LmraceError(f"--map {name}: no such file")
        return load_file(path)
    return load(name, track_folders(maps_dir))
