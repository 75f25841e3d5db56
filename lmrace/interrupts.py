"""Ctrl-C and SIGTERM for the command line: stop a run at once, reliably.

:func:`install` makes SIGINT and SIGTERM record a stop request and raise
KeyboardInterrupt. Where Python cannot let that exception through (inside a C callback of
a compiled library, e.g. while numba loads its cache), it is dropped; the request is kept,
so every command calls :func:`check_stop` after each planner step and around its figures,
and the process exits 130 if a request is still pending at the end. The same holds where C
code prints the KeyboardInterrupt and goes on (``sys.excepthook``, seen inside an import's
module lock); once a stop is requested, the "Exception ignored" reports of objects the
interrupt left half-built are not printed either. The console script
installs the handlers before it imports anything else (:mod:`lmrace.entry`). SIGINT is
handled even when the process was started with it ignored (a background job of a script).
Once the command has returned, :func:`finish` ignores both signals: the exit takes
milliseconds, and a signal in the interpreter's teardown (which restores the default
handlers) would otherwise end a finished run with a signal status instead of its code.

Only the process entry point uses this module: the library (``lmrace.core``) never
touches signals; it only lets KeyboardInterrupt through.
"""

from __future__ import annotations

import signal
import sys

_STOP = {"requested": False, "installed": False}


def _on_signal(signum: int, frame: object) -> None:
    _STOP["requested"] = True
    raise KeyboardInterrupt


def _unraisable(hook):
    def handle(info) -> None:
        if issubclass(info.exc_type, KeyboardInterrupt):
            _STOP["requested"] = True  # raised where Python cannot propagate it: checked later
            return
        if _STOP["requested"]:  # e.g. the __del__ of an object the interrupt left half-built
            return
        hook(info)

    return handle


def _excepthook(hook):
    def handle(exc_type, exc, tb) -> None:
        if issubclass(exc_type, KeyboardInterrupt):  # printed by C code that went on (an import)
            _STOP["requested"] = True
            return
        hook(exc_type, exc, tb)

    return handle


def install() -> None:
    """Handle SIGINT and SIGTERM as the module docstring says (a second call does nothing)."""
    if _STOP["installed"]:
        return
    _STOP["installed"] = True
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    sys.unraisablehook = _unraisable(sys.unraisablehook)
    sys.excepthook = _excepthook(sys.excepthook)


def finish() -> None:
    """The command has returned: ignore SIGINT and SIGTERM while the process exits."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def stop_requested() -> bool:
    """Whether SIGINT or SIGTERM arrived."""
    return _STOP["requested"]


def caused_by_stop(exc: BaseException) -> bool:
    """Whether ``exc`` is the stop itself: a KeyboardInterrupt, or any exception raised once
    SIGINT or SIGTERM arrived (a signal inside a compiled module's initialisation surfaces
    as that module's ImportError, "initialization failed")."""
    return isinstance(exc, KeyboardInterrupt) or _STOP["requested"]


def check_stop() -> None:
    """Raise KeyboardInterrupt if SIGINT or SIGTERM arrived (a checkpoint)."""
    if _STOP["requested"]:
        raise KeyboardInterrupt
