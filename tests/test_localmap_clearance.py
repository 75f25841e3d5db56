"""The corridor capped by the scan points beside its nodes (lmrace.core.localmap_clearance)."""

from __future__ import annotations

import numpy as np
import pytest

from lmrace.core.localmap_clearance import clear_widths
from lmrace.core.localmap_geometry import scan_points

SPACING = 0.4


def straight(n: int = 26) -> tuple[np.ndarray, np.ndarray]:
    """Nodes along x from the origin, 1 m half-widths on both sides."""
    x = SPACING * np.arange(n)
    return np.column_stack([x, np.zeros(n)]), np.ones((n, 2))


def walls(half_width: float = 1.0, step: float = 0.05, length: float = 10.0) -> np.ndarray:
    x = np.arange(0.0, length, step)
    return np.vstack(
        [np.column_stack([x, np.full_like(x, half_width)]),
         np.column_stack([x, np.full_like(x, -half_width)])]
    )  # fmt: skip


def test_walls_where_the_widths_say_change_nothing():
    points, widths = straight()
    out = clear_widths(points, widths, walls(), reach=8.0, band=0.3)
    np.testing.assert_allclose(out, widths)


def test_a_wall_tip_inside_the_corridor_caps_the_nodes_beside_it_only():
    points, widths = straight()
    tip = np.array([[2.0, 0.45]])  # beside the node at x = 2.0 (index 5), left of it
    out = clear_widths(points, widths, np.vstack([walls(), tip]), reach=8.0, band=0.3)
    beside = np.abs(points[:, 0] - 2.0) <= 0.3
    assert out[beside, 1] == pytest.approx(0.45)
    np.testing.assert_allclose(out[~beside], widths[~beside])
    np.testing.assert_allclose(out[:, 0], widths[:, 0])  # the right side is untouched


def test_the_slack_is_added_to_the_lateral_distance():
    points, widths = straight()
    out = clear_widths(points, widths, np.array([[2.0, -0.45]]), 8.0, 0.3, slack=0.1)
    assert out[5, 0] == pytest.approx(0.55)


def test_nodes_beyond_the_reach_are_left_alone():
    points, widths = straight()
    tip = np.array([[6.0, 0.3]])  # beside the node at 6 m
    np.testing.assert_allclose(clear_widths(points, widths, tip, 5.0, 0.3), widths)
    assert clear_widths(points, widths, tip, 7.0, 0.3)[15, 1] == pytest.approx(0.3)


def test_a_bend_follows_its_normals():
    """On a circle of radius 3 with walls 1 m either side, the inner wall is nowhere closer
    than its width, the outer one by no more than band² / (2 (R + w))."""
    th = np.linspace(0.0, 1.5, 40)
    points = 3.0 * np.column_stack([np.sin(th), 1.0 - np.cos(th)])  # turns left
    dense = np.linspace(-0.3, 1.8, 800)
    inner = 2.0 * np.column_stack([np.sin(dense), -np.cos(dense)]) + [0.0, 3.0]
    outer = 4.0 * np.column_stack([np.sin(dense), -np.cos(dense)]) + [0.0, 3.0]
    out = clear_widths(points, np.ones((40, 2)), np.vstack([inner, outer]), 10.0, 0.3)
    assert np.all(out[1:-1, 1] == 1.0)  # the inner wall curves away from the normal
    assert np.all(out[[0, -1], 1] > 1.0 - 1e-3)  # the end nodes' one-sided tangents
    assert np.all(out[1:-1, 0] > 1.0 - 0.3**2 / (2 * 4.0) - 1e-3)


def test_no_obstacles_and_the_input_is_not_changed():
    points, widths = straight()
    before = widths.copy()
    out = clear_widths(points, widths, np.zeros((0, 2)), 8.0, 0.3)
    np.testing.assert_array_equal(out, before)
    clear_widths(points, widths, np.array([[1.0, 0.2]]), 8.0, 0.3)
    np.testing.assert_array_equal(widths, before)


def test_scan_points_keeps_the_returns_in_range_only():
    angles = np.array([-np.pi / 2, 0.0, np.pi / 4, np.pi / 2])
    ranges = np.array([2.0, np.inf, 0.0, np.nan])
    pts = scan_points(ranges, np.cos(angles), np.sin(angles), 0.0, 10.0)
    np.testing.assert_allclose(pts, [[0.0, -2.0]], atol=1e-12)
    ranges = np.array([2.0, 3.0, 12.0, 1.0])
    pts = scan_points(ranges, np.cos(angles), np.sin(angles), 0.0, 10.0)
    np.testing.assert_allclose(pts, [[0.0, -2.0], [3.0, 0.0], [0.0, 1.0]], atol=1e-12)
