"""Track geometry: projection round trip, curvature, length, resampling, boundaries,
direction, and the closed-loop lengths of the paper's tracks."""

from __future__ import annotations

import numpy as np
import pytest

from lmrace.core.maps import find_track, generate_track, load_track
from lmrace.core.track import TRACKER_SPACING, ProgressTracker, Track

ROUND_TRIP_TOL = 1e-3
"""Projection round-trip tolerance (m), from the issue."""
CIRCLE_RADIUS = 5.0
CIRCLE_NODES = 120
PAPER_LENGTHS = {"aut": 95.3, "esp": 237.3, "gbr": 202.2}
"""Closed-loop centre-line lengths of the paper's tracks (m)."""
PAPER_LENGTH_TOL = 0.5


def circle(
    radius: float = CIRCLE_RADIUS,
    n: int = CIRCLE_NODES,
    clockwise: bool = False,
    widths: tuple[float, float] = (1.0, 1.0),
) -> Track:
    """A circle of ``radius`` through the origin's east point, counter-clockwise by default."""
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    if clockwise:
        theta = -theta
    points = radius * np.column_stack([np.cos(theta), np.sin(theta)])
    return Track(points, np.tile(widths, (n, 1)), name="circle")


@pytest.fixture(scope="module")
def generated() -> Track:
    points, widths, _ = generate_track("t", seed=5, length=60.0)
    return Track(points, widths, name="t")


def cyclic_gap(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """|a - b| on a loop of ``length``."""
    d = np.mod(a - b, length)
    return np.minimum(d, length - d)


def round_trip(track: Track, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    points = track.at(s) + d[:, None] * track.normal_at(s)
    s2, d2 = track.project(points)
    return cyclic_gap(s2, s, track.length), np.abs(d2 - d)


def test_project_round_trip_on_generated_track(generated: Track) -> None:
    rng = np.random.default_rng(0)
    half = generated.widths.min(axis=1).min()
    s = rng.uniform(0.0, generated.length, 4000)
    d = rng.uniform(-0.95, 0.95, s.size) * half
    ds, dd = round_trip(generated, s, d)
    assert ds.max() < ROUND_TRIP_TOL
    assert dd.max() < ROUND_TRIP_TOL


def test_project_round_trip_across_start_line(generated: Track) -> None:
    rng = np.random.default_rng(1)
    half = generated.widths.min()
    s = np.concatenate(
        [rng.uniform(0.0, 0.5, 500), rng.uniform(generated.length - 0.5, generated.length, 500)]
    )
    s = np.concatenate([s, [0.0, generated.length - 1e-9]])
    d = rng.uniform(-0.95, 0.95, s.size) * half
    ds, dd = round_trip(generated, s, d)
    assert ds.max() < ROUND_TRIP_TOL
    assert dd.max() < ROUND_TRIP_TOL
    s_single, d_single = generated.project(generated.at(0.0) + 0.3 * generated.normal_at(0.0))
    assert cyclic_gap(np.array(s_single), np.array(0.0), generated.length) < ROUND_TRIP_TOL
    assert d_single == pytest.approx(0.3, abs=ROUND_TRIP_TOL)


def test_circle_curvature_and_length() -> None:
    track = circle()
    s = np.linspace(0.0, track.length, 1000, endpoint=False)
    assert np.allclose(track.curvature_at(s), 1.0 / CIRCLE_RADIUS, rtol=0.01)
    assert track.length == pytest.approx(2.0 * np.pi * CIRCLE_RADIUS, rel=1e-4)
    clockwise = circle(clockwise=True)
    assert np.allclose(clockwise.curvature_at(s), -1.0 / CIRCLE_RADIUS, rtol=0.01)


def test_resample_spacing(generated: Track) -> None:
    spacing = 0.1
    resampled = generated.resample(spacing)
    steps = np.diff(np.append(resampled.s, resampled.length))
    assert np.allclose(steps, spacing, rtol=0.02)
    assert resampled.length == pytest.approx(generated.length, rel=1e-4)


def test_boundaries_at_the_widths() -> None:
    right, left = 0.4, 1.2
    track = circle(widths=(right, left))
    left_r = np.linalg.norm(track.left_boundary, axis=1)
    right_r = np.linalg.norm(track.right_boundary, axis=1)
    # Counter-clockwise: left is towards the centre.
    assert np.allclose(left_r, CIRCLE_RADIUS - left, atol=1e-4)
    assert np.allclose(right_r, CIRCLE_RADIUS + right, atol=1e-4)
    assert np.allclose(np.linalg.norm(track.left_boundary - track.points, axis=1), left)
    assert np.allclose(np.linalg.norm(track.right_boundary - track.points, axis=1), right)


def test_clockwise_detection() -> None:
    assert circle().clockwise is False
    assert circle(clockwise=True).clockwise is True
    points, widths, _ = generate_track("t", seed=5, length=60.0)
    forward = Track(points, widths)
    backward = Track(points[::-1], widths[::-1])
    assert forward.clockwise != backward.clockwise


@pytest.mark.parametrize("name", sorted(PAPER_LENGTHS))
def test_paper_track_lengths(real_maps_dir, name: str) -> None:
    folder = real_maps_dir(name)
    track = load_track(find_track(name, [folder]))
    assert track.length == pytest.approx(PAPER_LENGTHS[name], abs=PAPER_LENGTH_TOL)


def chord_projection(track: Track, point: np.ndarray) -> float:
    """Brute force: arc length of the nearest point on all the tracker's chords (m)."""
    s, pts = track.dense(TRACKER_SPACING)
    seg = np.roll(pts, -1, axis=0) - pts
    t = np.clip(((point - pts) * seg).sum(axis=1) / (seg * seg).sum(axis=1), 0.0, 1.0)
    d2 = ((pts + t[:, None] * seg - point) ** 2).sum(axis=1)
    j = int(np.argmin(d2))
    return float(np.mod(s[j] + t[j] * (track.length / s.size), track.length))


def test_progress_tracker_follows_a_car_and_finds_it_after_a_jump(generated: Track) -> None:
    """Windowed O(1) updates equal the brute-force nearest chord point, across the start
    line and with lateral offsets; a jump out of the window gives the spline projection
    (the global search), and the windowed search goes on from there."""
    tracker = ProgressTracker(generated)
    spacing = generated.length / generated.dense(TRACKER_SPACING)[0].size
    rng = np.random.default_rng(3)
    s = 0.0
    jumps = 0
    for k in range(1500):
        jump = k % 250 == 249
        s += rng.uniform(20.0, 40.0) if jump else rng.uniform(0.0, 0.4)
        jumps += jump
        point = generated.at(s) + rng.uniform(-0.5, 0.5) * generated.normal_at(s)
        got = tracker.update(point)
        assert 0.0 <= got < generated.length
        expected = generated.project(point)[0] if jump else chord_projection(generated, point)
        assert cyclic_gap(np.array(got), np.array(expected), generated.length) < 1e-9, k
        centre = tracker.index_array[0] * spacing  # the window follows the car
        assert cyclic_gap(np.array(centre), np.array(got), generated.length) < spacing
    assert jumps == 6 and s > generated.length  # several laps of the loop
