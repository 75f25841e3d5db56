"""Figures of the particle filter of a map-based planner (``planner.localisation: pf``).

:func:`plot_localisation` draws one lap from its log: the estimated path against the true
path over the map, coloured by the position error; the error along the lap; and the
particle cloud at a few moments. It reads the planner's per-step snapshots
(:class:`~lmrace.core.planners.pose.LocalisationSnapshot`, recorded when a race is run with
``snapshots=True``) and the true poses of the lap trace. matplotlib (Agg) is imported
inside the functions, so importing this module is cheap.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lmrace.core.grid import OccupancyGrid
from lmrace.core.io import save_figure_atomic
from lmrace.core.planners.pose import LocalisationSnapshot
from lmrace.core.report.figures import FIGURE_DPI, draw_grid
from lmrace.core.simulator import T_T, T_X, T_Y, T_YAW, LapLog
from lmrace.core.track import Track

FIGURE_FILE = "localisation.png"
"""File name of the figure in a run folder."""
CLOUD_HALF_WIDTH = 0.6
"""Half-width of the particle-cloud panels around the true pose (m)."""
MAP_MARGIN = 2.0
"""Margin around the track in the map panel (m)."""
ARROW_LENGTH = 0.25
"""Length of the heading arrows in the cloud panels (m)."""
ERROR_CMAP = "plasma"
"""Colour map of the position error."""


def localisation_records(log: LapLog) -> list[LocalisationSnapshot]:
    """The filter snapshots of a lap, one per planner step, or [] when it holds none.

    A snapshot is a :class:`LocalisationSnapshot` or an object carrying one as its
    ``localisation`` attribute (a planner that records its plans as well).
    """
    records = []
    for snap in log.snapshots:
        record = snap if isinstance(snap, LocalisationSnapshot) else None
        if record is None:
            record = getattr(snap, "localisation", None)
        if not isinstance(record, LocalisationSnapshot):
            return []
        records.append(record)
    return records


def cloud_moments(errors: np.ndarray, reinits: np.ndarray) -> list[int]:
    """Three steps worth showing: the first, the first re-initialisation (or mid-lap), the
    largest error; in order, duplicates dropped."""
    if errors.size == 0:
        return []
    middle = int(np.flatnonzero(reinits)[0]) if reinits.any() else errors.size // 2
    return sorted({0, middle, int(np.argmax(errors))})


def plot_localisation(
    track: Track, grid: OccupancyGrid, log: LapLog, out: Path, title: str = ""
) -> Path | None:
    """Estimated against true path, the error along the lap and the particle clouds.

    Args:
        track, grid: the track (for the view) and its occupancy grid.
        log: a lap raced with ``snapshots=True`` by a planner with ``localisation: pf``.
        out: destination PNG.
        title: figure title.

    Returns:
        The path written, or None when the lap holds no filter snapshots.
    """
    records = localisation_records(log)
    if not records or len(records) != log.steps:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    true = log.trace[:, [T_X, T_Y, T_YAW]]
    est = np.array([r.estimate for r in records])
    err = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    reinit = np.array([r.reinitialised for r in records])
    t = log.trace[:, T_T]

    fig = plt.figure(figsize=(13, 9))
    grid_spec = fig.add_gridspec(3, 3, width_ratios=(1.0, 1.0, 0.8))
    ax_map = fig.add_subplot(grid_spec[:2, :2])
    draw_grid(ax_map, grid)
    ax_map.plot(true[:, 0], true[:, 1], "-", color="black", lw=1.0, label="true path")
    if len(est) > 1:
        segs = np.stack([est[:-1, :2], est[1:, :2]], axis=1)
        lc = LineCollection(segs, cmap=ERROR_CMAP, linewidths=2.0)
        lc.set_array(0.5 * (err[:-1] + err[1:]))
        ax_map.add_collection(lc)
        fig.colorbar(lc, ax=ax_map, label="position error (m)", shrink=0.8)
    if reinit.any():
        ax_map.plot(est[reinit, 0], est[reinit, 1], "x", color="red", ms=8, label="re-init")
    lo = track.points.min(axis=0) - MAP_MARGIN
    hi = track.points.max(axis=0) + MAP_MARGIN
    ax_map.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="x (m)", ylabel="y (m)")
    ax_map.set_aspect("equal")
    ax_map.legend(loc="upper right", fontsize=8)
    ax_map.set_title("estimated path, coloured by its position error")

    ax_err = fig.add_subplot(grid_spec[2, :2])
    ax_err.plot(t, err, lw=1.0, color="tab:purple")
    ax_err.axhline(float(np.percentile(err, 99)), ls="--", color="0.5", lw=0.8, label="p99")
    for tk in t[reinit]:
        ax_err.axvline(tk, color="red", lw=0.8)
    ax_err.set(xlabel="time (s)", ylabel="position error (m)")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="upper right", fontsize=8)
    ax_err.set_title(
        f"mean {err.mean():.3f} m, p99 {np.percentile(err, 99):.3f} m, max {err.max():.3f} m"
    )

    for row, k in enumerate(cloud_moments(err, reinit)):
        ax = fig.add_subplot(grid_spec[row, 2])
        _draw_cloud(ax, grid, records[k], true[k])
        ax.set_title(f"step {k}, t = {t[k]:.2f} s, error {err[k]:.3f} m", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, Path(out), dpi=FIGURE_DPI)
    finally:
        plt.close(fig)


def _draw_cloud(ax, grid: OccupancyGrid, record: LocalisationSnapshot, true: np.ndarray) -> None:
    """The particles (coloured by weight), the true pose (black) and the estimate (red)."""
    draw_grid(ax, grid)
    p = np.asarray(record.particles, dtype=float)
    order = np.argsort(record.weights)
    ax.scatter(p[order, 0], p[order, 1], c=record.weights[order], s=6, cmap="viridis")
    for pose, colour, label in ((true, "black", "true"), (record.estimate, "red", "estimate")):
        dx, dy = ARROW_LENGTH * np.cos(pose[2]), ARROW_LENGTH * np.sin(pose[2])
        ax.annotate(
            "",
            xy=(pose[0] + dx, pose[1] + dy),
            xytext=(pose[0], pose[1]),
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.5},
        )
        ax.plot(pose[0], pose[1], "o", color=colour, ms=3, label=label)
    ax.set(
        xlim=(true[0] - CLOUD_HALF_WIDTH, true[0] + CLOUD_HALF_WIDTH),
        ylim=(true[1] - CLOUD_HALF_WIDTH, true[1] + CLOUD_HALF_WIDTH),
    )
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    ax.legend(loc="lower right", fontsize=7)


def write_localisation_figure(result, circuit, out_dir: Path) -> Path | None:
    """``localisation.png`` of lap 0 of a race result (None when it holds no filter
    snapshots, e.g. a planner with the true pose)."""
    if not result.laps or result.laps[0].lap != 0:
        return None
    log = result.laps[0]
    title = (
        f"{result.planner} on {circuit.name}, lap 0: particle filter "
        f"({log.status} {log.lap_time:.2f} s)"
    )
    return plot_localisation(circuit.track, circuit.grid, log, Path(out_dir) / FIGURE_FILE, title)
