"""The particle filter (lmrace.core.localisation), its measurement models and its use by the
map-based planners (planner.localisation: pf)."""

from __future__ import annotations

import dataclasses
import math
import tempfile

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lmrace.core.config import ConfigError, LidarConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.global_search import GlobalSearch
from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import ScanSimulator
from lmrace.core.localisation import (
    ESTIMATE_RADIUS,
    ParticleFilter,
    ParticleFilterConfig,
    beam_selection,
    bicycle_motion,
    measurement_model,
)
from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
from lmrace.core.particles import (
    effective_sample_size,
    normalised_weights,
    systematic_resample,
    weighted_pose,
    wrap_angle,
)
from lmrace.core.planners.base import MapObservation, build_planner
from lmrace.core.planners.checker import check_planner
from lmrace.core.planners.pose import LocalisationSnapshot
from lmrace.core.planners.registry import planner_spec
from lmrace.core.report.localisation import FIGURE_FILE, write_localisation_figure
from lmrace.core.scan_models import BeamLikelihood, signed_distance_field

LIDAR = LidarConfig()
PERIOD = 0.04
CACHE = tempfile.mkdtemp(prefix="lmrace-pf-")
POSE_ARCS = (10.0, 40.0, 70.0)
"""Arc lengths on lmr1 of the poses the filter is tried at (m)."""


@pytest.fixture(scope="module")
def circuit():
    return load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))


@pytest.fixture(scope="module")
def scanner(circuit):
    return ScanSimulator(circuit.grid, LIDAR)


def make_filter(circuit, seed: int = 0, **changes) -> ParticleFilter:
    cfg = dataclasses.replace(ParticleFilterConfig(), **changes)
    return ParticleFilter.for_map(circuit.grid, LIDAR, cfg, PERIOD, np.random.SeedSequence(seed))


def position_error(estimate: np.ndarray, pose: np.ndarray) -> float:
    return math.hypot(estimate[0] - pose[0], estimate[1] - pose[1])


# --------------------------------------------------------------------------- pure functions


def test_bicycle_motion_follows_the_circle_exactly():
    v, omega, steps = 3.0, 0.8, 25
    pose = np.zeros((1, 3))
    for _ in range(steps):
        pose = bicycle_motion(pose, v, omega, PERIOD)
    t = steps * PERIOD
    radius = v / omega
    expected = [radius * math.sin(omega * t), radius * (1.0 - math.cos(omega * t)), omega * t]
    np.testing.assert_allclose(pose[0], expected, atol=1e-12)
    straight = bicycle_motion(np.array([[1.0, 2.0, 0.5]]), 2.0, 0.0, 0.5)[0]
    np.testing.assert_allclose(straight, [1.0 + math.cos(0.5), 2.0 + math.sin(0.5), 0.5])


def test_weighted_pose_takes_the_circular_mean_and_the_mode():
    particles = np.array([[0.0, 0.0, math.pi - 0.1], [0.2, 0.0, -math.pi + 0.1]])
    est = weighted_pose(particles, np.array([0.5, 0.5]))
    assert abs(wrap_angle(est[2] - math.pi)) < 1e-12  # not 0, the linear mean
    assert est[0] == pytest.approx(0.1)
    # a split cloud: the estimate is the mean of the most likely particle's mode
    split = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [10.0, 0.0, 0.0]])
    est = weighted_pose(split, np.array([0.35, 0.4, 0.25]), ESTIMATE_RADIUS)
    assert est[0] == pytest.approx(0.4 * 0.1 / 0.75)


@settings(max_examples=60, deadline=None)
@given(
    log_weights=st.lists(st.floats(-1e6, 50.0), min_size=1, max_size=300),
    u=st.floats(0.0, 1.0, exclude_max=True),
)
@example(log_weights=[0.0, 0.0, 0.0], u=0.9999999999999998)  # (u + 2) / 3 rounds to 1.0
def test_systematic_resampling_keeps_the_count_and_the_proportions(log_weights, u):
    weights = normalised_weights(np.array(log_weights))
    assert weights.sum() == pytest.approx(1.0)
    idx = systematic_resample(weights, u)
    n = len(weights)
    assert idx.shape == (n,)
    assert idx.min() >= 0 and idx.max() < n
    counts = np.bincount(idx, minlength=n)  # each particle floor(N w) or ceil(N w) times
    assert np.all(counts >= np.floor(n * weights - 1e-9))
    assert np.all(counts <= np.ceil(n * weights + 1e-9))
    assert 1.0 - 1e-9 <= effective_sample_size(weights) <= n + 1e-9


