"""Pure pursuit."""

from __future__ import annotations

import numpy as np
import pytest

from lmrace.core.control import (
    PurePursuit,
    PurePursuitParams,
    lookahead_point,
    nearest_point,
    pure_pursuit_steer,
    speed_at,
)

WHEELBASE = 0.33


def circle(radius: float, n: int) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.c_[radius * np.cos(th), radius * np.sin(th)]


def test_straight_line_gives_zero_steer() -> None:
    x = np.linspace(0.0, 20.0, 101)
    pp = PurePursuit(np.c_[x, np.zeros_like(x)], np.full(101, 5.0), closed=False)
    steer, speed = pp.control(np.array([3.0, 0.0, 0.0]), 6.0)
    assert steer == 0.0 and speed == pytest.approx(5.0)
    assert pp.lookahead == pytest.approx([3.0 + 0.6 + 0.0875 * 6.0, 0.0])


@pytest.mark.parametrize("radius", [3.0, 10.0])
def test_circle_gives_its_steering_angle(radius: float) -> None:
    path = circle(radius, int(2 * np.pi * radius / 0.2))
    pp = PurePursuit(path, np.full(path.shape[0], 4.0), PurePursuitParams(max_steer=None))
    for ang in (0.3, 2.0, 5.5):
        pose = np.array([radius * np.cos(ang), radius * np.sin(ang), ang + np.pi / 2])
        steer, _ = pp.control(pose, 4.0)
        assert steer == pytest.approx(np.arctan(WHEELBASE / radius), rel=0.02)


def test_steering_law_matches_the_arc_through_the_point() -> None:
    # a point at angle α and distance ℓ: δ = atan(2 L sin α / ℓ) = atan(L / R), R = ℓ² / (2 y)
    ell, alpha = 1.5, 0.4
    point = ell * np.array([np.cos(alpha), np.sin(alpha)])
    delta = pure_pursuit_steer(np.zeros(3), point, WHEELBASE)
    assert delta == pytest.approx(np.arctan(2 * WHEELBASE * np.sin(alpha) / ell))
    radius = ell**2 / (2 * point[1])
    assert delta == pytest.approx(np.arctan(WHEELBASE / radius))
    rotated = pure_pursuit_steer(
        np.array([1.0, 2.0, 1.0]),
        np.array([1.0, 2.0]) + ell * np.array([np.cos(1.0 + alpha), np.sin(1.0 + alpha)]),
        WHEELBASE,
    )
    assert rotated == pytest.approx(delta)


def test_lookahead_wraps_on_closed_paths() -> None:
    path = circle(5.0, 157)
    # the car in the middle of segment 155: the lookahead lies beyond index 0
    position = 0.5 * (path[155] + path[156])
    i, t, dist = nearest_point(path, position, True)
    assert i == 155 and t == pytest.approx(0.5) and dist < 1e-9
    point, j, _ = lookahead_point(path, position, True, i, t, 1.0)
    assert j < 10
    assert np.hypot(*(point - position)) == pytest.approx(1.0)


def test_lookahead_clamps_at_the_end_of_open_paths() -> None:
    x = np.linspace(0.0, 5.0, 26)
    path = np.c_[x, np.zeros_like(x)]
    point, j, t = lookahead_point(path, np.array([4.8, 0.0]), False, 24, 0.0, 1.0)
    assert point == pytest.approx([5.0, 0.0]) and j == 24 and t == 1.0


def test_lookahead_exit_far_along_short_segments() -> None:
    """The walk takes the exit root wherever it lies beyond the nearest segment, from its
    start (t = 0) on every later segment: a 10 m segment, then 0.1 m ones turning 60°."""
    u = 0.1 * np.arange(1, 31)
    path = np.vstack([[0.0, 0.0], [10.0, 0.0], np.c_[10.0 + 0.5 * u, np.sqrt(0.75) * u]])
    car = np.array([9.9, 0.0])
    i, t, _ = nearest_point(path, car, False)
    point, j, _ = lookahead_point(path, car, False, i, t, 0.95)
    assert (i, j) == (0, 9)
    assert np.hypot(*(point - car)) == pytest.approx(0.95)


def test_off_path_car_uses_the_point_along_the_path() -> None:
    x = np.linspace(0.0, 10.0, 51)
    path = np.c_[x, np.zeros_like(x)]
    position = np.array([2.0, 3.0])  # 3 m off a 1 m lookahead circle
    i, t, _ = nearest_point(path, position, False)
    point, _, _ = lookahead_point(path, position, False, i, t, 1.0)
    assert point == pytest.approx([3.0, 0.0])


def test_windowed_search_matches_full_scan() -> None:
    rng = np.random.default_rng(3)
    path = circle(30.0, 940) * np.array([1.0, 0.6])
    pp = PurePursuit(path, np.linspace(2.0, 8.0, 940))
    for ang in np.linspace(0.0, 4 * np.pi, 300):
        position = np.array([30 * np.cos(ang), 18 * np.sin(ang)]) + rng.normal(0, 0.1, 2)
        assert pp.nearest(position)[:2] == nearest_point(path, position, True)[:2]


def test_far_jump_triggers_a_rescan() -> None:
    path = circle(30.0, 940)
    pp = PurePursuit(path, np.full(940, 5.0))
    pp.nearest(path[0])
    i, _, dist = pp.nearest(path[470] + 0.01)
    assert i in (469, 470) and dist < 0.02


def test_speed_interpolates_the_profile() -> None:
    speeds = np.array([2.0, 4.0, 6.0])
    assert speed_at(speeds, False, 0, 0.25) == pytest.approx(2.5)
    assert speed_at(speeds, True, 2, 0.5) == pytest.approx(4.0)  # wraps to the first
    x = np.array([0.0, 1.0, 2.0])
    pp = PurePursuit(np.c_[x, np.zeros(3)], speeds, closed=False)
    assert pp.control(np.array([0.5, 0.0, 0.0]), 1.0)[1] == pytest.approx(3.0)


def test_friction_cap_and_steering_clip() -> None:
    path = circle(1.0, 60)
    params = PurePursuitParams(max_steer=0.2, cap_accel=1.2 * 9.81)
    pp = PurePursuit(path, np.full(60, 8.0), params)
    steer, speed = pp.control(np.array([1.0, 0.0, np.pi / 2]), 2.0)
    assert steer == pytest.approx(0.2)
    assert speed == pytest.approx(np.sqrt(1.2 * 9.81 * WHEELBASE / np.tan(0.2)))


def test_reset_forgets_the_window() -> None:
    path = circle(10.0, 300)
    pp = PurePursuit(path, np.full(300, 5.0))
    pp.control(np.array([10.0, 0.0, np.pi / 2]), 3.0)
    pp.reset()
    assert pp._last is None
