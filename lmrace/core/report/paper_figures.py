"""The paper's comparison figures, drawn from run folders (``lmrace report``).

One function per figure, each writing one PNG atomically:

* :func:`plot_normalised_lap_times`: the paper's bar chart: every planner's mean lap time
  divided by the mean over the planners present on that track;
* :func:`plot_trajectories`: one lap of several planners on one track, coloured by speed;
* :func:`plot_speed_vs_progress`: speed against the distance driven, several planners;
* :func:`plot_compute`: the planner step's perception, localisation and planning time
  per planner, stacked, log scale, with the 40 ms real-time line;
* :func:`plot_aggressiveness`: lap time against the lateral acceleration that bought it.

matplotlib (Agg) is imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.report.collect import label
from lmrace.core.report.figures import SPEED_RANGE, _pyplot, _save, draw_grid
from lmrace.core.report.paper import REAL_TIME_MS

if TYPE_CHECKING:
    import pandas as pd

    from lmrace.core.results import Run

SECTIONS = (
    ("perception_median_ms", "perception (local map)"),
    ("localisation_median_ms", "localisation (particle filter)"),
    ("planning_median_ms", "planning"),
)
"""The stacked parts of the computation figure: laps.csv column, legend."""
MAP_MARKERS = {"aut": "o", "esp": "s", "gbr": "^"}
"""Markers of the paper's tracks in the aggressiveness figure (others: 'D')."""


def run_label(run: Run) -> str:
    """A run's planner with its friction and pose source (:func:`collect.label`)."""
    return label(run.planner, run.param("planner.mu"), str(run.param("planner.localisation") or ""))


def _labels(summary: pd.DataFrame) -> list[str]:
    keys = zip(summary["planner"], summary["mu"], summary["localisation"], strict=True)
    return [label(p, m, loc) for p, m, loc in keys]


def plot_normalised_lap_times(summary: pd.DataFrame, maps: Sequence[str], out: Path) -> Path:
    """Grouped bars per track: each planner's lap time / the mean over planners present.

    Args:
        summary: :func:`lmrace.core.report.tables.summarise` rows.
        maps: the tracks, in order.
        out: destination PNG.
    """
    plt = _pyplot()
    frame = summary.assign(name=_labels(summary))
    names = sorted(set(frame["name"]))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(maps) + 0.5 * len(names)), 4.5))
    width = 0.8 / max(len(names), 1)
    for j, name in enumerate(names):
        values, partial = [], []
        for m in maps:
            on_map = frame[(frame["map"] == m) & frame["lap_time_s"].notna()]
            mean = float(on_map["lap_time_s"].mean()) if len(on_map) else math.nan
            hit = on_map[on_map["name"] == name]
            values.append(float(hit["lap_time_s"].iloc[0]) / mean if len(hit) else math.nan)
            partial.append(bool(len(hit)) and float(hit["completion"].iloc[0]) < 1.0)
        x = np.arange(len(maps)) + (j - (len(names) - 1) / 2) * width
        bars = ax.bar(x, values, width, label=name)
        for bar, crashed in zip(bars, partial, strict=True):
            if crashed:  # some laps crashed: the mean is of the completed ones only
                bar.set_hatch("//")
    ax.axhline(1.0, color="black", lw=0.8)
    ax.set_xticks(np.arange(len(maps)), [m.upper() for m in maps])
    ax.set_ylabel("lap time / mean of the planners")
    lo = np.nanmin(ax.get_ylim()[0])
    ax.set_ylim(max(0.6, lo), None)
    legend = ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.08))
    for handle in legend.legend_handles:  # the colour names the planner, not its crashes
        handle.set_hatch(None)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title("Normalised lap times (mean of the completed laps; hatched: some laps crashed)")
    return _save(fig, out)


def _track_background(ax, run: Run) -> None:
    """Draw the run's track map if its file is still where the run found it."""
    from lmrace.core.maps import load_file
    from lmrace.errors import LmraceError

    path = run.meta.get("track_yaml")
    if not path:
        return
    try:
        circuit = load_file(path)
    except (LmraceError, OSError):
        return
    draw_grid(ax, circuit.grid)