def test_filter_resampling_keeps_weights_normalised_and_particles_fixed(circuit, scanner):
    pose = circuit.track.pose_at(POSE_ARCS[0])
    pf = make_filter(circuit, resample_threshold=1.0)  # resample on every step
    pf.start(pose, scanner.scan(pose, np.random.default_rng(0)))
    for k in range(5):
        pf.step(scanner.scan(pose, np.random.default_rng(k)), 0.0, 0.0)
        assert pf.particles.shape == (pf.cfg.particles, 3)
        assert pf.last_weights.sum() == pytest.approx(1.0)
        assert np.all(pf.weights == pf.weights[0])  # resampled: uniform again
    assert pf.resamples >= 5


def test_beam_selection_exact_and_the_authors_angles():
    idx, angles = beam_selection(LIDAR, 45)
    assert len(idx) == 45 and idx[0] == 0 and idx[-1] == LIDAR.num_beams - 1
    np.testing.assert_array_equal(angles, LIDAR.angles()[idx])
    idx, angles = beam_selection(LIDAR, 45, "author")
    np.testing.assert_array_equal(idx, np.arange(45) * 24)  # the author's scan[::24]
    off = np.abs(angles - LIDAR.angles()[idx])
    assert off[0] == 0.0 and off[-1] == pytest.approx(0.10, abs=0.005)  # his bug


def test_signed_distance_is_zero_on_the_wall_edges(circuit):
    sdf = signed_distance_field(circuit.grid)
    occ = circuit.grid.occupied
    res = circuit.grid.resolution
    assert np.all(sdf[occ] < 0) and np.all(sdf[~occ] > 0)
    edge = ~occ[:, :-1] & occ[:, 1:]  # a free cell left of a wall cell
    np.testing.assert_allclose(sdf[:, :-1][edge], 0.5 * res)
    np.testing.assert_allclose(sdf[:, 1:][edge], -0.5 * res)


# --------------------------------------------------------------------------- measurement models


@pytest.mark.parametrize("model", ["field", "beam"])
def test_the_true_pose_scores_higher_than_half_a_metre_off(circuit, scanner, model):
    cfg = ParticleFilterConfig(model=model)
    mm = measurement_model(circuit.grid, LIDAR, cfg)
    rng = np.random.default_rng(3)
    for s in POSE_ARCS:
        true = circuit.track.pose_at(s)
        scan = scanner.scan(true, rng)
        angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
        off = true + 0.5 * np.column_stack([np.cos(angles), np.sin(angles), np.zeros(8)])
        loglik, inliers, valid = mm.score(np.vstack([true, off]), scan)
        assert valid > 0
        assert np.all(loglik[0] > loglik[1:]), (s, loglik)
        assert inliers[0] > 0.9


def test_the_models_skip_invalid_beams_and_handle_poses_off_the_map(circuit, scanner):
    true = circuit.track.pose_at(POSE_ARCS[1])
    scan = scanner.scan(true).copy()
    for model in ("field", "beam"):
        mm = measurement_model(circuit.grid, LIDAR, ParticleFilterConfig(model=model))
        poses = np.array([true, [1e4, 1e4, 0.0], [np.nan, 0.0, 0.0]])
        loglik, _, valid = mm.score(poses, np.full_like(scan, np.nan))
        assert valid == 0 and np.all(loglik == 0.0)
        loglik, inliers, valid = mm.score(poses, scan)
        assert np.all(np.isfinite(loglik)) and loglik[0] > loglik[1]
        assert inliers[1] == 0.0 and inliers[2] == 0.0


