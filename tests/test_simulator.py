"""Race-loop behaviour: crashes at walls, lap timing, determinism, shared starts."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest

from lmrace.core.config import RunConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.grid import OccupancyGrid
from lmrace.core.planners.base import Action, ScanObservation
from lmrace.core.planners.registry import planner_spec
from lmrace.core.results import COMPUTE_COLUMNS, LAPS_FILE, RUN_FILE
from lmrace.core.runs import write_race
from lmrace.core.simulator import TRACE_COLUMNS, Simulator, start_positions
from lmrace.core.track import Track


def corridor(length: float = 40.0, half_width: float = 1.0, res: float = 0.05):
    """A straight corridor along +x closed by walls at both ends: (track, grid)."""
    ncols, nrows = int(length / res), int(6 * half_width / res)
    occupied = np.ones((nrows, ncols), dtype=bool)
    y = (np.arange(nrows) + 0.5) * res - 3 * half_width
    x = (np.arange(ncols) + 0.5) * res
    free_rows = np.abs(y) < half_width
    free_cols = (x > 1.0) & (x < length - 1.0)
    occupied[np.ix_(free_rows, free_cols)] = False
    grid = OccupancyGrid(occupied=occupied, resolution=res, origin=(0.0, -3 * half_width))
    # a thin ellipse whose first point is (length/2, -0.3) heading +x; only its start matters
    th = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    pts = np.c_[length / 2 + (length / 2 - 2.0) * np.sin(th), -0.3 * np.cos(th)]
    track = Track(pts, np.full(pts.shape, 0.1))
    return track, grid


@dataclass
class Straight:
    """Drives straight at a constant speed, seeing only the scan."""

    speed: float = 3.0
    needs_map: ClassVar[bool] = False
    seen: int = 0

    def reset(self) -> None:
        self.seen = 0

    def plan(self, obs: ScanObservation) -> Action:
        assert isinstance(obs, ScanObservation)
        assert not hasattr(obs, "pose")
        self.seen += 1
        return Action(0.0, self.speed)

    def stats(self) -> dict[str, int]:
        return {"seen": self.seen}


def test_driving_into_a_wall_is_a_crash_at_the_wall():
    track, grid = corridor()
    sim = Simulator(track, grid, RunConfig())
    log = sim.run_lap(Straight(), 0.0)
    assert log.status == "crash"
    x_end = log.trace[-1, 1]
    # the wall starts at x = length - 1 = 39 m; the front of the car (0.29 m ahead) hits it
    assert 39.0 - 0.29 - 3.0 * 0.04 - 0.05 < x_end < 39.0 - 0.29 + 0.01
    assert log.stats["seen"] == log.steps


def test_start_positions_are_shared_and_seeded():
    a = start_positions(7, 5, 100.0)
    b = start_positions(7, 5, 100.0)
    c = start_positions(8, 5, 100.0)
    assert a[0] == 0.0 and np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.all((a >= 0) & (a < 100.0))


@pytest.mark.slow
def test_centreline_lap_on_esp(real_maps_dir, tmp_path):
    from lmrace.core.maps import find_track, load_circuit

    circuit = load_circuit(find_track("esp", [real_maps_dir("esp")]))
    spec = planner_spec("centreline-pp")
    cfg = resolve_config(spec, None, ["planner.speed=4"])
    result = run_race(circuit, spec, cfg, laps=2)
    assert [log.status for log in result.laps] == ["complete", "complete"]
    assert 59.5 <= result.laps[0].lap_time <= 60.5
    again = run_race(circuit, spec, cfg, laps=2)
    for a, b in zip(result.laps, again.laps, strict=True):
        assert a.lap_time == b.lap_time and np.array_equal(a.trace, b.trace)
    files_a = write_race(result, tmp_path / "a")
    files_b = write_race(again, tmp_path / "b")
    for fa, fb in zip(files_a, files_b, strict=True):
        if fa.name == LAPS_FILE:  # identical but for the wall-clock compute times
            a, b = pd.read_csv(fa), pd.read_csv(fb)
            same = [c for c in a.columns if c not in COMPUTE_COLUMNS]
            pd.testing.assert_frame_equal(a[same], b[same])
        elif fa.name != RUN_FILE:  # run.yaml also names the command and the time
            assert fa.read_bytes() == fb.read_bytes()


def test_reset_and_step_reproduce_run_lap_exactly():
    """A fixed action sequence through reset/step gives run_lap's trace bit for bit."""
    track, grid = corridor()
    cfg = RunConfig()

    class Scripted:
        needs_map: ClassVar[bool] = False

        def __init__(self):
            self.k = 0

        def reset(self):
            self.k = 0

        def plan(self, obs):
            self.k += 1
            return Action(0.05 * np.sin(0.3 * self.k), 2.0 + 0.02 * self.k)

        def stats(self):
            return {}

    sim = Simulator(track, grid, cfg)
    log = sim.run_lap(Scripted(), 0.0, rng=np.random.default_rng(5))
    assert log.status == "crash" and log.steps > 50

    again = Simulator(track, grid, cfg)
    driver = Scripted()
    obs = again.reset(0.0, np.random.default_rng(5))
    rows, status = [], "running"
    while status == "running":
        state = again.state
        action = driver.plan(obs)
        rows.append(
            [again.t, state[0], state[1], state[4], state[3], state[2], action.steer,
             action.speed, again.s, state[5], state[6]]
        )  # fmt: skip
        step = again.step(action)
        status, obs = step.status, step.obs
    np.testing.assert_array_equal(np.array(rows), log.trace)
    assert step.info.lap_time == log.lap_time and step.obs is None
    with pytest.raises(RuntimeError):
        again.step(Action(0.0, 0.0))


