"""Generating synthetic tracks: :func:`generate_track` makes one from a seed,
:func:`check_track` validates it, :func:`write_track` writes it in the paper layout.

A track's *recipe* (``NAME.recipe.yaml`` beside its files, :func:`read_recipe`) holds
the :func:`write_track` arguments that remake it exactly (same seed, same files); the
project's own tracks in the repository's ``maps/`` folder each have one.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from lmrace.core.grid import OccupancyGrid, save_map
from lmrace.core.maps.discovery import where_of
from lmrace.core.maps.formats import MIN_CENTERLINE_POINTS, write_centerline
from lmrace.core.maps.layouts import (
    CENTERLINE_SUFFIX,
    LAYOUT_PAPER,
    RACETRACKS_MAP_SUFFIX,
    TrackSource,
    one_line,
)
from lmrace.core.track import Track
from lmrace.errors import LmraceError

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
"""Names :func:`write_track` accepts: a safe file stem."""
DEFAULT_LENGTH = 100.0
"""Default centre-line length of a generated track (m)."""
DEFAULT_WIDTH = 2.0
"""Default total width of a generated track (m)."""
DEFAULT_RESOLUTION = 0.05
"""Default map resolution of a generated track (m/pixel), as the paper's maps."""
MIN_RADIUS = 1.5
"""Smallest radius of curvature of a generated centre line (m)."""
MIN_LENGTH = 20.0
"""Shortest track the generator accepts (m)."""
MAX_LENGTH = 2000.0
"""Longest track the generator accepts (m)."""
CENTERLINE_SPACING = 0.2
"""Spacing of the written centre-line points (m), as the paper's tracks."""
CHECK_SPACING = 0.05
"""Sampling step of the curvature, separation and intersection checks (m)."""
MAP_MARGIN = 2.0
"""Occupied border between the outer boundary and the image edge (m)."""
ORIGIN_DECIMALS = 9
"""Decimals a generated map origin is rounded to (clean YAML, nanometres)."""
MIN_WALL = 0.5
"""Smallest wall thickness between two separate stretches of a generated track (m)."""
HARMONICS = (2, 3, 4, 5, 6, 7, 8)
"""Fourier harmonics k of the polar radius r(theta) = 1 + sum a_k cos(k theta + phi_k)."""
HARMONIC_AMPLITUDE = 0.8
"""a_k ~ U(0, HARMONIC_AMPLITUDE / k^HARMONIC_DECAY)."""
HARMONIC_DECAY = 1.0
MIN_POLAR_RADIUS = 0.25
"""Smallest r(theta) accepted (relative to the mean radius 1)."""
SQUARENESS_RANGE = (2.0, 5.0)
"""Range of the superellipse exponent of the base shape (2: ellipse; larger: straighter
sides and tighter corners, like a circuit)."""
ASPECT_RANGE = (1.0, 2.0)
"""Range of the random x stretch of the polar curve (elongated circuits)."""
POLAR_SAMPLES = 2048
"""Samples of the polar curve before it is fitted with a spline."""
START_WINDOW = 6.0
"""Window (m) over which |curvature| is averaged to find the straightest start."""
MAX_ATTEMPTS = 2000
"""Candidate curves drawn before the generator gives up."""
CLOCKWISE_PROBABILITY = 0.5
"""Chance that a generated track is driven clockwise."""


class TrackGenerationError(LmraceError):
    """Impossible generator parameters, no valid track found for a seed, or a malformed
    recipe."""


def _polar_curve(rng: np.random.Generator) -> np.ndarray | None:
    """A random star-shaped closed curve (POLAR_SAMPLES, 2), or None if too pinched."""
    k = np.asarray(HARMONICS, dtype=float)
    amplitude = rng.uniform(0.0, 1.0, k.size) * HARMONIC_AMPLITUDE / k**HARMONIC_DECAY
    phase = rng.uniform(0.0, 2.0 * np.pi, k.size)
    aspect = rng.uniform(*ASPECT_RANGE)
    exponent = rng.uniform(*SQUARENESS_RANGE)
    theta = np.linspace(0.0, 2.0 * np.pi, POLAR_SAMPLES, endpoint=False)
    base = (np.abs(np.cos(theta)) ** exponent + np.abs(np.sin(theta)) ** exponent) ** (
        -1.0 / exponent
    )
    wiggle = 1.0 + (amplitude[:, None] * np.cos(np.outer(k, theta) + phase[:, None])).sum(0)
    if wiggle.min() < MIN_POLAR_RADIUS:
        return None
    radius = base * wiggle
    return np.column_stack([aspect * radius * np.cos(theta), radius * np.sin(theta)])


