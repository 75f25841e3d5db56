"""Figures of tracks: :func:`circuit_figure` draws one loaded circuit (``lmrace maps show``).

matplotlib is imported inside the function, so importing this module is cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from lmrace.core.maps import Circuit

FIGURE_WIDTH = 8.0
"""Width of a track figure (inches)."""
FIGURE_MAX_HEIGHT = 10.0
DIRECTION_ARROWS = 8
"""Arrows drawn along the centre line to show the driving direction."""
START_ARROW_LENGTH = 2.0
"""Length of the start-pose arrow (m)."""
LINE_SPACING = 0.05
"""Arc-length step of the drawn centre line and boundaries (m)."""


def circuit_figure(circuit: Circuit) -> Figure:
    """A figure of a circuit: occupancy image, centre line, both boundaries, start pose
    (arrow) and driving direction (arrows along the centre line).

    Uses a bare ``matplotlib.figure.Figure`` (no pyplot, no GUI backend); save it with
    :func:`lmrace.core.io.save_figure_atomic`.
    """
    from matplotlib.figure import Figure

    grid, track = circuit.grid, circuit.track
    xmin, xmax, ymin, ymax = grid.extent
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    fig = Figure(figsize=(FIGURE_WIDTH, min(FIGURE_WIDTH * aspect + 1.0, FIGURE_MAX_HEIGHT)))
    ax = fig.add_subplot()
    ax.imshow(
        grid.occupied,
        origin="lower",
        extent=grid.extent,
        cmap="Greys",
        vmin=0.0,
        vmax=1.5,
        interpolation="nearest",
    )
    s = np.linspace(0.0, track.length, max(int(track.length / LINE_SPACING), 8))
    centre = track.at(s)
    widths = track.widths_at(s)
    normals = track.normal_at(s)
    ax.plot(*centre.T, "--", color="tab:blue", lw=1.0, label="centre line")
    ax.plot(*(centre + normals * widths[:, 1:2]).T, color="tab:green", lw=1.2, label="left")
    ax.plot(*(centre - normals * widths[:, 0:1]).T, color="tab:red", lw=1.2, label="right")
    arrows = np.linspace(0.0, track.length, DIRECTION_ARROWS, endpoint=False)[1:]
    tangents = track.tangent_at(arrows)
    at = track.at(arrows)
    ax.quiver(
        at[:, 0],
        at[:, 1],
        tangents[:, 0],
        tangents[:, 1],
        color="tab:blue",
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.004,
    )
    x, y, yaw = track.start_pose
    ax.arrow(
        x,
        y,
        START_ARROW_LENGTH * np.cos(yaw),
        START_ARROW_LENGTH * np.sin(yaw),
        width=0.15,
        color="tab:orange",
        length_includes_head=True,
        zorder=5,
        label="start",
    )
    direction = "clockwise" if track.clockwise else "counter-clockwise"
    ax.set_title(f"{circuit.name}: {track.length:.1f} m, {direction}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    return fig
