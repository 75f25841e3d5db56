"""Follow-The-Gap on synthetic scans computed analytically (rays against line-segment walls).

The car sits at the origin facing +x (y left); walls are segments in that frame.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lmrace.core.config import LidarConfig, RunConfig, load_run_config
from lmrace.core.planners.base import Action, Planner, ScanObservation, build_planner
from lmrace.core.planners.ftg import FollowTheGap, FTGConfig
from lmrace.core.planners.registry import planner_spec

LIDAR = LidarConfig()
ANGLES = LIDAR.angles()
HALF = 0.9  # track half-width of the paper's maps (m)


def cast(walls: list[tuple[tuple[float, float], tuple[float, float]]]) -> np.ndarray:
    """Exact ranges of the LiDAR beams from the origin against segments; max_range if no hit."""
    d = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)  # (n, 2)
    best = np.full(ANGLES.size, LIDAR.max_range)
    for p, q in walls:
        p, q = np.asarray(p, float), np.asarray(q, float)
        e = q - p
        # origin + t d = p + s e  ->  t d - s e = p
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p[0] * (-e[1]) - p[1] * (-e[0])) / den
            s = (d[:, 0] * p[1] - d[:, 1] * p[0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit & (t < best), t, best)
    return best


def straight(offset: float = 0.0) -> np.ndarray:
    """A straight corridor of half-width HALF, the car ``offset`` metres right of its centre."""
    left, right = HALF + offset, -HALF + offset
    return cast([((-5.0, left), (60.0, left)), ((-5.0, right), (60.0, right))])


def left_turn() -> np.ndarray:
    """Straight for 3 m (to the corner's centre line), then a 90 degree turn to the left."""
    x_in, x_out = 3.0 - HALF, 3.0 + HALF
    return cast(
        [
            ((-5.0, HALF), (x_in, HALF)),  # inner (left) wall
            ((x_in, HALF), (x_in, 20.0)),
            ((-5.0, -HALF), (x_out, -HALF)),  # outer (right) wall
            ((x_out, -HALF), (x_out, 20.0)),
        ]
    )


def mirrored(scan: np.ndarray) -> np.ndarray:
    """The scan of the mirror-image world (y -> -y): beam i <-> beam n-1-i."""
    return scan[::-1].copy()


def planner(**changes) -> FollowTheGap:
    return FollowTheGap(dataclasses.replace(FTGConfig(), **changes), ANGLES)


def act(p: FollowTheGap, scan: np.ndarray, speed: float = 3.0) -> Action:
    return p.plan(ScanObservation(scan=scan, speed=speed))


# ----------------------------------------------------------------- geometry


def test_cast_is_exact_on_a_straight_corridor():
    scan = straight()
    i = int(np.argmin(np.abs(ANGLES - math.pi / 2)))
    assert scan[i] == pytest.approx(HALF / math.sin(ANGLES[i]), rel=1e-9)
    assert scan[int(np.argmin(np.abs(ANGLES)))] == LIDAR.max_range  # open ahead


def test_centred_straight_corridor_goes_straight():
    a = act(planner(), straight())
    assert abs(a.steer) < 0.02
    assert a.speed == FTGConfig().fast_speed


def test_left_turn_steers_left():
    a = act(planner(), left_turn())
    assert a.steer > 0.0


def test_right_turn_steers_right():
    a = act(planner(), mirrored(left_turn()))
    assert a.steer < 0.0


@pytest.mark.parametrize("offset", [0.3, 0.5])
def test_car_right_of_centre_steers_left(offset):
    assert act(planner(), straight(offset)).steer > 0.0
    assert act(planner(), straight(-offset)).steer < 0.0  # left of centre steers right


def two_openings() -> np.ndarray:
    """A post 0.6 m away at +0.5 rad, in a room whose far wall is a 64-gon of radius 8 m.

    The bubble round the post splits the view: left of it a narrow gap (~0.57 rad), right
    of it a wide one (~1.56 rad). The author's leftmost rule takes the narrow one.
    """
    k = np.arange(65) * 2 * np.pi / 64
    ring = 8.0 * np.stack([np.cos(k), np.sin(k)], axis=1)
    walls = [(tuple(ring[i]), tuple(ring[i + 1])) for i in range(64)]
    c = 0.6 * np.array([math.cos(0.5), math.sin(0.5)])
    n = np.array([-math.sin(0.5), math.cos(0.5)]) * 0.05
    walls.append((tuple(c - n), tuple(c + n)))
    return cast(walls)


def test_best_gap_is_the_wide_one_not_the_leftmost():
    p = planner()
    a = act(p, two_openings())
    s, e = p.last_gap
    assert p.angles[s] < p.angles[e - 1] < 0.0  # the wide, right-hand gap
    assert a.steer < 0.0


def test_leftmost_rule_reproduces_the_author_bug():
    p = planner(gap_rule="leftmost")
    assert act(p, two_openings()).steer > 0.0
    assert p.angles[p.last_gap[0]] > 0.5


@pytest.mark.parametrize("rule", ["area", "widest"])
def test_area_and_width_rules_prefer_the_wide_gap(rule):
    assert act(planner(gap_rule=rule), two_openings()).steer < 0.0


def test_target_stays_inside_a_gap_shorter_than_the_window():
    # a dead end except for a 0.15 rad slot (~34 beams < the 80-beam window) at -0.3 rad
    scan = np.full(ANGLES.size, 0.25)
    slot = np.abs(ANGLES + 0.3) < 0.075
    scan[slot] = 6.0
    scan[np.argmin(np.abs(ANGLES - 1.0))] = 0.2  # the nearest point, far from the slot
    p = planner()
    a = act(p, scan)
    s, e = p.last_gap
    assert e - s < 80
    assert s <= p.last_target < e
    assert slot[p._lo + p.last_target]
    assert a.steer == pytest.approx(FTGConfig().steering_gain * p.angles[p.last_target])


def test_steering_uses_the_true_beam_angles():
    # a single deep direction at +0.2 rad: the command is gain x 0.2, not 1.336 x that
    scan = np.full(ANGLES.size, 1.0)
    scan[np.abs(ANGLES - 0.2) < 0.3] = 5.0
    scan[np.argmin(np.abs(ANGLES + 1.5))] = 0.5
    p = planner()
    a = act(p, scan)
    assert p.angles[p.last_target] == pytest.approx(0.2, abs=0.01)
    assert a.steer == pytest.approx(0.6678 * 0.2, abs=0.01)


# ----------------------------------------------------------------- speed rule


def test_speed_follows_the_steering_thresholds():
    p = planner(lateral_accel=0.0)
    cfg = p.cfg
    assert p._speed(0.0) == cfg.fast_speed
    assert p._speed(0.1) == cfg.straight_speed
    assert p._speed(-0.3) == cfg.corner_speed


def test_continuous_speed_rule_keeps_the_lateral_acceleration():
    p = planner()
    cfg = p.cfg
    assert p._speed(0.0) == cfg.fast_speed
    assert p._speed(0.0) == p._speed(1e-9) == cfg.fast_speed  # clipped
    v = p._speed(-0.2)
    assert cfg.corner_speed < v < cfg.fast_speed
    assert v * v * np.tan(0.2) / cfg.wheelbase == pytest.approx(cfg.lateral_accel)


def test_a_gentler_speed_rule_is_gentler_at_full_lock_too():
    assert planner()._speed(0.4) == planner().cfg.corner_speed  # the author's 3 m/s
    gentle = planner(lateral_accel=4.0)
    v = gentle._speed(-0.4)
    assert v < gentle.cfg.corner_speed
    assert v * v * np.tan(0.4) / gentle.cfg.wheelbase == pytest.approx(4.0, rel=1e-3)


# ----------------------------------------------------------------- robustness


def test_all_obstacle_scan_gives_a_safe_bounded_command():
    p = planner()
    a = act(p, np.full(ANGLES.size, 0.2))
    cfg = p.cfg
    assert math.isfinite(a.steer) and abs(a.steer) <= cfg.max_steer
    assert abs(a.steer) < 0.02  # uniform scan: straight on
    assert 0.0 <= a.speed <= cfg.corner_speed
    assert p.stats() == {"no_gap_steps": 1}
    p.reset()
    assert p.stats() == {"no_gap_steps": 0}


def test_nan_and_inf_do_not_crash():
    rng = np.random.default_rng(0)
    scan = straight()
    scan[rng.choice(scan.size, 200, replace=False)] = np.nan
    scan[rng.choice(scan.size, 50, replace=False)] = np.inf
    scan[rng.choice(scan.size, 20, replace=False)] = -np.inf
    p = planner()
    for s in (scan, np.full(ANGLES.size, np.nan), np.full(ANGLES.size, np.inf), -scan):
        a = act(p, s)
        assert math.isfinite(a.steer) and abs(a.steer) <= p.cfg.max_steer
        assert math.isfinite(a.speed) and a.speed >= 0.0


@settings(max_examples=200, deadline=None)
@given(
    arrays(
        np.float64,
        ANGLES.size,
        elements=st.floats(-1.0, 40.0) | st.sampled_from([np.nan, np.inf, -np.inf]),
    ),
    st.sampled_from(["area", "widest", "deepest", "leftmost"]),
    st.floats(0.0, 1.0),
)
def test_any_scan_gives_a_bounded_command(scan, rule, radius):
    p = planner(gap_rule=rule, bubble_radius=radius)
    a = act(p, scan)
    cfg = p.cfg
    assert abs(a.steer) <= cfg.max_steer
    assert 0.0 <= a.speed <= max(cfg.fast_speed, cfg.straight_speed, cfg.corner_speed)
    assert p.last_target >= 0


def test_radius_bubble_grows_as_the_obstacle_nears():
    p = planner(bubble_angle=0.0, bubble_radius=0.5)
    widths = []
    for offset in (0.0, 0.3, 0.5):  # nearest wall at 0.9, 0.6, 0.4 m on the right
        act(p, straight(offset))
        s, _ = p.last_gap
        widths.append(p.angles[s])  # right edge of the gap = left edge of the bubble
    assert widths[0] < widths[1] < widths[2]
    assert widths[2] == pytest.approx(0.0, abs=0.01)  # d <= R: the whole half-plane


def test_wrong_scan_length_is_rejected():
    with pytest.raises(ValueError, match="shape"):
        act(planner(), np.ones(100))


# ----------------------------------------------------------------- protocol and config


def test_protocol_and_registry():
    spec = planner_spec("ftg")
    assert spec.needs_map is False and spec.config_cls is FTGConfig
    config = load_run_config(FTGConfig)
    assert config.planner == FTGConfig()
    p = build_planner(spec, config)
    assert isinstance(p, Planner) and p.needs_map is False
    a = p.plan(ScanObservation(scan=straight(), speed=0.0))
    assert isinstance(a, Action)
    assert type(a.steer) is float and type(a.speed) is float
    assert set(p.stats()) == {"no_gap_steps"}


def test_factory_reads_the_beam_angles_from_the_lidar_config():
    lidar = LidarConfig(num_beams=541, fov=4.7)
    p = build_planner(planner_spec("ftg"), RunConfig(lidar=lidar, planner=FTGConfig()))
    assert p.increment == pytest.approx(4.7 / 540)
    assert abs(p.angles).max() <= FTGConfig().view_half_angle + 1e-9
    assert p._bubble_beams == round(0.697 / (4.7 / 540))


def test_default_view_keeps_the_author_810_beams():
    p = planner()
    assert (p._lo, p._hi) == (135, 945)
    assert p._bubble_beams == 160 and p._bp_k == 80 and p._min_gap_beams == 6


@pytest.mark.parametrize(
    "changes", [{"max_steer": 0.0}, {"smoothing_beams": 0}, {"obstacle_range": 20.0}]
)
def test_invalid_config_is_rejected(changes):
    with pytest.raises(ValueError):
        FTGConfig(**changes)


def test_bad_override_is_a_config_error():
    from lmrace.core.config import ConfigError

    for text in ("planner.gap_rule=biggest", "planner.max_steer=-1", "planner.nope=1"):
        with pytest.raises(ConfigError):
            load_run_config(FTGConfig, None, overrides=[text])
    cfg = load_run_config(FTGConfig, None, overrides=["planner.gap_rule=leftmost"])
    assert cfg.planner.gap_rule == "leftmost"


def test_plan_is_timed_under_planning():
    from lmrace.core.timing import Timers

    timers = Timers()
    p = FollowTheGap(FTGConfig(), ANGLES, timers)
    for _ in range(3):
        act(p, straight())
    assert timers.samples_us("planning").size == 3