def _max_curvature(curve: np.ndarray) -> float:
    """Largest |curvature| of a closed, finely sampled curve (periodic central differences);
    a cheap first test before the spline check."""
    d1 = (np.roll(curve, -1, axis=0) - np.roll(curve, 1, axis=0)) / 2.0
    d2 = np.roll(curve, -1, axis=0) - 2.0 * curve + np.roll(curve, 1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return float(np.max(np.abs(cross) / np.linalg.norm(d1, axis=1) ** 3))


def _segments_cross(loops: Sequence[np.ndarray]) -> bool:
    """True if any two non-adjacent segments of the closed polylines ``loops`` cross."""
    from scipy.spatial import cKDTree

    starts, ends, loop_id, index, sizes = [], [], [], [], []
    for k, pts in enumerate(loops):
        starts.append(pts)
        ends.append(np.roll(pts, -1, axis=0))
        loop_id.append(np.full(len(pts), k))
        index.append(np.arange(len(pts)))
        sizes.append(len(pts))
    a, b = np.vstack(starts), np.vstack(ends)
    lid, idx = np.concatenate(loop_id), np.concatenate(index)
    seg_len = np.linalg.norm(b - a, axis=1)
    pairs = cKDTree((a + b) / 2.0).query_pairs(r=float(seg_len.max()), output_type="ndarray")
    if pairs.size == 0:
        return False
    i, j = pairs[:, 0], pairs[:, 1]
    n_loop = np.asarray(sizes)[lid[i]]
    gap = np.abs(idx[i] - idx[j])
    adjacent = (lid[i] == lid[j]) & ((gap <= 1) | (gap == n_loop - 1))
    i, j = i[~adjacent], j[~adjacent]

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    d1, d2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
    d3, d4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
    return bool(np.any((d1 * d2 < 0) & (d3 * d4 < 0)))


def _too_close(points: np.ndarray, spacing: float, distance: float) -> bool:
    """True if two stretches of the closed ``points`` (spacing apart) come within
    ``distance`` while being more than a half circle of that diameter apart along it."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(r=distance, output_type="ndarray")
    if pairs.size == 0:
        return False
    gap = np.abs(pairs[:, 0] - pairs[:, 1])
    along = np.minimum(gap, len(points) - gap) * spacing
    return bool(np.any(along > 0.5 * np.pi * distance))


def check_track(
    track: Track, min_radius: float = MIN_RADIUS, min_wall: float = MIN_WALL
) -> str | None:
    """Why ``track`` is not a valid generated track, or None if it is.

    Checks, on samples every :data:`CHECK_SPACING` m of the spline: the radius of
    curvature is at least ``min_radius`` everywhere; separate stretches of the track stay
    at least (total width + ``min_wall``) apart, so a wall divides them; the left and right
    boundaries cross neither themselves nor each other.
    """
    n = max(int(np.ceil(track.length / CHECK_SPACING)), MIN_CENTERLINE_POINTS)
    s = np.linspace(0.0, track.length, n, endpoint=False)
    spacing = track.length / n
    kappa = np.abs(track.curvature_at(s))
    if kappa.max() * min_radius > 1.0:
        return f"radius of curvature {1.0 / kappa.max():.2f} m < {min_radius} m"
    centre = track.at(s)
    widths = track.widths_at(s)
    if _too_close(centre, spacing, float(widths.sum(axis=1).max()) + min_wall):
        return "two stretches of the track are too close"
    normals = track.normal_at(s)
    left = centre + normals * widths[:, 1:2]
    right = centre - normals * widths[:, 0:1]
    if _segments_cross([left, right]):
        return "the boundaries intersect"
    return None


def _straightest(track: Track, s: np.ndarray) -> float:
    """Arc length at the middle of the straightest START_WINDOW-long stretch."""
    kappa = np.abs(track.curvature_at(s))
    spacing = track.length / len(s)
    window = max(int(round(START_WINDOW / spacing)), 1)
    padded = np.concatenate([kappa, kappa[:window]])
    sums = np.convolve(padded, np.ones(window), mode="valid")[: len(s)]
    start = int(np.argmin(sums)) + window // 2
    return float(s[start % len(s)])


MAX_GRID_CELLS = 40_000_000
"""Largest map a generated track may have (cells): ~40 MB of occupancy and ~300 MB while
its distance field is computed, whatever length and resolution are asked for."""


def _corridor_grid(track: Track, width: float, resolution: float) -> OccupancyGrid:
    """Map image: free within width/2 of the centre line, occupied elsewhere.

    Raises:
        TrackGenerationError: the map would have more than :data:`MAX_GRID_CELLS` cells.
    """
    from scipy.ndimage import distance_transform_edt
    from scipy.spatial import cKDTree

    half = width / 2.0
    dense_n = max(int(np.ceil(track.length / (resolution / 2.0))), MIN_CENTERLINE_POINTS)
    dense = track.at(np.linspace(0.0, track.length, dense_n, endpoint=False))
    low = np.floor((dense.min(axis=0) - half - MAP_MARGIN) / resolution) * resolution
    low = np.round(low, ORIGIN_DECIMALS)
    high = dense.max(axis=0) + half + MAP_MARGIN
    cols, rows = (np.ceil((high - low) / resolution).astype(int)).tolist()
    if rows * cols > MAX_GRID_CELLS:
        raise TrackGenerationError(
            f"the map would have {rows * cols:,} cells (at most {MAX_GRID_CELLS:,}): "
            f"use a coarser resolution than {resolution:g} m or a shorter track"
        )
    xs = low[0] + (np.arange(cols) + 0.5) * resolution
    ys = low[1] + (np.arange(rows) + 0.5) * resolution
    # Candidate cells: near a cell the centre line passes through (fast, O(cells)) ...
    touched = np.zeros((rows, cols), dtype=bool)
    touched[
        ((dense[:, 1] - low[1]) / resolution).astype(int),
        ((dense[:, 0] - low[0]) / resolution).astype(int),
    ] = True
    near = distance_transform_edt(~touched) * resolution < half + 2.0 * resolution
    r, c = np.nonzero(near)
    # ... then the exact distance to the densely sampled centre line.
    dist, _ = cKDTree(dense).query(np.column_stack([xs[c], ys[r]]))
    free = np.zeros((rows, cols), dtype=bool)
    free[r, c] = dist < half
    return OccupancyGrid(occupied=~free, resolution=resolution, origin=(low[0], low[1]))


def generate_track(
    name: str,
    seed: int,
    length: float = DEFAULT_LENGTH,
    width: float = DEFAULT_WIDTH,
    resolution: float = DEFAULT_RESOLUTION,
    min_radius: float = MIN_RADIUS,
) -> tuple[np.ndarray, np.ndarray, OccupancyGrid]:
    """Make a random, smooth, closed race track; deterministic for ``seed``.

    Construction: a star-shaped closed curve in polar form, ``r(theta) = 1 + sum_k a_k
    cos(k theta + phi_k)`` for the harmonics :data:`HARMONICS` with random amplitudes
    (decaying with k) and phases, stretched along x by a random aspect ratio; driven
    clockwise or counter-clockwise at random; fitted with a periodic spline and scaled
    so its arc length is ``length``. A candidate is rejected (and another drawn from the
    same seeded generator) unless :func:`check_track` accepts it: radius of curvature
    >= ``min_radius`` everywhere, a wall of at least :data:`MIN_WALL` m between separate
    stretches, boundaries that do not intersect. The centre line then starts at the middle
    of its straightest stretch, moved to the origin heading +x (as the paper's tracks),
    with points every ~:data:`CENTERLINE_SPACING` m.

    The map image is free where the distance to the centre line is below ``width / 2``
    and occupied elsewhere, with at least :data:`MAP_MARGIN` m of occupied border.

    Args:
        name: track name (not used for the shape: the seed alone decides it).
        seed: random seed.
        length: centre-line length (m).
        width: total track width (m), constant, split equally to both sides.
        resolution: map resolution (m/pixel).
        min_radius: smallest radius of curvature of the centre line (m).

    Returns:
        ``(points, widths, grid)``: (n, 2) centre line (first point (0, 0)), (n, 2)
        [w_right, w_left] widths and the map.

    Raises:
        TrackGenerationError: invalid parameters, or no valid track in
            :data:`MAX_ATTEMPTS` draws.
    """
    del name
    if not (MIN_LENGTH <= length <= MAX_LENGTH):
        raise TrackGenerationError(
            f"length must be {MIN_LENGTH:g}..{MAX_LENGTH:g} m, got {length:g}"
        )
    if not (0.0 < width < 2.0 * min_radius):
        raise TrackGenerationError(
            f"width must be > 0 and < {2.0 * min_radius:g} m (twice the minimum radius), "
            f"got {width:g}"
        )
    if not (0.0 < resolution <= width / 4.0):
        raise TrackGenerationError(
            f"resolution must be > 0 and <= width/4 = {width / 4.0:g} m, got {resolution:g}"
        )
    rng = np.random.default_rng(seed)
    n = max(int(round(length / CENTERLINE_SPACING)), MIN_CENTERLINE_POINTS)
    half = np.full((n, 2), width / 2.0)
    for _ in range(MAX_ATTEMPTS):
        curve = _polar_curve(rng)
        clockwise = rng.random() < CLOCKWISE_PROBABILITY
        if curve is None:
            continue
        if clockwise:
            curve = curve[::-1]
        chord = np.linalg.norm(np.diff(np.vstack([curve, curve[:1]]), axis=0), axis=1).sum()
        curve = curve * (length / chord)
        if _max_curvature(curve) * min_radius > 1.0:
            continue
        rough = Track(curve, np.ones_like(curve))
        scale = length / rough.length
        s = np.linspace(0.0, rough.length, n, endpoint=False)
        start = _straightest(rough, s)
        s = np.mod(s + start, rough.length)
        yaw = float(rough.heading_at(start))
        rot = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
        points = (rough.at(s) - rough.at(start)) @ rot.T * scale
        points[0] = 0.0
        track = Track(points, half)
        if check_track(track, min_radius) is None:
            return points, half.copy(), _corridor_grid(track, width, resolution)
    raise TrackGenerationError(
        f"no valid track for seed {seed} in {MAX_ATTEMPTS} attempts "
        f"(length {length:g} m, width {width:g} m): try a longer track or another seed"
    )


def write_track(
    folder: str | os.PathLike[str],
    name: str,
    seed: int,
    length: float = DEFAULT_LENGTH,
    width: float = DEFAULT_WIDTH,
    resolution: float = DEFAULT_RESOLUTION,
    overwrite: bool = False,
) -> TrackSource:
    """Generate a track (:func:`generate_track`) and write it in the paper layout.

    Writes ``folder/NAME_centerline.csv`` (no header; x, y, w_right, w_left), then
    ``NAME.png`` and ``NAME.yaml``, each atomically. ``folder`` is created if missing.

    Raises:
        TrackGenerationError: unsafe name, existing files without ``overwrite``, or
            generation failure.
    """
    if not NAME_PATTERN.match(name) or name.casefold().endswith(RACETRACKS_MAP_SUFFIX):
        raise TrackGenerationError(
            f"track name {name!r} must be letters, digits, '_', '-' or '.', "
            f"not starting with '_'/'.'/'-' nor ending with '{RACETRACKS_MAP_SUFFIX}'"
        )
    folder = Path(folder).expanduser()
    yaml_path = folder / f"{name}.yaml"
    csv_path = folder / f"{name}{CENTERLINE_SUFFIX}"
    image_name = f"{name}.png"
    existing = [p for p in (yaml_path, csv_path, folder / image_name) if p.exists()]
    if existing and not overwrite:
        raise TrackGenerationError(f"{existing[0]} exists (use --force to overwrite)")
    points, widths, grid = generate_track(name, seed, length, width, resolution)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_centerline(csv_path, points, widths)
    except OSError as exc:
        raise TrackGenerationError(f"cannot write {csv_path} ({one_line(exc)})") from None
    save_map(grid, yaml_path, image_name=image_name)
    return TrackSource(
        name=name,
        layout=LAYOUT_PAPER,
        yaml_path=yaml_path,
        centerline_path=csv_path,
        raceline_path=None,
        where=where_of(folder),
    )


@dataclass(frozen=True)
class TrackRecipe:
    """The :func:`write_track` arguments that remake a track: every one is given, so a
    change of the defaults does not change what a recipe makes."""

    name: str
    seed: int
    length: float
    width: float
    resolution: float


def read_recipe(path: str | os.PathLike[str]) -> TrackRecipe:
    """Read a recipe: a YAML mapping with exactly the :class:`TrackRecipe` fields.

    Raises:
        TrackGenerationError: unreadable or malformed file, a missing or unknown key, or a
            value of the wrong type (one line naming the file).
    """
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise TrackGenerationError(f"{path}: cannot read recipe ({one_line(exc)})") from None
    names = [f.name for f in fields(TrackRecipe)]
    if not isinstance(doc, dict):
        raise TrackGenerationError(f"{path}: a recipe is a mapping of {', '.join(names)}")
    unknown = sorted(str(k) for k in doc if k not in names)
    missing = [k for k in names if k not in doc]
    if unknown or missing:
        problem = f"unknown key '{unknown[0]}'" if unknown else f"missing key '{missing[0]}'"
        raise TrackGenerationError(f"{path}: {problem} (a recipe has {', '.join(names)})")

    def value(key: str, kinds: type | tuple[type, ...], what: str):
        got = doc[key]
        if isinstance(got, bool) or not isinstance(got, kinds):
            raise TrackGenerationError(f"{path}: '{key}' must be {what}, got {got!r}")
        return got

    return TrackRecipe(
        name=value("name", str, "a string"),
        seed=value("seed", int, "a whole number"),
        length=float(value("length", (int, float), "a number")),
        width=float(value("width", (int, float), "a number")),
        resolution=float(value("resolution", (int, float), "a number")),
    )
