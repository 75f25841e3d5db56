"""What the benchmark scripts share: where tracks and reference data are found.

Benchmarks are scripts, so unlike the core they read the environment: tracks from
``$LMRACE_MAPS`` (colon-separated folders) then lmrace's own search path; the paper
simulator's reference data from ``$LMRACE_REFERENCE``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import NoReturn

from lmrace.core.maps import BUNDLED_MAPS_DIR, Circuit, find_track, load_circuit, search_path
from lmrace.errors import LmraceError

ROOT = Path(__file__).resolve().parent.parent
"""The repository."""


def track_folders() -> list[Path]:
    """``$LMRACE_MAPS``, ``./maps`` and the bundled tracks, in that order."""
    env = [Path(p) for p in os.environ.get("LMRACE_MAPS", "").split(os.pathsep) if p]
    return search_path([], env, Path("maps"), BUNDLED_MAPS_DIR, None)


def fail(message: str) -> NoReturn:
    """End a benchmark with one line on stderr and exit code 2 (a missing input)."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def circuit(name: str) -> Circuit:
    """Load the track ``name`` from :func:`track_folders` (a missing one: :func:`fail`)."""
    try:
        return load_circuit(find_track(name, track_folders()))
    except LmraceError as exc:
        fail(f"{exc} (set LMRACE_MAPS to the folder that holds it)")


def reference_dir() -> Path:
    """``$LMRACE_REFERENCE`` (the paper simulator's traces and scans)."""
    if "LMRACE_REFERENCE" not in os.environ:
        fail("LMRACE_REFERENCE is not set (the folder of the paper simulator's traces)")
    return Path(os.environ["LMRACE_REFERENCE"])
