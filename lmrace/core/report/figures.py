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


def _save(fig, out: Path, tight: bool = True) -> Path:
    """Lay out (unless ``tight`` is False), write atomically and close a figure."""
    import matplotlib.pyplot as plt

    if tight:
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
        panels: :func:`plan_panels` dicts (``left``, ``right``, ``centre``, ``path``,
            ``speeds``, ``source``, ``planned_time``, ``label``). Each panel shows both local
            boundaries, the local centre line, the planned path coloured by its speed
            profile and the car's pose (purple arrow at the origin).
        out: destination PNG.
        title: figure title.
    """
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5.5), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        for key, name in (("left", "left boundary"), ("right", "right boundary")):
            wall = np.asarray(panel[key])
            if len(wall):
                ax.plot(-wall[:, 1], wall[:, 0], "-", color="0.3", lw=1.2, label=name)
        centre = np.asarray(panel["centre"])
        if len(centre):
            ax.plot(-centre[:, 1], centre[:, 0], "--", color="0.5", lw=1,
                    label="local centre line")  # fmt: skip
        path, speeds = np.asarray(panel["path"]), np.asarray(panel["speeds"])
        pts = np.column_stack([-path[:, 1], path[:, 0]])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="jet", norm=plt.Normalize(*SPEED_RANGE), linewidths=3)
        lc.set_array(0.5 * (speeds[:-1] + speeds[1:]))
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
            f"{panel['label']}\n{panel['source']}, {float(panel['planned_time']):.2f} s planned",
            fontsize=10,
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
"""Where along a lap :func:`plan_panels` takes the planner's plans (fraction of steps)."""
PANEL_KEYS = ("left", "right", "centre", "path", "speeds")
"""The arrays of a plan panel (vehicle frame, m; speeds m/s)."""


def plan_panels(log, fractions: tuple[float, ...] = PLAN_FRACTIONS) -> list[dict]:
    """Panels of the plans a local planner really made during a lap (its snapshots).

    Args:
        log: a :class:`~lmrace.core.simulator.LapLog` raced with ``snapshots=True``; each
            snapshot has a ``local_map`` (left/right boundaries, centre), ``path``,
            ``speeds``, ``source`` and ``planned_time``.
        fractions: where along the lap (fraction of its steps) to take a plan.

    Returns:
        Plain dicts (numbers and arrays only: they can be saved and redrawn), possibly
        empty when the lap holds no plans.
    """
    from lmrace.core.simulator import T_T

    plans = log.snapshots
    panels = []
    for frac in fractions if plans else ():
        k = min(int(frac * len(plans)), len(plans) - 1)
        plan = plans[k]
        if plan is None:
            continue
        lm = plan.local_map
        panels.append(
            {
                "left": lm.left_boundary, "right": lm.right_boundary, "centre": lm.centre,
                "path": plan.path, "speeds": plan.speeds, "source": plan.source,
                "planned_time": float(plan.planned_time),
                "label": f"lap {log.lap}, step {k}, t = {float(log.trace[k, T_T]):.2f} s",
            }
        )  # fmt: skip
    return panels


def save_plan_panels(panels: list[dict], path: Path) -> Path:
    """Write :func:`plan_panels` to an ``.npz`` (so the figure can be redrawn from files)."""
    from lmrace.core.io import atomic_path

    arrays: dict[str, np.ndarray] = {"count": np.array(len(panels))}
    for i, panel in enumerate(panels):
        for key in PANEL_KEYS:
            arrays[f"{i}_{key}"] = np.asarray(panel[key], dtype=float)
        arrays[f"{i}_meta"] = np.array([panel["source"], panel["label"]])
        arrays[f"{i}_planned_time"] = np.array(panel["planned_time"])
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return Path(path)


def load_plan_panels(path: Path) -> list[dict]:
    """Read panels written by :func:`save_plan_panels`."""
    with np.load(path) as data:
        panels = []
        for i in range(int(data["count"])):
            panel = {key: data[f"{i}_{key}"] for key in PANEL_KEYS}
            panel["source"], panel["label"] = (str(v) for v in data[f"{i}_meta"])
            panel["planned_time"] = float(data[f"{i}_planned_time"])
            panels.append(panel)
    return panels
