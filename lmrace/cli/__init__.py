"""The ``lmrace`` command line: a thin layer over :mod:`lmrace.core`.

Each command group lives in its own module and imports heavy libraries (scipy, numba,
matplotlib) inside the command, so ``lmrace --help`` answers quickly.
"""

from __future__ import annotations

from typing import Annotated

import typer

from lmrace import __version__

app = typer.Typer(
    name="lmrace",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Simulated F1TENTH racing on unmapped tracks with local maps.",
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"lmrace {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """Simulated F1TENTH racing on unmapped tracks with local maps."""


def _register_commands() -> None:
    from lmrace.cli import extract, race, raceline
    from lmrace.cli import maps as maps_cli

    app.add_typer(maps_cli.app, name="maps", help="Find, show, fetch and generate tracks.")
    for module in (race, extract, raceline):
        module.register(app)


_register_commands()


def main() -> None:
    """Console-script entry point: a usage error is one line and exit code 2, too."""
    import sys

    from typer.exceptions import Abort, TyperException

    from lmrace.cli.common import USER_ERROR_EXIT, fail

    if len(sys.argv) <= 1:  # no arguments: the help page, as Typer shows it
        app()
        return
    try:
        code = app(standalone_mode=False)
    except Abort:
        fail("aborted")
        sys.exit(USER_ERROR_EXIT)
    except TyperException as exc:  # usage errors: bad option values, unknown options
        fail(" ".join(exc.format_message().split()))
        sys.exit(USER_ERROR_EXIT)
    sys.exit(code if isinstance(code, int) else 0)
