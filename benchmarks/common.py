"""What the benchmark scripts share: where tracks and reference data are found.

Benchmarks are scripts, so unlike the core they read the environment: tracks from
``$LMRACE_MAPS`` (colon-separated folders) then lmrace's own search path; the paper
simulator's reference data from ``$LMRACE_REFERENCE``.
"""

from __future__ import annotations

import os
from pathlib import Path

from lmrace.core.maps import BUNDLED_MAPS_DIR, Circuit, find_track, load_circuit, search_path

ROOT = Path(__file__).resolve().parent.parent
"""The repository."""


def track_folders() -> list[Path]:
    """``$LMRACE_MAPS``, ``./maps`` and the bundled tracks, in that order."""
    env = [Path(p) for p in os.environ.get("LMRACE_MAPS", "").split(os.pathsep) if p]
    return search_path([], env, Path("maps"), BUNDLED_MAPS_DIR, None)


def circuit(name: str) -> Circuit:
    """Load the track ``name`` from :func:`track_folders`."""
    return load_circuit(find_track(name, track_folders()))


def reference_dir() -> Path:
    """``$LMRACE_REFERENCE`` (the paper simulator's traces and scans)."""
    return Path(os.environ["LMRACE_REFERENCE"])
