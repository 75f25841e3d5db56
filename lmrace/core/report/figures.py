"""Figures of races. Each function takes arrays or results files and writes one PNG.

matplotlib (Agg backend) is imported inside the functions, so importing this module is cheap.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lmrace.core.grid import OccupancyGrid
from lmrace.core.io import save_figure_atomic
from lmrace.core.track import Track

SPEED_RANGE = (2.0, 8.0)
"""Colour scale of speed plots (m/s), as the paper's trajectory figures."""
FIGURE_DPI = 150


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path) -> Path:
    """Lay out, write atomically and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    try:
        return save_figure_atomic(fig, Path(out), dpi=FIGURE_DPI)
    finally:
        plt.close(fig)


def draw_grid(ax, grid: OccupancyGrid) -> None:
    """Draw the occupancy grid (occupied dark grey, free white) in world coordinates."""
    xmin, xmax, ymin, ymax = grid.extent
    ax.imshow(
        np.where(grid.occupied, 0.25, 1.0),
        cmap="gray",
        vmin=0.0,
        vmax=1.0,
        origin="lower",
        extent=(xmin, xmax, ymin, ymax),
        interpolation="nearest",
    )


def plot_speed_path(
    track: Track,
    grid: OccupancyGrid,
    x: np.ndarray,
    y: np.ndarray,
    v: np.ndarray,
    out: Path,
    title: str = "",
) -> Path:
    """Plot a path coloured by speed over the map and write it to ``out`` (PNG).

    Args:
        track, grid: the track (for the view) and its occupancy grid.
        x, y, v: (k,) positions (m) and speeds (m/s) along the path.
        out: destination PNG.
        title: figure title.
    """
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(8, 6))
    draw_grid(ax, grid)
    pts = np.column_stack([x, y])
    if len(pts) > 1:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="jet", norm=plt.Normalize(*SPEED_RANGE), linewidths=2)
        lc.set_array(0.5 * (v[:-1] + v[1:]))
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label="speed (m/s)", shrink=0.8)
        ax.plot(x[0], y[0], "o", color="black", ms=5)
        ax.plot(x[-1], y[-1], "x", color="black", ms=7)
    margin = 2.0
    lo = np.minimum(track.points.min(axis=0), pts.min(axis=0) if len(pts) else np.inf) - margin
    hi = np.maximum(track.points.max(axis=0), pts.max(axis=0) if len(pts) else -np.inf) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    return _save(fig, out)


def plot_local_plans(panels: list[dict], out: Path, title: str = "") -> Path:
    """Local racing lines in the vehicle frame, one panel each (the paper's local racelines).

    Args:
        panels: dicts with ``plan`` (a LocalPlan of ``local-two-stage``), ``label`` (str).
            Each panel shows both local boundaries, the local centre line, the planned path
            coloured by its speed profile and the car's pose (purple arrow at the origin).
        out: destination PNG.
        title: figure title.
    """
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5.5), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        plan = panel["plan"]
        lm = plan.local_map
        for wall, name in (
            (lm.left_boundary, "left boundary"),
            (lm.right_boundary, "right boundary"),
        ):
            if len(wall):
                ax.plot(-wall[:, 1], wall[:, 0], "-", color="0.3", lw=1.2, label=name)
        if lm.n:
            ax.plot(
                -lm.centre[:, 1],
                lm.centre[:, 0],
                "--",
                color="0.5",
                lw=1,
                label="local centre line",
            )
        pts = np.column_stack([-plan.path[:, 1], plan.path[:, 0]])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="jet", norm=plt.Normalize(*SPEED_RANGE), linewidths=3)
        lc.set_array(0.5 * (plan.speeds[:-1] + plan.speeds[1:]))
        ax.add_collection(lc)
        ax.annotate(
            "",
            xy=(0.0, 0.6),
            xytext=(0.0, 0.0),
            arrowprops={"arrowstyle": "-|>", "color": "purple", "lw": 2.5},
        )
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_xlabel("-y (m), right +")
        ax.set_ylabel("x (m), forward")
        ax.set_title(
            f"{panel['label']}\n{plan.source}, {plan.planned_time:.2f} s planned", fontsize=10
        )
        ax.grid(alpha=0.3)
        fig.colorbar(lc, ax=ax, label="planned speed (m/s)", shrink=0.8)
    axes[0][0].legend(loc="lower left", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, out)


def plot_speed_comparison(
    series: dict[str, tuple[np.ndarray, np.ndarray]], out: Path, title: str = ""
) -> Path:
    """Speed against progress for several laps (the paper's speed-profile figure).

    Args:
        series: label -> (s, v): progress along the centre line (m) and speed (m/s).
        out: destination PNG.
        title: figure title.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, (s, v) in series.items():
        order = np.argsort(s, kind="stable")
        ax.plot(np.asarray(s)[order], np.asarray(v)[order], lw=1.5, label=label)
    ax.set_xlabel("progress along the centre line (m)")
    ax.set_ylabel("speed (m/s)")
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    return _save(fig, out)


PLAN_FRACTIONS = (0.12, 0.34)
"""Where along a lap :func:`plot_lap_plans` shows the planner's plans (fraction of steps)."""


def plot_lap_plans(
    log, out: Path, title: str = "", fractions: tuple[float, ...] = PLAN_FRACTIONS
) -> Path | None:
    """The plans a local planner really made during a lap (its recorded snapshots).

    Args:
        log: a :class:`~lmrace.core.simulator.LapLog` raced with ``snapshots=True``.
        out: destination PNG.
        title: figure title.
        fractions: where along the lap (fraction of its steps) to show a plan.

    Returns:
        The path written, or None when the lap holds no plan snapshots.
    """
    from lmrace.core.simulator import T_T

    plans = log.snapshots
    if not plans or all(p is None for p in plans):
        return None
    panels = []
    for frac in fractions:
        k = min(int(frac * len(plans)), len(plans) - 1)
        if plans[k] is not None:
            t = float(log.trace[k, T_T])
            panels.append({"plan": plans[k], "label": f"lap {log.lap}, step {k}, t = {t:.2f} s"})
    return plot_local_plans(panels, out, title=title) if panels else None
