"""The ``lmrace`` command line: a thin layer over :mod:`lmrace.core`.

Each command group lives in its own module and imports heavy libraries (scipy, numba,
matplotlib) inside the command, so ``lmrace --help`` answers quickly.
"""

from __future__ import annotations

import sys
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from lmrace import __version__


class LmraceGroup(TyperGroup):
    """The root command: a usage error (bad option value, unknown option, a value out of
    its range) is one line and exit code 2 however lmrace is invoked (console script,
    ``python -m lmrace``, a test's CliRunner), like every other user error."""

    def main(self, *args: Any, standalone_mode: bool = True, **kwargs: Any) -> Any:
        from typer.exceptions import Abort, TyperException

        from lmrace.cli.common import USER_ERROR_EXIT, fail

        given = args[0] if args else kwargs.get("args")
        if not standalone_mode or not (sys.argv[1:] if given is None else given):
            # no arguments: the help page, as Typer shows it
            return super().main(*args, standalone_mode=standalone_mode, **kwargs)
        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except Abort:
            fail("aborted")
            sys.exit(USER_ERROR_EXIT)
        except TyperException as exc:  # usage errors: bad option values, unknown options
            fail(" ".join(exc.format_message().split()))
            sys.exit(USER_ERROR_EXIT)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    name="lmrace",
    cls=LmraceGroup,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    rich_markup_mode=None,  # help text as written: "[default: 5]" must not be read as markup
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
    from lmrace.cli import extract, race, raceline, report, train
    from lmrace.cli import maps as maps_cli

    app.add_typer(maps_cli.app, name="maps", help="Find, show, fetch and generate tracks.")
    for module in (race, extract, raceline, report, train):
        module.register(app)


_register_commands()


def main() -> None:
    """Console-script entry point (:mod:`lmrace.entry` calls it after installing the
    signal handlers).

    SIGINT and SIGTERM stop a run (it keeps what finished; exit 130, at once: the process
    does not wait for the interpreter's teardown): see :mod:`lmrace.interrupts`. Library
    warnings are silenced unless Python was asked to show them (``-W``, ``PYTHONWARNINGS``).
    """
    import os
    import warnings

    from lmrace import interrupts
    from lmrace.cli.common import INTERRUPTED_EXIT, announce_interrupt

    interrupts.install()
    if not sys.warnoptions:
        warnings.simplefilter("ignore")
    try:
        try:
            app()
        finally:
            interrupts.finish()  # the work is done: the exit itself is not interrupted
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 0
    except KeyboardInterrupt:  # outside a command (while importing, parsing, ...)
        code = INTERRUPTED_EXIT
    except Exception as exc:
        if not interrupts.caused_by_stop(exc):  # e.g. a compiled module's ImportError
            raise
        code = INTERRUPTED_EXIT
    else:
        code = 0
    if interrupts.stop_requested() or code == INTERRUPTED_EXIT:
        announce_interrupt()  # unless the command already said what it kept
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(INTERRUPTED_EXIT)  # every file is closed and whole: skip the slow teardown
    sys.exit(code)
