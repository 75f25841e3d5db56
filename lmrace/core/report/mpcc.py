"""The paper's MPCC figure: one plan over its horizon, on the track, with its inputs.

matplotlib (Agg backend) is imported inside the function, so importing this module is cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.io import save_figure_atomic

if TYPE_CHECKING:
    from lmrace.core.grid import OccupancyGrid
    from lmrace.core.mpcc.driver import MpccPlan

SPEED_RANGE = (2.0, 8.0)
"""Colour scale of the planned speed (m/s), as the paper's trajectory figures."""
FIGURE_DPI = 150
VIEW_MARGIN = 1.5
"""Space shown around the plan and its corridor (m)."""


def plot_mpcc_plan(
    plan: MpccPlan, out: Path, grid: OccupancyGrid | None = None, title: str = ""
) -> Path:
    """Draw one MPCC plan and write it to ``out`` (PNG).

    Left: the planned positions over the horizon coloured by the planned speed, the
    reference the plan followed and the track boundaries around it (the occupancy grid
    too when given, for a plan in the map frame), and the car. Right: the planned speed
    v_k and steering δ_k against the time over the horizon.

    Args:
        plan: a snapshot of ``global-mpcc`` (map frame) or ``local-mpcc`` (vehicle frame).
        out: destination PNG.
        grid: the track's occupancy grid (map-frame plans only).
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from lmrace.core.localmap import to_world
    from lmrace.core.report.figures import draw_grid

    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1)
    ax_v = fig.add_subplot(2, 2, 2)
    ax_d = fig.add_subplot(2, 2, 4, sharex=ax_v)
    corridor = plan.local_map  # vehicle frame: the local map, or the reference around
    walls = [to_world(w, plan.pose) for w in (corridor.left_boundary, corridor.right_boundary)]
    if grid is not None:
        draw_grid(ax, grid)
    for wall in walls:
        if len(wall):
            ax.plot(wall[:, 0], wall[:, 1], "-", color="0.3", lw=1.2)
    reference = plan.reference
    if reference.closed:  # the track around the horizon
        s = np.linspace(plan.states[0, 3] - VIEW_MARGIN, plan.states[-1, 3] + VIEW_MARGIN, 60)
    else:  # the whole local map
        s = np.linspace(reference.s_min, max(reference.s_end, plan.states[-1, 3]), 60)
    ref = reference.sample(s).point
    ax.plot(ref[:, 0], ref[:, 1], "--", color="0.5", lw=1, label="reference")
    pts = plan.states[:, :2]
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap="jet", norm=plt.Normalize(*SPEED_RANGE), linewidths=3)
    lc.set_array(plan.inputs[:, 1])
    ax.add_collection(lc)
    ax.plot(pts[:, 0], pts[:, 1], "o", color="black", ms=2)
    x, y, yaw = plan.pose
    ax.annotate(
        "",
        xy=(x + 0.6 * np.cos(yaw), y + 0.6 * np.sin(yaw)),
        xytext=(x, y),
        arrowprops={"arrowstyle": "-|>", "color": "purple", "lw": 2.5},
    )
    view = np.vstack([pts, *[w for w in walls if len(w)]])
    lo, hi = view.min(axis=0) - VIEW_MARGIN, view.max(axis=0) + VIEW_MARGIN
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    fig.colorbar(lc, ax=ax, label="planned speed (m/s)", shrink=0.8)
    t = plan.dt * np.arange(plan.inputs.shape[0])
    ax_v.step(t, plan.inputs[:, 1], where="post", color="tab:blue")
    ax_v.set_ylabel("speed v (m/s)")
    ax_v.grid(alpha=0.3)
    ax_d.step(t, plan.inputs[:, 0], where="post", color="tab:red")
    ax_d.set_ylabel("steering δ (rad)")
    ax_d.set_xlabel("time over the horizon (s)")
    ax_d.grid(alpha=0.3)
    fig.suptitle(title or f"MPCC plan ({plan.source}, {plan.status})")
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, Path(out), dpi=FIGURE_DPI)
    finally:
        plt.close(fig)
