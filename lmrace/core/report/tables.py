"""The report's tables, from the laps of run folders, beside the paper's numbers.

* :func:`summarise` : one row per (planner, mu, localisation, map): laps, completion,
  the mean lap time of the completed laps, the lateral acceleration p99 that bought it,
  the command smoothness and the planner's compute per step.
* :func:`table_ii`: the paper's Table II: lap time per planner and track, the % difference
  from the local two-stage planner at the paper's mu (0.6), a mean row; each lmrace time
  beside the paper's time for the same planner at the same mu, with the difference.
* :func:`table_i`: local-map lengths of ``lmrace extract`` beside the paper's Table I.
* :func:`markdown`: any of them as a Markdown table.

Every comparison is keyed by planner *and* mu: lmrace never compares a planner at one
friction with the paper's at another.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.report.collect import KEY_COLUMNS, label
from lmrace.core.report.paper import PAPER_MAPS, TABLE_I, paper_lap_time

if TYPE_CHECKING:
    import pandas as pd

    from lmrace.core.results import Run

REFERENCE = ("local-two-stage", 0.6)
"""Table II's percentages are relative to this planner at this mu (the paper's local
planner, mu 0.6)."""
SUMMARY_MEDIANS = (
    "lat_acc_p99_mps2", "steer_change_mean_rad", "speed_change_mean_mps", "compute_median_ms",
    "compute_p99_ms", "perception_median_ms", "planning_median_ms", "localisation_median_ms",
)  # fmt: skip
"""Per-lap columns summarised by their median over a run's laps."""


def summarise(laps: pd.DataFrame) -> pd.DataFrame:
    """One row per (planner, mu, localisation, map) of a lap frame (``collect.lap_frame``)."""
    import pandas as pd

    rows = []
    keys = list(KEY_COLUMNS)
    frame = laps.copy()
    frame["mu"] = frame["mu"].astype(object).where(frame["mu"].notna(), None)
    for key, group in frame.groupby(keys, dropna=False, sort=True):
        done = group[group["status"] == "complete"]
        row = dict(zip(keys, key, strict=True))
        row["mu"] = None if row["mu"] is None or row["mu"] != row["mu"] else float(row["mu"])
        row.update(
            laps=len(group),
            completed=len(done),
            completion=len(done) / len(group),
            lap_time_s=float(done["lap_time_s"].mean()) if len(done) else math.nan,
            lap_time_std_s=float(done["lap_time_s"].std(ddof=0)) if len(done) else math.nan,
            crashes=int((group["status"] == "crash").sum()),
        )
        for column in SUMMARY_MEDIANS:
            values = pd.to_numeric(group[column], errors="coerce") if column in group else None
            have = values is not None and values.notna().any()
            row[column] = float(np.nanmedian(values)) if have else math.nan
        row["paper_s"] = paper_lap_time(row["planner"], row["mu"], row["map"])
        rows.append(row)
    return pd.DataFrame(rows)


def _pct(value: float, reference: float) -> float:
    return 100.0 * (value - reference) / reference


def table_ii(summary: pd.DataFrame, maps: Sequence[str] = PAPER_MAPS) -> pd.DataFrame:
    """Table II: a row per (planner, mu, localisation); per map the lap time, the paper's
    time for the same planner and mu, their difference (%), and the % difference from
    :data:`REFERENCE` on that map; a last column with the mean % over the maps."""
    import pandas as pd

    present = [m for m in maps if m in set(summary["map"])]
    reference = {
        m: summary[(summary["planner"] == REFERENCE[0]) & (summary["mu"] == REFERENCE[1])
                   & (summary["map"] == m)]["lap_time_s"]
        for m in present
    }  # fmt: skip
    ref_time = {m: float(v.iloc[0]) if len(v) else math.nan for m, v in reference.items()}
    rows = []
    keys = ["planner", "mu", "localisation"]
    for key, group in summary.groupby(keys, dropna=False, sort=True):
        planner, mu, loc = key
        mu = None if mu is None or mu != mu else float(mu)
        row: dict[str, object] = {"planner": label(planner, mu, loc)}
        rel = []
        for m in present:
            hit = group[group["map"] == m]
            t = float(hit["lap_time_s"].iloc[0]) if len(hit) else math.nan
            paper = paper_lap_time(planner, mu, m)
            done = "-"
            if len(hit):
                done = f"{int(hit['completed'].iloc[0])}/{int(hit['laps'].iloc[0])}"
            ref = ref_time[m]
            row[f"{m}_s"] = t
            row[f"{m}_done"] = done
            row[f"{m}_paper_s"] = math.nan if paper is None else paper
            row[f"{m}_vs_paper_pct"] = math.nan if paper is None else _pct(t, paper)
            row[f"{m}_vs_local_pct"] = _pct(t, ref) if ref == ref else math.nan
            rel.append(row[f"{m}_vs_local_pct"])
        finite = [r for r in rel if r == r]
        every = len(finite) == len(present)
        row["mean_vs_local_pct"] = float(np.mean(finite)) if every else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def table_i(extracts: Sequence[Run]) -> pd.DataFrame:
    """Local-map lengths per map from ``localmap_stats.csv`` beside the paper's Table I."""
    import pandas as pd

    rows = []
    for run in extracts:
        stats = run.table("localmap_stats.csv")
        for _, r in stats.iterrows():
            paper = TABLE_I.get(str(r["map"]).casefold())
            rows.append(
                {
                    "map": r["map"],
                    "scans": int(r["n_scans"]),
                    "empty": int(r["n_empty"]),
                    "mean_m": float(r["mean_m"]),
                    "std_m": float(r["std_m"]),
                    "min_m": float(r["min_m"]),
                    "max_m": float(r["max_m"]),
                    "paper_mean_m": paper[0] if paper else math.nan,
                    "paper_std_m": paper[1] if paper else math.nan,
                    "paper_min_m": paper[2] if paper else math.nan,
                    "paper_max_m": paper[3] if paper else math.nan,
                    "centre_err_mean_m": float(r["centre_err_mean_m"]),
                    "folder": str(run.folder),
                }
            )
    return pd.DataFrame(rows)


def _cell(value: object, digits: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, float | np.floating):
        return "-" if not math.isfinite(value) else f"{value:.{digits}f}"
    return str(value)


def markdown(frame: pd.DataFrame, columns: dict[str, str], digits: int = 2) -> str:
    """A Markdown table of ``frame``: ``columns`` maps a column to its header."""
    lines = ["| " + " | ".join(columns.values()) + " |", "|" + "---|" * len(columns)]
    for _, row in frame.iterrows():
        lines.append("| " + " | ".join(_cell(row.get(c), digits) for c in columns) + " |")
    return "\n".join(lines)