def test_tabulated_likelihood_matches_the_exact_one():
    lik = BeamLikelihood(0.1, 0.05, 30.0, 0.1)
    e = np.linspace(0.0, 0.79, 5001)
    grid = np.arange(len(lik.table) - 1) / lik.inv_step
    approx = np.interp(e, grid, lik.table[:-1])
    exact = lik.log_likelihood(e)
    curvature = np.abs(np.diff(exact, 2)).max() / (e[1] - e[0]) ** 2
    bound = (1.0 / lik.inv_step) ** 2 * curvature / 8.0  # linear interpolation's error
    assert np.abs(approx - exact).max() <= 1.01 * bound
    assert lik.table[-1] == pytest.approx(math.log(0.05 / 30.0))


# --------------------------------------------------------------------------- the filter


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("lost_steps", [0, 3], ids=["tracking", "with-recovery"])
def test_a_standing_car_converges_from_an_offset(circuit, scanner, seed, lost_steps):
    for s in POSE_ARCS:
        true = circuit.track.pose_at(s)
        off = true + np.array([0.3 * math.cos(1.0), 0.3 * math.sin(1.0), 0.2])
        rng = np.random.default_rng(seed)
        pf = make_filter(circuit, seed, lost_steps=lost_steps)
        first = pf.start(off, scanner.scan(true, rng))
        for _ in range(50):
            est = pf.step(scanner.scan(true, rng), 0.0, 0.0, 0.0)
        assert position_error(first, true) > 0.1
        assert position_error(est, true) < 0.05, s
        assert abs(wrap_angle(est[2] - true[2])) < 0.02, s


def test_a_kidnapped_car_is_found_again(circuit, scanner):
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        before = circuit.track.pose_at(POSE_ARCS[0])
        after = circuit.track.pose_at(POSE_ARCS[0] + 5.0)
        pf = make_filter(circuit, seed)
        pf.start(before, scanner.scan(before, rng))
        for _ in range(10):
            est = pf.step(scanner.scan(before, rng), 0.0, 0.0, 0.0)
        assert position_error(est, before) < 0.05
        for _ in range(20):  # the car is moved 5 m along the track
            est = pf.step(scanner.scan(after, rng), 0.0, 0.0, 0.0)
        assert pf.reinits >= 1
        assert position_error(est, after) < 0.05


def test_the_search_is_confined_to_the_free_space_around_the_start():
    occupied = np.ones((60, 120), dtype=bool)
    occupied[10:50, 10:50] = False  # two rooms, x in [0.5, 2.5] and [3.5, 5.5] m
    occupied[10:50, 70:110] = False
    grid = OccupancyGrid(occupied, 0.05, (0.0, 0.0))
    cfg = ParticleFilterConfig()
    beams, _ = beam_selection(LIDAR, cfg.beams)
    search = GlobalSearch.for_map(grid, LIDAR, beams, cfg.likelihood(LIDAR.max_range), 0.15, 100)
    cols = search.free % occupied.shape[1]
    assert cols.min() < 50 and cols.max() >= 70
    search.confine(np.array([1.5, 1.5, 0.0]))
    assert (search.free % occupied.shape[1]).max() < 50
    poses = search.search(np.full(LIDAR.num_beams, 1.0), np.random.default_rng(0), 50)
    assert poses.shape == (50, 3) and poses[:, 0].max() < 2.5


def test_no_recovery_without_lost_steps(circuit, scanner):
    pf = make_filter(circuit, lost_steps=0)
    assert pf.recovery is None
    pose = circuit.track.pose_at(POSE_ARCS[0])
    pf.start(pose, scanner.scan(pose))
    for _ in range(5):
        pf.step(scanner.scan(circuit.track.pose_at(POSE_ARCS[2])), 0.0, 0.0)
    assert pf.reinits == 0 and pf.fit is None


def test_the_same_seed_gives_the_same_estimates(circuit, scanner):
    def run(seed: int) -> np.ndarray:
        pf = make_filter(circuit, seed)
        rng = np.random.default_rng(7)
        out = [pf.start(circuit.track.pose_at(0.0), scanner.scan(circuit.track.pose_at(0.0), rng))]
        for k in range(1, 30):
            pose = circuit.track.pose_at(0.12 * k)
            out.append(pf.step(scanner.scan(pose, rng), 3.0, 0.0, 0.0))
        return np.array(out)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    pf = make_filter(circuit, 5)  # reset() restarts the stream: the same lap again
    pose = circuit.track.pose_at(0.0)
    first = pf.start(pose, scanner.scan(pose))
    pf.reset()
    np.testing.assert_array_equal(pf.start(pose, scanner.scan(pose)), first)


