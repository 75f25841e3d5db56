"""A sweep's files: ``summary.csv`` and its figures (``lmrace sweep``).

* ``summary.csv``: one row a run (:func:`lmrace.core.sweep.summary_rows`), deterministic;
* ``sweep_<key>.png`` for every swept parameter: mean lap time (of the completed laps,
  averaged over seeds) and completion rate against the parameter, one line per track;
* ``heatmap_<key1>_<key2>.png`` when two parameters are swept: the mean lap time over
  both, per track, completion annotated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lmrace.core.io import write_text_atomic
from lmrace.core.report.figures import _pyplot, _save
from lmrace.core.results import DECIMALS, dict_rows_text
from lmrace.core.sweep import SUMMARY_COLUMNS

SUMMARY_FILE = "summary.csv"


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key)


def write_sweep(
    rows: Sequence[Mapping[str, object]], grids: Sequence[tuple[str, list[str]]], out: Path
) -> list[Path]:
    """Write ``summary.csv`` and the figures into ``out``; return the paths (summary first)."""
    out = Path(out)
    keys = [key for key, _ in grids]
    text = dict_rows_text(rows, [*keys, *SUMMARY_COLUMNS], DECIMALS, only=True)
    written = [write_text_atomic(out / SUMMARY_FILE, text)]
    if not rows:
        return written
    for key, values in grids:
        written.append(plot_sweep(rows, key, values, out / f"sweep_{_safe(key)}.png"))
    if len(grids) == 2:
        (k1, v1), (k2, v2) = grids
        written.append(plot_heatmap(rows, k1, v1, k2, v2,
                                    out / f"heatmap_{_safe(k1)}_{_safe(k2)}.png"))  # fmt: skip
    return written


def _mean(rows: Sequence[Mapping[str, object]], column: str) -> float:
    values = [float(r[column]) for r in rows if r[column] not in ("", None)]  # type: ignore[arg-type]
    finite = [v for v in values if v == v]
    return float(np.mean(finite)) if finite else float("nan")


def plot_sweep(
    rows: Sequence[Mapping[str, object]], key: str, values: Sequence[str], out: Path
) -> Path:
    """Mean lap time and completion rate against one swept parameter, a line per track."""
    plt = _pyplot()
    x = [float(v) for v in values]
    maps = sorted({str(r["map"]) for r in rows})
    fig, (ax_t, ax_c) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for m in maps:
        times, done = [], []
        for v in values:
            sel = [r for r in rows if r["map"] == m and str(r[key]) == v]
            times.append(_mean(sel, "lap_time_s"))
            done.append(_mean(sel, "completion"))
        ax_t.plot(x, times, "o-", label=m)
        ax_c.plot(x, done, "o-", label=m)
    ax_t.set_ylabel("mean lap time (s)")
    ax_c.set_ylabel("completion rate")
    ax_c.set_ylim(-0.05, 1.05)
    ax_c.set_xlabel(key)
    for ax in (ax_t, ax_c):
        ax.grid(alpha=0.3)
    ax_t.legend(fontsize=8)
    ax_t.set_title(f"{rows[0]['planner']}: lap time and completion against {key}")
    return _save(fig, out)


def plot_heatmap(
    rows: Sequence[Mapping[str, object]],
    k1: str,
    v1: Sequence[str],
    k2: str,
    v2: Sequence[str],
    out: Path,
) -> Path:
    """Mean lap time over two swept parameters, one panel per track, completion annotated."""
    plt = _pyplot()
    maps = sorted({str(r["map"]) for r in rows})
    fig, axes = plt.subplots(1, len(maps), figsize=(4.5 * len(maps), 4), squeeze=False)
    for ax, m in zip(axes[0], maps, strict=True):
        grid = np.full((len(v2), len(v1)), np.nan)
        done = np.full_like(grid, np.nan)
        for i, b in enumerate(v2):
            for j, a in enumerate(v1):
                sel = [r for r in rows if r["map"] == m and str(r[k1]) == a and str(r[k2]) == b]
                grid[i, j] = _mean(sel, "lap_time_s")
                done[i, j] = _mean(sel, "completion")
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r")
        for i in range(len(v2)):
            for j in range(len(v1)):
                if done[i, j] == done[i, j]:
                    ax.text(j, i, f"{done[i, j]:.0%}", ha="center", va="center", fontsize=7,
                            color="white")  # fmt: skip
        ax.set_xticks(range(len(v1)), v1, fontsize=7, rotation=45)
        ax.set_yticks(range(len(v2)), v2, fontsize=7)
        ax.set_xlabel(k1)
        ax.set_ylabel(k2)
        ax.set_title(m)
        fig.colorbar(image, ax=ax, label="mean lap time (s)", shrink=0.8)
    return _save(fig, out)