def test_observations_carry_odometry_and_the_last_command():
    track, grid = corridor()
    sim = Simulator(track, grid, RunConfig())
    obs = sim.reset(0.0)
    assert (obs.speed, obs.yaw_rate, obs.steer_cmd, obs.speed_cmd) == (0.0, 0.0, 0.0, 0.0)
    assert not obs.scan.flags.writeable
    for _ in range(20):
        step = sim.step(Action(0.2, 3.0))
    obs = step.obs
    assert obs.steer_cmd == 0.2 and obs.speed_cmd == 3.0
    assert obs.speed == pytest.approx(step.info.state[3]) and obs.speed > 1.0
    assert obs.yaw_rate == step.info.state[5] and obs.yaw_rate > 0.0  # turning left
    assert not hasattr(obs, "pose")


CENTRING = Path(__file__).parent / "fixtures" / "centring_aut" / "centring"
"""Laps of :class:`Centring` on aut recorded with the uncompiled simulator step (every 8th
trace row and each lap's last)."""


@dataclass
class Centring:
    """A scan-only driver that steers toward the middle between the side walls and slows
    for walls ahead: its every command depends on the exact scan."""

    gain: float
    needs_map: ClassVar[bool] = False

    def reset(self) -> None:
        pass

    def plan(self, obs: ScanObservation) -> Action:
        scan = obs.scan
        n, sixth = scan.size, scan.size // 6
        left = scan[n // 2 + sixth : n // 2 + 2 * sixth].mean()
        right = scan[n // 2 - 2 * sixth : n // 2 - sixth].mean()
        steer = np.clip(self.gain * (left - right) / (left + right), -0.4, 0.4)
        return Action(float(steer), float(min(1.0 + scan[n // 2 - 10 : n // 2 + 10].min(), 5.0)))

    def stats(self) -> dict[str, int]:
        return {}


@pytest.mark.slow
def test_scan_driven_laps_on_aut_are_unchanged_bit_for_bit(real_maps_dir):
    """A complete lap and a crash with noisy scans: every recorded trace value, step count,
    lap time and progress as the uncompiled simulator step gave them, bit for bit."""
    from lmrace.core.maps import find_track, load_circuit
    from lmrace.core.simulator import noise_generators

    circuit = load_circuit(find_track("aut", [real_maps_dir("aut")]))
    sim = Simulator(circuit.track, circuit.grid, RunConfig())
    recorded = pd.read_csv(f"{CENTRING}.trace.csv")
    laps = pd.read_csv(f"{CENTRING}.laps.csv")
    starts = [0.0, 0.37 * circuit.track.length]
    runs = zip(laps["lap"], (1.0, 1.5), starts, noise_generators(7, 2), strict=True)
    for lap, gain, start, rng in runs:
        log = sim.run_lap(Centring(gain), start, lap=lap, rng=rng)
        row = laps.iloc[lap]
        assert (log.status, log.steps) == (row["status"], row["steps"])
        assert (log.lap_time, log.progress) == (row["lap_time"], row["progress"])
        mine = recorded[recorded["lap"] == lap]
        np.testing.assert_array_equal(
            log.trace[mine["step"].to_numpy()], mine[list(TRACE_COLUMNS)].to_numpy()
        )
    assert list(laps["status"]) == ["complete", "crash"]


def test_progress_follows_a_car_moved_out_of_the_trackers_window():
    """A car put 20 m further on (outside the tracker's window) is found by the global
    search: the arc length and the distance covered jump with it."""
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    sim = Simulator(circuit.track, circuit.grid, RunConfig())
    sim.reset(5.0)
    for _ in range(5):
        step = sim.step(Action(0.0, 1.0))
    before = step.info
    state = before.state.copy()
    state[[0, 1, 4]] = circuit.track.pose_at(before.s + 20.0)
    sim.vehicle.set_state(state)
    after = sim.step(Action(0.0, 1.0)).info
    assert after.s == pytest.approx(before.s + 20.0, abs=0.2)
    assert after.covered == pytest.approx(before.covered + 20.0, abs=0.2)
    assert sim.step(Action(0.0, 1.0)).info.s == pytest.approx(after.s, abs=0.1)