def test_config_is_validated():
    for bad in ("particles=0", "random_weight=1.0", "motion_std=[0.1,0.1]", "lost_inliers=2"):
        with pytest.raises(ConfigError):
            resolve_config(planner_spec("global-two-stage"), None, [f"planner.pf.{bad}"])
    with pytest.raises(ConfigError):
        resolve_config(planner_spec("global-two-stage"), None, ["planner.localisation=false"])
    cfg = resolve_config(
        planner_spec("global-two-stage"),
        None,
        ["planner.localisation=true", "planner.pf.particles=300", "planner.pf.model=beam"],
    )
    assert cfg.planner.localisation == "true"
    assert cfg.planner.pf.particles == 300 and cfg.planner.pf.model == "beam"


# --------------------------------------------------------------------------- the planner


def pf_config(*extra: str):
    spec = planner_spec("global-two-stage")
    sets = ["planner.localisation=pf", f"planner.cache_dir={CACHE}", *extra]
    return spec, resolve_config(spec, None, sets)


def test_the_planner_with_pf_keeps_the_planner_contract(circuit):
    spec, cfg = pf_config()
    check_planner(spec, circuit, cfg)


def test_the_planner_never_uses_the_true_pose_after_the_start(circuit, scanner):
    spec, cfg = pf_config()
    poses = [circuit.track.pose_at(0.12 * k) for k in range(40)]
    scans = [scanner.scan(p, np.random.default_rng(k)) for k, p in enumerate(poses)]

    def actions(shown: list[np.ndarray]):
        planner = build_planner(spec, cfg, track=circuit.track, grid=circuit.grid)
        planner.reset()
        out = []
        for scan, pose in zip(scans, shown, strict=True):
            obs = MapObservation(scan=scan, speed=3.0, yaw_rate=0.0, steer_cmd=0.0, pose=pose)
            out.append(planner.plan(obs))
        return out, planner

    honest, planner = actions(poses)
    lying, liar = actions([poses[0]] + [np.array([1e3, -1e3, 2.0])] * (len(poses) - 1))
    assert honest == lying  # the observed pose after the first one changes nothing
    assert planner.metrics()["pf_err_max_m"] < 0.25  # ... but the scoring
    assert liar.metrics()["pf_err_max_m"] > 1e3
    assert isinstance(planner.snapshot(), LocalisationSnapshot)
    assert set(planner.stats()) == {"raceline_fallback", "pf_reinits"}


def test_the_true_pose_planner_has_no_filter_columns(circuit):
    spec = planner_spec("global-two-stage")
    cfg = resolve_config(spec, None, [f"planner.cache_dir={CACHE}"])
    planner = build_planner(spec, cfg, track=circuit.track, grid=circuit.grid)
    assert planner.metrics() == {} and planner.snapshot() is None
    assert "pf_reinits" not in planner.stats()


@pytest.mark.slow
def test_a_lap_on_aut_with_the_particle_filter(real_maps_dir, tmp_path):
    aut = load_circuit(find_track("aut", [real_maps_dir("aut")]))
    spec, cfg = pf_config()
    result = run_race(aut, spec, cfg, 2, snapshots=True)
    rows = result.lap_rows()
    for row in rows:
        assert row["status"] == "complete"
        assert row["pf_err_mean_m"] < 0.05 and row["pf_err_max_m"] < 0.25
        assert row["pf_reinits"] == 0
        assert row["localisation_median_ms"] > 0.0
    true_cfg = resolve_config(spec, None, [f"planner.cache_dir={CACHE}"])
    true_rows = run_race(aut, spec, true_cfg, 2).lap_rows()
    for pf_row, true_row in zip(rows, true_rows, strict=True):
        assert pf_row["lap_time_s"] == pytest.approx(true_row["lap_time_s"], rel=0.01)
    path = write_localisation_figure(result, aut, tmp_path)
    assert path == tmp_path / FIGURE_FILE and path.stat().st_size > 0
