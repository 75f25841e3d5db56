"""Gathering run folders for a report: every run below some folders, as tables of laps.

:func:`find_runs` walks the given folders for run folders (a ``run.yaml``) and reads each
with :func:`lmrace.core.results.read_run`; :func:`lap_frame` stacks the laps of every race
into one DataFrame with the columns a comparison is keyed by: the planner, the friction
``mu`` its speed profile assumed (blank for planners without one) and the pose source
(``localisation``), beside the track. Nothing is re-run.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from lmrace.core.results import RUN_FILE, NotARunError, Run, read_run

if TYPE_CHECKING:
    import pandas as pd

RACE_KIND, PROFILE_KIND = "race", "profile"
"""Run kinds that hold laps: races (lap times) and profiles (one timed lap: compute)."""
KEY_COLUMNS = ("planner", "mu", "localisation", "map")
"""What every lap-time comparison is keyed by."""


@dataclass
class RunSet:
    """Every run found below the report's folders, by kind."""

    races: list[Run]
    profiles: list[Run]
    extracts: list[Run]
    trainings: list[Run]
    others: list[Run]

    @property
    def all(self) -> list[Run]:
        return [*self.races, *self.profiles, *self.extracts, *self.trainings, *self.others]


def find_runs(folders: Sequence[str | os.PathLike[str]]) -> RunSet:
    """Every run folder at or below ``folders``.

    Raises:
        NotARunError: a given folder holds no run folder at all (one line naming it).
    """
    runs: list[Run] = []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise NotARunError(f"{folder}: not a folder")
        found = [read_run(p.parent) for p in sorted(folder.rglob(RUN_FILE))]
        if not found:
            raise NotARunError(f"{folder}: holds no lmrace run (no {RUN_FILE} in it or below)")
        runs += found
    races = [r for r in runs if r.kind == RACE_KIND and r.laps is not None]
    profiles = [r for r in runs if r.kind == PROFILE_KIND and r.laps is not None]
    extracts = [r for r in runs if r.kind == "extract"]
    trainings = [r for r in runs if r.kind == "train"]
    known = {id(r) for r in (*races, *profiles, *extracts, *trainings)}
    others = [r for r in runs if id(r) not in known]
    return RunSet(races, profiles, extracts, trainings, others)


def run_key(run: Run) -> dict[str, object]:
    """The comparison key of a race: planner, mu (None without one), localisation, map."""
    mu = run.param("planner.mu")
    loc = run.param("planner.localisation")
    return {
        "planner": run.planner,
        "mu": None if mu is None else round(float(mu), 3),
        "localisation": "" if loc is None else str(loc),
        "map": run.map_name,
    }


def lap_frame(runs: Iterable[Run]) -> pd.DataFrame:
    """Every lap of every race, with :data:`KEY_COLUMNS`, the run's folder and kind."""
    import pandas as pd

    frames = []
    for run in runs:
        laps = run.laps.copy()
        key = run_key(run)
        for column, value in key.items():
            laps[column] = value
        laps["folder"] = str(run.folder)
        laps["kind"] = run.kind
        frames.append(laps)
    if not frames:
        return pd.DataFrame(columns=[*KEY_COLUMNS, "lap", "status", "lap_time_s"])
    return pd.concat(frames, ignore_index=True)


def label(planner: str, mu: float | None, localisation: str = "") -> str:
    """A planner's name with the friction it assumed: ``local-two-stage (mu 0.6)``."""
    parts = []
    if mu is not None and mu == mu:  # not NaN
        parts.append(f"mu {mu:g}")
    if localisation and localisation != "true":
        parts.append(localisation)
    return f"{planner} ({', '.join(parts)})" if parts else planner


__all__ = ["KEY_COLUMNS", "NotARunError", "RunSet", "find_runs", "label", "lap_frame", "run_key"]
