"""BatchSimulator: every car is a Simulator, bit for bit; frozen cars, partial resets."""

from __future__ import annotations

import numpy as np
import pytest

from lmrace.core.batch import BatchSimulator
from lmrace.core.config import RunConfig
from lmrace.core.experiment import resolve_config
from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
from lmrace.core.planners.base import Action, MapObservation, build_planner
from lmrace.core.planners.registry import planner_spec
from lmrace.core.simulator import Simulator

CARS = 5
MAX_STEPS = 2000


def bits(a) -> np.ndarray:
    """The bit pattern of float64 values (NaN compares equal to itself)."""
    return np.asarray(a, dtype=np.float64).view(np.int64)


@pytest.fixture(scope="module")
def circuit():
    return load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))


@pytest.mark.parametrize("workers", [1, 2])
def test_each_car_is_a_simulator_bit_for_bit(circuit, workers):
    """Centre-line drivers at different speeds and starts, one car steering into a wall:
    states, times, progress, scans and statuses equal N separate simulators' bit for bit."""
    spec = planner_spec("centreline-pp")
    cfg = resolve_config(spec, None, [])
    starts = np.linspace(0.0, 0.8 * circuit.track.length, CARS)
    speeds = 2.5 + 0.5 * np.arange(CARS)
    seeds = [11, 12, 13, None, 15]  # car 3: noise-free scans

    def gen(seed):
        return None if seed is None else np.random.default_rng(seed)

    drivers = [build_planner(spec, cfg, track=circuit.track, grid=circuit.grid) for _ in starts]
    sims = [Simulator(circuit.track, circuit.grid, cfg) for _ in starts]
    batch = BatchSimulator(circuit.track, circuit.grid, cfg, CARS, workers=workers)
    singles = [sim.reset(s, gen(seed)) for sim, s, seed in zip(sims, starts, seeds, strict=True)]
    obs = batch.reset(starts, [gen(seed) for seed in seeds])
    poses = np.array([circuit.track.pose_at(s) for s in starts])
    for i in range(CARS):
        assert (bits(obs.scan[i]) == bits(singles[i].scan)).all()
    ended: dict[int, str] = {}
    for _ in range(MAX_STEPS):
        commands = np.zeros((CARS, 2))
        for i, driver in enumerate(drivers):
            if i not in ended:
                o = obs.car(i)
                seen = MapObservation(o.scan, o.speed, o.yaw_rate, o.steer_cmd, o.speed_cmd,
                                      pose=poses[i])  # fmt: skip
                commands[i] = (driver.plan(seen).steer, speeds[i])
        commands[3, 0] = 0.4  # full lock: into the wall
        step = batch.step(commands)
        for i, sim in enumerate(sims):
            if i in ended:
                assert step.status[i] == ended[i] and np.isnan(step.obs.scan[i]).all()
                continue
            one = sim.step(Action(*commands[i]))
            info = one.info
            assert step.status[i] == one.status
            assert (bits(step.state[i]) == bits(info.state)).all()
            got = (step.t[i], step.s[i], step.covered[i], step.lap_time[i])
            assert (bits(got) == bits((info.t, info.s, info.covered, info.lap_time))).all()
            if one.obs is None:
                ended[i] = one.status
                continue
            mine = step.obs.car(i)
            assert (bits(mine.scan) == bits(one.obs.scan)).all()
            odometry = ("speed", "yaw_rate", "steer_cmd", "speed_cmd")
            assert [getattr(mine, f) for f in odometry] == [getattr(one.obs, f) for f in odometry]
        poses = step.pose
        obs = step.obs
        if len(ended) == CARS:
            break
    assert ended[3] == "crash"
    assert sorted(set(ended.values())) == ["complete", "crash"] and len(ended) == CARS
    assert not batch.running.any()


def test_a_car_can_be_reset_alone_and_idle_cars_do_not_move(circuit):
    batch = BatchSimulator(circuit.track, circuit.grid, RunConfig(), 3)
    assert list(batch.step(np.zeros((3, 2))).status) == ["idle"] * 3
    own = np.random.default_rng(1)
    batch.reset([5.0], [own], cars=[1])
    for _ in range(10):
        step = batch.step(np.tile([0.0, 3.0], (3, 1)))
    assert list(step.status) == ["idle", "running", "idle"]
    assert step.state[1, 3] > 1.0 and (step.state[[0, 2]] == 0.0).all()
    assert np.isnan(step.obs.scan[[0, 2]]).all() and np.isfinite(step.obs.scan[1]).all()
    with pytest.raises(ValueError):
        batch.step(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        batch.reset([0.0, 1.0], [None])
    shared = np.random.default_rng(2)
    with pytest.raises(ValueError, match="share a generator"):
        batch.reset([0.0, 1.0], [shared, shared], cars=[0, 2])
    with pytest.raises(ValueError, match="cars 1 and 0"):  # car 1 still holds its own
        batch.reset([0.0], [own], cars=[0])
    batch.reset([0.0], [own], cars=[1])  # a car may keep its generator
