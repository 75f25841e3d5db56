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
