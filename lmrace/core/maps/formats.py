"""Reading and writing a track's files: the centre-line CSV, and loading a whole track.

Centre-line CSV (:func:`read_centerline`): comma-separated, ``#`` comment lines allowed,
columns ``x, y, w_right, w_left`` in metres, or just ``x, y``: the widths are then measured
on the track's map (:func:`measure_widths`). The loop is implicitly closed.
:func:`write_centerline` writes the 4-column form.

:func:`load_track` reads a :class:`~lmrace.core.maps.layouts.TrackSource`'s centre line,
:func:`load_circuit` also its occupancy grid (:func:`lmrace.core.grid.load_map_yaml`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lmrace.core.grid import OccupancyGrid, load_map_yaml
from lmrace.core.io import write_text_atomic
from lmrace.core.maps.layouts import TrackSource, one_line
from lmrace.core.track import Track
from lmrace.errors import LmraceError

CSV_DELIMITER = ","
CSV_COMMENT = "#"
MIN_CENTERLINE_POINTS = 4
"""Fewest centre-line points a track may have."""
COLUMNS_POINTS = 2
"""``x, y``: the widths are measured on the map."""
COLUMNS_STANDARD = 4
"""``x, y, w_right, w_left``."""
CENTERLINE_FORMAT = "%.6f"
"""Number format of written centre-line CSVs (micrometres)."""
RACETRACKS_HEADER = "# x_m, y_m, w_tr_right_m, w_tr_left_m"
"""Header line of a racetracks-layout centre line."""


class TrackFormatError(LmraceError):
    """A centre-line file is missing, unreadable or malformed (message names file, line)."""


@dataclass(frozen=True, eq=False)
class Circuit:
    """A loaded track: centre line with widths, occupancy grid, and where it came from."""

    name: str
    track: Track
    grid: OccupancyGrid
    source: TrackSource


def read_centerline(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a centre-line CSV.

    Comma-separated, one point a line; empty lines and lines starting with ``#`` are
    skipped. Columns: ``x, y, w_right, w_left`` (m), or ``x, y`` alone. Every data line
    must have the column count of the first.

    Args:
        path: the CSV file.

    Returns:
        ``(points, widths)``: (n, 2) x, y and (n, 2) [w_right, w_left], float64, metres;
        ``widths`` is None for a 2-column file.

    Raises:
        TrackFormatError: the file is missing or unreadable; a line has another column
            count, a non-numeric, NaN or infinite value, or a negative width; fewer than 4
            points. The one-line message names the file and the line number.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise TrackFormatError(f"{path}: centre-line file not found") from None
    except UnicodeDecodeError:
        raise TrackFormatError(f"{path}: not a text CSV file") from None
    except OSError as exc:
        raise TrackFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    rows: list[list[float]] = []
    columns = 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith(CSV_COMMENT):
            continue
        cells = [c.strip() for c in line.split(CSV_DELIMITER)]
        if not columns:
            if len(cells) not in (COLUMNS_POINTS, COLUMNS_STANDARD):
                raise TrackFormatError(
                    f"{path}, line {lineno}: expected 4 comma-separated columns "
                    f"(x, y, w_right, w_left) or 2 (x, y), found {len(cells)}"
                )
            columns = len(cells)
        elif len(cells) != columns:
            raise TrackFormatError(
                f"{path}, line {lineno}: expected {columns} columns like the first row, "
                f"found {len(cells)}"
            )
        values: list[float] = []
        for col, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise TrackFormatError(
                    f"{path}, line {lineno}, column {col}: {cell[:20]!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise TrackFormatError(
                    f"{path}, line {lineno}, column {col}: value {cell!r} is not finite"
                )
            values.append(value)
        rows.append(values)
        if columns == COLUMNS_STANDARD and min(values[-2:]) < 0:
            raise TrackFormatError(f"{path}, line {lineno}: negative track width")
    if len(rows) < MIN_CENTERLINE_POINTS:
        raise TrackFormatError(
            f"{path}: {len(rows)} centre-line point(s), a track needs at least "
            f"{MIN_CENTERLINE_POINTS}"
        )
    data = np.asarray(rows, dtype=np.float64)
    points = np.ascontiguousarray(data[:, :2])
    if columns == COLUMNS_POINTS:
        return points, None
    return points, np.ascontiguousarray(data[:, 2:4])


def measure_widths(points: np.ndarray, grid: OccupancyGrid) -> np.ndarray:
    """[w_right, w_left] of a centre line, measured on its map.

    From every point a ray is cast along the left normal and one along the right normal of
    the centre line (its periodic spline); each width is the distance to the first
    occupied cell (:func:`lmrace.core.lidar.cast_poses`, exact cell boundaries).

    Args:
        points: (n, 2) centre-line points (m).
        grid: the track's occupancy grid.

    Returns:
        (n, 2) widths (m).
    """
    from lmrace.core.config import LidarConfig
    from lmrace.core.lidar import ScanSimulator

    heading = Track(points, np.ones_like(points)).heading
    left = np.column_stack([points, heading + math.pi / 2.0])
    right = np.column_stack([points, heading - math.pi / 2.0])
    scanner = ScanSimulator(grid, LidarConfig(num_beams=1, fov=0.0, noise_std=0.0))
    ranges = scanner.cast(np.vstack([right, left]))[:, 0]
    return np.column_stack([ranges[: len(points)], ranges[len(points) :]])


def write_centerline(
    path: str | os.PathLike[str], points: np.ndarray, widths: np.ndarray, header: bool = False
) -> Path:
    """Write a 4-column centre-line CSV atomically (``header``: the racetracks ``#`` line)."""
    data = np.column_stack([np.asarray(points, float), np.asarray(widths, float)])
    lines = [CSV_DELIMITER.join(CENTERLINE_FORMAT % v for v in row) for row in data]
    if header:
        lines.insert(0, RACETRACKS_HEADER)
    return write_text_atomic(path, "\n".join(lines) + "\n")


def load_track(source: TrackSource, grid: OccupancyGrid | None = None) -> Track:
    """The :class:`Track` of ``source``'s centre line.

    Args:
        source: the track's files.
        grid: its occupancy grid, if already loaded; read only when a 2-column centre line
            needs its widths measured (:func:`measure_widths`).

    Raises:
        TrackFormatError: the centre line is malformed (see :func:`read_centerline`) or
            degenerate (e.g. a repeated point).
    """
    points, widths = read_centerline(source.centerline_path)
    try:
        if widths is None:
            widths = measure_widths(points, grid or load_map_yaml(source.yaml_path))
        return Track(points, widths, name=source.name)
    except ValueError as exc:
        raise TrackFormatError(f"{source.centerline_path}: {one_line(exc)}") from None


def load_circuit(source: TrackSource) -> Circuit:
    """Read a track's centre line and occupancy grid.

    Raises:
        TrackFormatError: malformed centre line.
        lmrace.core.grid.MapFormatError: malformed YAML, missing or corrupt image.
    """
    grid = load_map_yaml(source.yaml_path)
    track = load_track(source, grid)
    return Circuit(name=source.name, track=track, grid=grid, source=source)