def plot_trajectories(runs: Sequence[Run], lap: int, out: Path, title: str = "") -> Path:
    """One panel per run: its lap ``lap`` coloured by speed over the track's map.

    Args:
        runs: race runs on one track (each with that lap's trace).
        lap: the lap to draw.
        out: destination PNG.
        title: figure title.
    """
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 5.0), squeeze=False)
    norm = plt.Normalize(*SPEED_RANGE)
    lc = None
    for ax, run in zip(axes[0], runs, strict=True):
        _track_background(ax, run)
        trace = run.trace(lap)
        pts = trace[["x", "y"]].to_numpy()
        v = trace["v"].to_numpy()
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="jet", norm=norm, linewidths=2)
        lc.set_array(0.5 * (v[:-1] + v[1:]))
        ax.add_collection(lc)
        margin = 2.0
        ax.set_xlim(pts[:, 0].min() - margin, pts[:, 0].max() + margin)
        ax.set_ylim(pts[:, 1].min() - margin, pts[:, 1].max() + margin)
        ax.set_aspect("equal")
        row = run.laps[run.laps["lap"] == lap].iloc[0]
        ax.set_title(
            f"{run_label(run)}\nlap {lap}: {row['status']} {float(row['lap_time_s']):.2f} s",
            fontsize=10,
        )
        ax.set_xticks([])
        ax.set_yticks([])
    if lc is not None:
        fig.colorbar(lc, ax=axes[0].tolist(), label="speed (m/s)", shrink=0.8)
    if title:
        fig.suptitle(title)
    return _save(fig, out, tight=False)


def plot_speed_vs_progress(runs: Sequence[Run], lap: int, out: Path, title: str = "") -> Path:
    """Speed against the distance driven along the centre line, one line per run."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    for run in runs:
        trace = run.trace(lap)
        s = trace["s"].to_numpy()
        length = float(run.laps["progress_m"].max())  # a complete lap's progress: the length
        driven = np.unwrap(s, period=length) - s[0]
        row = run.laps[run.laps["lap"] == lap].iloc[0]
        name = f"{run_label(run)}: {float(row['lap_time_s']):.2f} s"
        ax.plot(driven, trace["v"], lw=1.4, label=name)
    ax.set_xlabel("distance along the centre line (m)")
    ax.set_ylabel("speed (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    if title:
        ax.set_title(title)
    return _save(fig, out)


def plot_compute(summary: pd.DataFrame, out: Path, title: str = "") -> Path:
    """Stacked median perception / localisation / planning time per planner step (ms),
    log scale, with the 25 Hz real-time budget."""
    plt = _pyplot()
    frame = summary.assign(name=_labels(summary)).sort_values("compute_median_ms")
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(frame) + 2), 4.5))
    x = np.arange(len(frame))
    bottom = np.zeros(len(frame))
    for column, name in SECTIONS:
        values = np.nan_to_num(frame[column].to_numpy(dtype=float))
        if values.any():
            ax.bar(x, values, bottom=bottom, label=name)
            bottom = bottom + values
    rest = np.maximum(frame["compute_median_ms"].to_numpy(dtype=float) - bottom, 0.0)
    ax.bar(x, rest, bottom=bottom, label="other (whole step minus its parts)", color="0.7")
    ax.axhline(REAL_TIME_MS, color="black", ls="--", lw=1.0, label=f"{REAL_TIME_MS:g} ms (25 Hz)")
    ax.set_yscale("log")
    ax.set_xticks(x, frame["name"], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("median time per planner step (ms)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.set_title(title or "Computation per planner step")
    return _save(fig, out)


def plot_aggressiveness(summary: pd.DataFrame, out: Path) -> Path:
    """Lap time (normalised per track) against the lateral-acceleration p99 that bought it,
    one colour per planner, one marker per track: a faster planner that simply drives
    harder sits to the right."""
    plt = _pyplot()
    frame = summary.assign(name=_labels(summary))
    frame = frame[frame["lap_time_s"].notna()]
    means = frame.groupby("map")["lap_time_s"].transform("mean")
    frame = frame.assign(normalised=frame["lap_time_s"] / means)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    colours = {n: f"C{i % 10}" for i, n in enumerate(sorted(set(frame["name"])))}
    for _, row in frame.iterrows():
        ax.scatter(row["lat_acc_p99_mps2"], row["normalised"], color=colours[row["name"]],
                   marker=MAP_MARKERS.get(str(row["map"]), "D"), s=50)  # fmt: skip
    for name, colour in colours.items():
        ax.scatter([], [], color=colour, label=name)
    for m, marker in MAP_MARKERS.items():
        if m in set(frame["map"]):
            ax.scatter([], [], color="0.3", marker=marker, label=m.upper())
    ax.set_xlabel("lateral acceleration p99 (m/s^2, median over the laps)")
    ax.set_ylabel("lap time / mean of the planners on the track")
    ax.grid(alpha=0.3)
    if colours:  # no completed lap: an empty chart, no legend
        ax.legend(fontsize=8, ncol=2)
    ax.set_title("How hard each planner drives for its lap time")
    return _save(fig, out)
