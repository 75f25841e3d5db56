"""The local two-stage planner: contract, plans on synthetic scans, fallbacks, a real lap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lmrace.core.config import RunConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator
from lmrace.core.mincurv import InfeasibleError
from lmrace.core.planners.base import MapAccessError, ScanObservation, build_planner
from lmrace.core.planners.local_tracking import shape_speed
from lmrace.core.planners.local_two_stage import LocalTwoStage
from lmrace.core.planners.registry import planner_spec
from lmrace.core.simulator import Simulator
from lmrace.core.timing import NULL_TIMERS

SPEC = planner_spec("local-two-stage")


def straight_corridor(length: float = 40.0, half_width: float = 1.0, res: float = 0.05):
    ncols, nrows = int(length / res), int(6 * half_width / res)
    occupied = np.ones((nrows, ncols), dtype=bool)
    y = (np.arange(nrows) + 0.5) * res - 3 * half_width
    occupied[np.abs(y) < half_width, 1:-1] = False
    return OccupancyGrid(occupied=occupied, resolution=res, origin=(0.0, -3 * half_width))


def planner(*overrides: str) -> LocalTwoStage:
    cfg = resolve_config(SPEC, None, list(overrides))
    return build_planner(SPEC, cfg)  # type: ignore[return-value]


def plan_on(p: LocalTwoStage, scan: np.ndarray, speed: float):
    """The plan ``p`` makes on one scan (what ``snapshot`` records)."""
    p.plan(ScanObservation(scan, speed))
    return p.snapshot()


def corridor_scan(x: float = 5.0, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    grid = straight_corridor()
    return ScanSimulator(grid, RunConfig().lidar).scan(np.array([x, y, yaw]))


def test_planner_cannot_receive_the_track_or_the_pose():
    assert SPEC.needs_map is False
    cfg = resolve_config(SPEC)
    planner = build_planner(SPEC, cfg, track=object(), grid=object())  # withheld, not passed
    assert isinstance(planner, LocalTwoStage)
    from lmrace.core.planners.base import PlannerContext

    with pytest.raises(MapAccessError):
        _ = PlannerContext(cfg, name=SPEC.name).track
    seen = []

    class Spy(LocalTwoStage):
        def plan(self, obs):
            seen.append(obs)
            return super().plan(obs)

    from lmrace.core.track import Track

    th = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    track = Track(np.c_[20 + 18 * np.sin(th), -0.3 * np.cos(th)], np.full((200, 2), 0.1))
    sim = Simulator(track, straight_corridor(), cfg)
    sim.run_lap(Spy(cfg.planner, cfg.lidar.angles(), NULL_TIMERS), 0.0)
    assert seen and all(type(o) is ScanObservation for o in seen)
    assert not any(hasattr(o, "pose") or hasattr(o, "track") for o in seen)


def test_straight_corridor_gives_a_straight_fast_plan():
    p = planner()
    plan = plan_on(p, corridor_scan(), 3.0)
    assert plan.source == "raceline"
    assert np.abs(plan.path[:, 1]).max() < 0.1
    assert plan.speeds.max() > 6.0
    action = p.track(plan, 3.0)
    assert abs(action.steer) < 0.02 and action.speed > 3.0


@pytest.mark.parametrize(
    "mode, bound",
    [("stop", 0.0), ("corner", math.sqrt(0.6 * 8.5 / 0.8)), ("free", 8.0)],
)
def test_end_speed_condition(mode, bound):
    plan = plan_on(planner(f"planner.end_speed={mode}"), corridor_scan(), 3.0)
    assert plan.speeds[-1] <= bound + 1e-9
    if mode != "free":
        assert plan.speeds[-1] == pytest.approx(bound, abs=1e-6)


def test_offset_car_steers_back_to_the_middle():
    left = planner().track(plan_on(planner(), corridor_scan(y=0.5), 3.0), 3.0)
    right = planner().track(plan_on(planner(), corridor_scan(y=-0.5), 3.0), 3.0)
    assert left.steer < 0 < right.steer


def test_fallbacks_are_counted_in_order(monkeypatch):
    p = planner()
    scan = corridor_scan()

    def fail(*args, **kwargs):
        raise InfeasibleError("forced")

    monkeypatch.setattr(p.mincurv, "solve", fail)
    first = p.plan(ScanObservation(scan, 3.0))
    assert p.counts["fallback_centreline"] == 1 and p.counts["qp_failures"] == 1
    second = p.plan(ScanObservation(scan, 3.0))
    assert p.counts["fallback_previous"] == 1 and p.counts["qp_failures"] == 2
    assert p.stats()["fallbacks"] == 2
    assert first.speed > 0 and second.speed > 0
    p.reset()
    assert sum(p.stats().values()) == 0


def test_empty_scan_stops_safely():
    p = planner()
    action = p.plan(ScanObservation(np.full(1080, 30.0), 2.0))
    assert action.speed == 0.0 and action.steer == 0.0
    assert p.stats()["fallback_stop"] == 1


def test_completes_a_lap_on_a_bundled_track():
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    cfg = resolve_config(SPEC)
    log = run_race(circuit, SPEC, cfg, laps=1).laps[0]
    assert log.status == "complete", log
    assert log.stats["fallbacks"] <= 0.01 * log.steps


# --------------------------------------------------------------------------- smooth commands


def cut(scan: np.ndarray, reach: float) -> np.ndarray:
    """The scan with every return beyond ``reach`` lost (as if hidden)."""
    out = scan.copy()
    out[out > reach] = RunConfig().lidar.max_range
    return out


def test_memory_extends_a_map_that_sees_less_than_the_last_one():
    p = planner()
    p.plan(ScanObservation(corridor_scan(), 0.0))
    long_map = p.snapshot()
    p.plan(ScanObservation(cut(corridor_scan(), 6.0), 0.0))
    plan = p.snapshot()
    assert plan.local_map.total_m < long_map.local_map.total_m - 3.0
    assert plan.reference.shape[0] > plan.local_map.n
    assert plan.reference[-1, 0] == pytest.approx(long_map.reference[-1, 0], abs=0.5)
    assert plan.path[-1, 0] > plan.local_map.centre[-1, 0] + 3.0
    assert p.counts["memory_extended"] == 1 and p.counts["memory_rejected"] == 0
    alone = planner("planner.map_memory=false")
    alone.plan(ScanObservation(corridor_scan(), 0.0))
    alone.plan(ScanObservation(cut(corridor_scan(), 6.0), 0.0))
    assert alone.snapshot().reference.shape[0] == alone.snapshot().local_map.n


def test_a_scan_too_short_to_measure_the_width_projects_at_the_last_measured_one():
    """A 2.4 m corridor: the first scan measures its width; the next sees its right wall
    only beside the car (too few pairs to measure), and its unseen wall is projected at
    the remembered 2.4 m, not at the nominal 1.8 m that would move the centre line
    0.3 m towards the left wall."""
    grid = straight_corridor(half_width=1.2)
    scan = ScanSimulator(grid, RunConfig().lidar).scan(np.array([5.0, 0.0, 0.0]))
    angles = RunConfig().lidar.angles()
    short = scan.copy()
    hidden = (angles < 0.0) & (scan * np.cos(angles) > 0.6)  # right wall beyond x = 0.6 m
    short[hidden] = RunConfig().lidar.max_range
    for memory, width in (("true", 2.4), ("false", 1.8)):
        p = planner(f"planner.width_memory={memory}")
        first = plan_on(p, scan, 0.0).local_map
        assert first.measured_width == pytest.approx(2.4, abs=0.05)
        lm = plan_on(p, short, 0.0).local_map
        assert math.isnan(lm.measured_width) and lm.projected.any()
        np.testing.assert_allclose(lm.widths[lm.projected], width / 2, atol=1e-9)
        off_centre = np.median(np.abs(lm.centre[lm.projected, 1]))
        assert off_centre == pytest.approx((2.4 - width) / 2, abs=0.05)


def test_memory_moves_with_the_car_and_is_dropped_when_contradicted():
    p = planner()
    p.plan(ScanObservation(corridor_scan(x=5.0), 0.0))
    end = p.snapshot().reference[-1, 0]
    # 4 m/s for one 0.04 s period straight ahead: the memory moves 0.16 m back
    p.plan(ScanObservation(cut(corridor_scan(x=5.16), 6.0), 4.0))
    assert p.snapshot().reference[-1, 0] == pytest.approx(end - 0.16, abs=0.05)
    # a map 0.8 m to the side of the memory (another wall taken) replaces it
    p.plan(ScanObservation(cut(corridor_scan(x=5.16, y=0.8), 6.0), 0.0))
    assert p.counts["memory_rejected"] == 1
    assert p.snapshot().reference.shape[0] == p.snapshot().local_map.n


def test_consistency_term_steadies_the_path_from_scan_to_scan():
    """The same pose scanned twice with independent range noise: the plain QP moves its
    path with the noise, the consistency term keeps it where it was."""
    rng = np.random.default_rng(7)
    base = corridor_scan(y=0.3, yaw=0.05)
    scans = [base + rng.normal(0.0, 0.02, base.shape) for _ in range(6)]

    def motion(weight: str) -> float:
        p = planner(f"planner.consistency_weight={weight}", "planner.map_memory=false")
        paths = []
        for scan in scans:
            p.plan(ScanObservation(scan, 0.0))
            paths.append(p.snapshot().path)
        x = np.linspace(1.0, 8.0, 30)  # compare the paths' lateral positions at fixed x
        ys = [np.interp(x, path[:, 0], path[:, 1]) for path in paths]
        return float(np.mean([np.abs(a - b).max() for a, b in zip(ys, ys[1:], strict=False)]))

    assert motion("3.0") < 0.5 * motion("0")


def test_speed_command_is_held_near_the_car_and_filtered():
    """On a straight the rising command (v_max) passes at once but is held within the
    headroom; a filtered rise (speed_filter_rise=None) starts from the measured speed."""
    p = planner()
    speeds = [p.plan(ScanObservation(corridor_scan(), 2.0)).speed for _ in range(12)]
    cfg = p.config
    held = 2.0 + cfg.a_machine * cfg.speed_headroom
    assert all(v <= held + 1e-9 for v in speeds)
    assert speeds[0] == pytest.approx(held, abs=0.02)  # nearly straight: ~full headroom
    filtered = planner("planner.speed_filter_rise=null")
    first = filtered.plan(ScanObservation(corridor_scan(), 2.0)).speed
    gain = p.period / (cfg.speed_filter + p.period)
    assert first == pytest.approx(2.0 + gain * (8.0 - 2.0))  # from the measured speed
    free = planner("planner.speed_filter=0", "planner.speed_headroom=0")
    assert free.plan(ScanObservation(corridor_scan(), 2.0)).speed == pytest.approx(8.0)


def test_a_falling_command_is_filtered_and_a_turn_shrinks_the_headroom():
    p = planner()
    cfg = p.config
    before = p.plan(ScanObservation(corridor_scan(), 2.0)).speed
    gain = p.period / (cfg.speed_filter + p.period)
    grip = cfg.steer_cap_of(cfg.steer_cap_accel)  # headroom_grip None: the steering cap's
    assert p.headroom_grip == grip

    def shape(planner_, v_raw, speed, steer=0.0, start=before):
        return shape_speed(v_raw, speed, steer, start, planner_.period, planner_.config,
                           planner_.headroom_grip)  # fmt: skip

    assert shape(p, 0.0, 2.0) == pytest.approx(before - gain * before)  # braking
    half = math.atan(0.5 * grip * cfg.wheelbase / 4.0**2)  # v²tan δ / L = grip / 2 at 4 m/s
    assert shape(p, 8.0, 4.0, half) == pytest.approx(
        4.0 + 0.5 * cfg.a_machine * cfg.speed_headroom
    )
    assert shape(p, 8.0, 4.0, 2.0 * half) <= 4.0  # at the grip: no acceleration
    slow_rise = planner("planner.speed_filter_rise=0.4", "planner.speed_headroom=0")
    first = slow_rise.plan(ScanObservation(corridor_scan(), 2.0)).speed
    assert first == pytest.approx(2.0 + p.period / (0.4 + p.period) * (8.0 - 2.0))
    off = planner("planner.headroom_grip=0")
    assert shape(off, 8.0, 4.0, half, start=None) == pytest.approx(
        4.0 + cfg.a_machine * cfg.speed_headroom
    )


def test_the_steering_cap_reads_the_steering_before_its_clip():
    """A path that turns tighter than the car can steer: the cap on the asked-for steering
    slows the car below the cap of the clipped command (steer_cap_unclipped=false)."""
    from lmrace.core.control import steer_speed_cap
    from lmrace.core.localmap import LocalMap
    from lmrace.core.planners.local_two_stage import LocalPlan

    u = np.linspace(0.0, np.pi, 30)  # a U-turn of radius 0.3 m, 0.2 m ahead
    path = np.vstack([[[0.0, 0.0]], np.c_[0.2 + 0.3 * np.sin(u), 0.3 - 0.3 * np.cos(u)]])
    plan = LocalPlan(LocalMap.empty("test"), path, np.full(path.shape[0], 6.0), "raceline")
    free = ("planner.speed_filter=0", "planner.speed_headroom=0")
    asked, clipped = planner(*free), planner(*free, "planner.steer_cap_unclipped=false")
    a, c = asked.track(plan, 3.0), clipped.track(plan, 3.0)
    cfg = asked.config
    assert a.steer == c.steer == pytest.approx(cfg.max_steer)
    cap = cfg.steer_cap_of(cfg.steer_cap_accel)
    assert c.speed == pytest.approx(steer_speed_cap(cfg.max_steer, cap, cfg.wheelbase))
    assert a.speed < 0.9 * c.speed


def test_daqp_and_osqp_plan_the_same_path():
    daqp, osqp = planner(), planner("planner.qp_solver=osqp")
    for p in (daqp, osqp):
        p.plan(ScanObservation(corridor_scan(y=0.4, yaw=0.1), 3.0))
    assert np.abs(daqp.snapshot().path - osqp.snapshot().path).max() < 1e-5


@pytest.mark.slow
def test_commands_are_smoother_than_the_authors_on_a_bundled_track():
    """lmr1, lap 0: the default planner's speed and steering commands change less per step
    than with every smoothing option off, and it still completes the lap."""
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
    from lmrace.core.results import lap_metrics

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    off = [
        "planner.consistency_weight=0", "planner.map_memory=false", "planner.speed_filter=0",
        "planner.speed_headroom=0", "planner.lookahead_const=0.3", "planner.lookahead_speed=0.2",
    ]  # fmt: skip
    metrics = {}
    for name, sets in (("smooth", []), ("plain", off)):
        result = run_race(circuit, SPEC, resolve_config(SPEC, None, sets), laps=1)
        log = result.laps[0]
        assert log.status == "complete", name
        metrics[name] = lap_metrics(log.trace, result.period)
    smooth, plain = metrics["smooth"], metrics["plain"]
    assert smooth["speed_change_mean_mps"] < 0.7 * plain["speed_change_mean_mps"]
    assert smooth["steer_change_mean_rad"] < plain["steer_change_mean_rad"]


def test_the_steering_cap_follows_the_assumed_friction():
    from lmrace.core.control import steer_speed_cap

    free = ("planner.speed_filter=0", "planner.speed_headroom=0")
    scan = corridor_scan(y=0.6)  # off the middle: pure pursuit steers back
    for mu in (0.5, 1.0):
        p = planner(*free, f"planner.mu={mu}", "planner.steer_cap_share=0.2")
        action = p.plan(ScanObservation(scan, 2.0))
        cap = steer_speed_cap(action.steer, 0.2 * mu * p.config.ay_max, p.config.wheelbase)
        assert abs(action.steer) > 0.03 and action.speed == pytest.approx(cap)
    with pytest.raises(Exception, match="steer_cap_share"):
        planner("planner.steer_cap_share=-1")


def test_the_corridor_is_held_clear_of_a_wall_tip_the_map_does_not_show(monkeypatch):
    """A scan point inside the local map's corridor (a divider's tip its normals miss)
    narrows the corridor the QP gets beside it, to the point's lateral distance plus the
    slack path_exclusion / 2 - clearance_distance; clearance_reach=0 leaves it as mapped."""
    from lmrace.core.localmap import extract

    scan = corridor_scan()
    obstacles = np.vstack([planner()._obstacles(scan), [[3.0, 0.8]]])
    corridors = {}
    for reach in (0.0, 4.0):
        p = planner(f"planner.clearance_reach={reach}")
        local_map = extract(scan, p.angles, p.config.localmap)
        seen = []

        def spy(pts, w, _seen=seen, _solve=p.mincurv.solve, **kw):
            _seen.append((pts, w))
            return _solve(pts, w, **kw)

        monkeypatch.setattr(p.mincurv, "solve", spy)
        assert p.plan_on(local_map, 3.0, obstacles).source == "raceline"
        corridors[reach] = seen[0]
    points, mapped = corridors[0.0]
    _, capped = corridors[4.0]
    beside = np.abs(points[:, 0] - 3.0) <= 0.3
    assert beside.any() and np.all(mapped[beside, 1] > 0.95)
    slack = 0.5 * 1.0 - 0.4  # path_exclusion / 2 - clearance_distance (defaults)
    np.testing.assert_allclose(capped[beside, 1], 0.8 + slack, atol=0.02)
    far = points[:, 0] > 4.0
    np.testing.assert_allclose(capped[far], mapped[far], atol=0.03)


def test_each_step_holds_its_corridor_clear_of_its_own_scan(monkeypatch):
    """``plan`` passes the scan's returns within reach to the cap and only the mapped nodes
    are capped; ``clearance_reach=0`` skips the cap."""
    import lmrace.core.planners.local_two_stage as module
    from lmrace.core.localmap_geometry import scan_points

    scan = corridor_scan()
    clear = module.clear_corridor
    for reach, called in ((4.0, True), (0.0, False)):
        p = planner(f"planner.clearance_reach={reach}", "planner.hidden_corner=0")
        calls = []
        monkeypatch.setattr(
            module, "clear_corridor", lambda *a, _c=calls, _f=clear: _c.append(a) or _f(*a)
        )
        p.plan(ScanObservation(scan, 3.0))
        assert bool(calls) is called
        if called:
            points, _, obstacles, mapped = calls[0][:4]
            r = np.asarray(scan)
            expected = scan_points(r, np.cos(p.angles), np.sin(p.angles), 0.0, 4.0 + 0.3)
            assert mapped == points.shape[0]  # no hidden corner: every node is mapped
            assert obstacles.shape[0] >= expected.shape[0] > 0


def test_a_tip_near_the_centre_line_pushes_the_path_past_it():
    """A scan point 0.1 m left of the centre line: the corridor there lies wholly right of
    the reference, and the planned path passes at least clearance_distance from the point
    at the nodes beside it."""
    from lmrace.core.localmap import extract

    scan = corridor_scan()
    p = planner()
    local_map = extract(scan, p.angles, p.config.localmap)
    tip = np.array([3.0, 0.1])
    plan = p.plan_on(local_map, 3.0, np.vstack([p._obstacles(scan), tip]))
    assert plan.source == "raceline"
    beside = np.abs(plan.path[:, 0] - tip[0]) <= 0.3
    assert beside.any()
    assert np.all(tip[1] - plan.path[beside, 1] >= 0.4 - 1e-6)
