"""The training curve of ``lmrace train``: ``training.csv`` and ``training.png``.

Both are functions of the episode rows (one dict per episode, keyed by
:data:`CURVE_COLUMNS`), so the figure can be redrawn from the CSV.
matplotlib is imported inside :func:`plot_training`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lmrace.core.results import DECIMALS, dict_rows_text

ROLLING_EPISODES = 20
"""Window of the rolling mean return and of the rolling completion and crash rates."""
CURVE_COLUMNS = (
    "episode", "step", "start_s", "status", "return", "length", "lap_time_s", "progress_m",
    "wall_s",
)  # fmt: skip
"""Columns of ``training.csv`` (the same as the episode rows)."""


def training_csv_text(rows: Sequence[Mapping[str, object]]) -> str:
    """``training.csv``: one row per episode, :data:`CURVE_COLUMNS`, NaN as blank."""
    return dict_rows_text(rows, CURVE_COLUMNS, DECIMALS, only=True)


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values (fewer at the start), same length as ``values``."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return values
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, values.size + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_training(rows: Sequence[Mapping[str, object]], out: Path, title: str = "") -> Path:
    """Plot the training curve and write it to ``out`` (PNG).

    Three panels against the environment step: the episode return (and its rolling mean),
    the rolling rates of finished laps and crashes, and the lap time of every finished lap.
    """
    from lmrace.core.report.figures import _pyplot, _save

    plt = _pyplot()
    step = np.array([float(r["step"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    status = np.array([str(r["status"]) for r in rows])
    lap = np.array([float(r["lap_time_s"]) for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax = axes[0]
    ax.plot(step, ret, ".", color="0.6", ms=3, label="episode")
    ax.plot(step, rolling_mean(ret, ROLLING_EPISODES), "-", color="C0",
            label=f"mean of {ROLLING_EPISODES}")  # fmt: skip
    ax.set_ylabel("return")
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[1]
    for name, colour in (("complete", "C2"), ("crash", "C3")):
        rate = rolling_mean((status == name).astype(float), ROLLING_EPISODES)
        ax.plot(step, 100.0 * rate, "-", color=colour, label=name)
    ax.set_ylim(-3, 103)
    ax.set_ylabel(f"% of last {ROLLING_EPISODES}")
    ax.legend(loc="center left", fontsize=8)
    ax = axes[2]
    done = status == "complete"
    ax.plot(step[done], lap[done], "o", color="C2", ms=3)
    ax.set_ylabel("lap time (s)")
    ax.set_xlabel("environment step")
    if title:
        axes[0].set_title(title)
    return _save(fig, out)
