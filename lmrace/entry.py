"""The ``lmrace`` console script: the signal handlers first, then the command line.

Importing the CLI takes a noticeable moment (Typer, Rich); a Ctrl-C in that moment must
already stop the process the same way as later (exit 130, one line), so the handlers of
:mod:`lmrace.interrupts` are installed before anything else is imported.
"""

from __future__ import annotations


def main() -> None:
    """Run the ``lmrace`` command line."""
    from lmrace import interrupts

    interrupts.install()
    try:
        from lmrace.cli import main as cli_main
    except (KeyboardInterrupt, ImportError) as exc:
        if interrupts.caused_by_stop(exc):
            _exit_interrupted()
        raise
    cli_main()


def _exit_interrupted() -> None:
    """Exit 130 at once after one line (nothing of a run exists yet)."""
    import os
    import sys

    sys.stderr.write("interrupted\n")
    sys.stderr.flush()
    os._exit(130)
