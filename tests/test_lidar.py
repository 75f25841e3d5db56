"""LiDAR scan simulator: exactness, agreement with the paper's scans, noise, edge cases."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from lmrace.core.config import ConfigError, LidarConfig
from lmrace.core.grid import OccupancyGrid, load_map_yaml
from lmrace.core.lidar import ScanSimulator, cast_scan, draw_normals, safe_step_field

WALK_STEP = 1e-3
"""Step of the reference walker (m)."""
REF_TOL = 0.10
"""Tolerance against the paper simulator's scans (m)."""


def exact_walk(grid: OccupancyGrid, pose: np.ndarray, angles: np.ndarray, max_range: float):
    """Slow, obviously correct ranges: 1 mm steps along each ray, first point in an
    occupied cell or off the map; ``max_range`` if there is none."""
    t = np.arange(0.0, max_range + WALK_STEP / 2, WALK_STEP)
    out = np.empty(len(angles))
    for i, a in enumerate(angles):
        direction = np.array([np.cos(pose[2] + a), np.sin(pose[2] + a)])
        pts = pose[:2] + t[:, None] * direction
        rows, cols, inside = grid.world_to_cell(pts)
        blocked = ~inside
        blocked[inside] = grid.occupied[rows[inside], cols[inside]]
        hits = np.flatnonzero(blocked)
        out[i] = t[hits[0]] if hits.size else max_range
    return out


def compare_to_walk(sim: ScanSimulator, poses: np.ndarray, beam_stride: int) -> np.ndarray:
    """Errors (m) ours - walker on every ``beam_stride``-th beam of each pose.

    Also asserts, beam by beam, what makes a range exact: the walker saw no occupied point
    before it (no overshoot), and a point 1e-7 m beyond it is in an occupied cell or off
    the map (it is a real boundary), unless it is the range cap. The walker itself can
    stop later than the truth by one step, or by much more when the ray clips the corner
    of an isolated cell along a chord shorter than its 1 mm step.
    """
    errors = []
    for pose in poses:
        angles = sim.angles[::beam_stride]
        ours = sim.scan(pose)[::beam_stride]
        walk = exact_walk(sim.grid, pose, angles, sim.cfg.max_range)
        assert (walk >= ours - 1e-9).all(), "an occupied cell before the returned range"
        beyond = ours < sim.cfg.max_range
        theta = pose[2] + angles[beyond]
        pts = pose[:2] + (ours[beyond] + 1e-7)[:, None] * np.column_stack(
            [np.cos(theta), np.sin(theta)]
        )
        rows, cols, inside = sim.grid.world_to_cell(pts)
        blocked = ~inside
        blocked[inside] = sim.grid.occupied[rows[inside], cols[inside]]
        assert blocked.all(), "a returned range that does not end at an occupied cell"
        errors.append(ours - walk)
    return np.concatenate(errors)


def check_walk_errors(err: np.ndarray, res: float, label: str) -> None:
    within = np.mean(np.abs(err) <= res)
    mean = np.abs(err).mean()
    print(f"\n{label}: {err.size} beams, {within:.4f} within one cell, mean |err| {mean:.5f} m")
    assert within >= 0.99
    assert mean < 0.01


@pytest.fixture(scope="module")
def esp(real_maps_dir) -> OccupancyGrid:
    return load_map_yaml(real_maps_dir("esp") / "esp.yaml")


@pytest.fixture(scope="module")
def ref_scans(reference_dir: Path):
    return np.load(reference_dir / "ref_scans.npz")


def blob_grid(seed: int, shape=(90, 120), res=0.1, origin=(-4.3, 2.1), border=True):
    """Random blobs of occupied cells (3x3 dilated seeds), optionally a walled border."""
    rng = np.random.default_rng(seed)
    seeds = rng.random(shape) < 0.004
    occ = seeds.copy()
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            occ |= np.roll(np.roll(seeds, dr, 0), dc, 1)
    occ |= rng.random(shape) < 0.002  # some single-cell specks
    if border:
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return OccupancyGrid(occ, res, origin)


def free_poses(grid: OccupancyGrid, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grid.occupied)
    pick = free[rng.choice(len(free), n, replace=False)]
    xy = grid.cell_to_world(pick[:, 0], pick[:, 1])
    xy += rng.uniform(-0.45, 0.45, xy.shape) * grid.resolution
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])


# --------------------------------------------------------------------------- reference


def test_nominal_angles_match_reference(ref_scans) -> None:
    sim_angles = LidarConfig().angles()
    np.testing.assert_allclose(sim_angles, ref_scans["nominal_beam_angles"], atol=1e-12)


def test_agrees_with_paper_scans(esp, ref_scans) -> None:
    """The paper's scans within 0.10 m.

    At the paper's *effective* (quantised) beam directions our exact ranges are never
    longer than its overshooting sphere tracer's, and >= 99 % of beams agree within
    0.10 m. At the *nominal* angles (what ScanSimulator casts), the paper's up-to-0.003
    rad direction error changes ranges of beams grazing a wall by more than 0.10 m: an
    exact caster can only reach ~98.6 % there (the paper's own sphere tracer, re-run at
    the nominal angles, reaches 99.2 %), so that check asserts >= 98 %.
    """
    sim = ScanSimulator(esp, LidarConfig())
    field = safe_step_field(esp)
    nominal_ok, effective_ok, overshoot = [], [], []
    for pose, ref, eff in zip(
        ref_scans["poses"],
        ref_scans["ranges"],
        ref_scans["effective_world_beam_angles"],
        strict=True,
    ):
        nominal_ok.append(np.abs(sim.scan(pose) - ref) <= REF_TOL)
        ours = np.empty(len(eff))
        cast_scan(
            pose[0], pose[1], 0.0, np.cos(eff), np.sin(eff), field,
            esp.resolution, *esp.origin, float(ref_scans["max_range"]), ours,
        )  # fmt: skip
        effective_ok.append(np.abs(ours - ref) <= REF_TOL)
        overshoot.append(ref - ours)
    nominal = np.mean(np.concatenate(nominal_ok))
    effective = np.mean(np.concatenate(effective_ok))
    overshoot = np.concatenate(overshoot)
    print(
        f"\nwithin {REF_TOL} m of the paper's scans: nominal angles {nominal:.4f}, "
        f"effective angles {effective:.4f}; paper overshoot mean {overshoot.mean():.4f} m, "
        f"median {np.median(overshoot):.4f} m"
    )
    assert overshoot.min() > -1e-9, "an exact range can never exceed the paper's"
    assert effective >= 0.99
    assert nominal >= 0.98
    assert 0.015 < np.median(overshoot) < 0.035  # spec: +0.025 m on average


# --------------------------------------------------------------------------- exactness


def test_exact_on_esp(esp, ref_scans) -> None:
    sim = ScanSimulator(esp, LidarConfig())
    err = compare_to_walk(sim, ref_scans["poses"][[0, 2, 4]], beam_stride=9)
    check_walk_errors(err, esp.resolution, "esp vs exact walk")
    # the walker stops at most one step past the boundary we report
    assert np.mean(err > -WALK_STEP - 1e-9) > 0.99


@pytest.mark.parametrize("border", [True, False], ids=["walled", "open-edges"])
def test_exact_on_synthetic_grids(border: bool) -> None:
    cfg = LidarConfig(num_beams=181, fov=2 * np.pi, max_range=8.0)
    errors = []
    for seed in range(3):
        grid = blob_grid(seed, border=border)
        sim = ScanSimulator(grid, cfg)
        errors.append(compare_to_walk(sim, free_poses(grid, 4, seed), beam_stride=1))
    err = np.concatenate(errors)
    missed = np.sum(err < -grid.resolution)
    check_walk_errors(err, grid.resolution, f"synthetic, border {border}")
    print(f"  walker missed {missed} sub-millimetre corner clips (verified real boundaries)")


def test_clearance_field_is_square_to_square_distance() -> None:
    rng = np.random.default_rng(4)
    grid = OccupancyGrid(rng.random((17, 21)) < 0.07, 0.05, (1.0, 1.0))
    field = safe_step_field(grid)
    occ = np.argwhere(grid.occupied)
    for r, c in np.argwhere(~grid.occupied):
        gap = np.maximum(np.abs(occ - [r, c]) - 1, 0)
        expected = np.hypot(gap[:, 0], gap[:, 1]).min() * grid.resolution
        assert expected - 1e-6 <= field[r, c] <= expected
        assert field[r, c] >= grid.distance[r, c] - np.sqrt(2) * grid.resolution - 1e-6
    assert (field[grid.occupied] < 0).all()


def test_axis_aligned_and_diagonal_beams_hit_cell_boundary() -> None:
    occ = np.zeros((100, 50), bool)
    occ[:, 40:] = True  # wall from x = 4.0 m (res 0.1, origin 0)
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0))
    cfg = LidarConfig(num_beams=3, fov=np.pi / 2, max_range=30.0)  # beams -45, 0, +45 deg
    ranges = ScanSimulator(grid, cfg).scan(np.array([1.05, 5.0, 0.0]))
    np.testing.assert_allclose(ranges, [2.95 * np.sqrt(2), 2.95, 2.95 * np.sqrt(2)], atol=1e-9)


# --------------------------------------------------------------------------- edge cases


def test_inside_wall_or_off_map_returns_zeros(esp) -> None:
    sim = ScanSimulator(esp, LidarConfig())
    xmin, _, ymin, _ = esp.extent
    wall = esp.cell_to_world(np.array([0]), np.array([0]))[0]
    for pose in ([*wall, 0.3], [xmin - 1.0, ymin + 5.0, 0.0], [np.nan, 0.0, 0.0], [0, 0, np.inf]):
        ranges = sim.scan(np.array(pose, dtype=float))
        assert ranges.shape == (1080,)
        assert (ranges == 0.0).all()


def test_max_range_cap_in_open_map() -> None:
    occ = np.zeros((800, 800), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True  # walls 40 m away
    grid = OccupancyGrid(occ, 0.1, (-40.0, -40.0))
    sim = ScanSimulator(grid, LidarConfig(max_range=10.0))
    assert (sim.scan(np.array([0.0, 0.0, 1.0])) == 10.0).all()


def test_rays_stop_at_map_edge() -> None:
    grid = OccupancyGrid(np.zeros((100, 100), bool), 0.1, (-5.0, -5.0))  # no walls at all
    cfg = LidarConfig(num_beams=360, fov=2 * np.pi * 359 / 360, max_range=30.0)
    sim = ScanSimulator(grid, cfg)
    pose = np.array([1.0, -2.0, 0.4])
    theta = pose[2] + sim.angles
    c, s = np.cos(theta), np.sin(theta)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (5.0 - pose[0]) / c, (-5.0 - pose[0]) / c)
        ty = np.where(s > 0, (5.0 - pose[1]) / s, (-5.0 - pose[1]) / s)
    np.testing.assert_allclose(sim.scan(pose), np.minimum(tx, ty), rtol=1e-12)
    # a shorter cap wins where the edge is farther
    capped = ScanSimulator(grid, dataclasses.replace(cfg, max_range=4.0)).scan(pose)
    np.testing.assert_allclose(capped, np.minimum(np.minimum(tx, ty), 4.0), rtol=1e-12)


# --------------------------------------------------------------------------- noise


def test_noise_std_and_reproducibility(esp, ref_scans) -> None:
    sim = ScanSimulator(esp, LidarConfig())
    pose = ref_scans["poses"][1]
    clean = sim.scan(pose)
    np.testing.assert_array_equal(clean, sim.scan(pose))
    rng = np.random.default_rng(5)
    noise = np.concatenate([sim.scan(pose, rng) - clean for _ in range(20)])
    assert abs(noise.std() - 0.01) < 0.0005  # 21600 samples: std of the std ~ 5e-5
    assert abs(noise.mean()) < 0.0005
    a = sim.scan(pose, np.random.default_rng(99))
    b = sim.scan(pose, np.random.default_rng(99))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sim.scan(pose, np.random.default_rng(100)))


def test_noise_stream_matches_paper(esp, ref_scans) -> None:
    """One default_rng(12345) over the five scans draws the paper's noise, beam for beam."""
    sim = ScanSimulator(esp, LidarConfig())
    rng = np.random.default_rng(12345)
    ref_noise = ref_scans["noisy_ranges_fresh_rng_seed12345"] - ref_scans["ranges"]
    for pose, expected in zip(ref_scans["poses"], ref_noise, strict=True):
        np.testing.assert_allclose(sim.scan(pose, rng) - sim.scan(pose), expected, atol=1e-12)


def test_bad_config_raises() -> None:
    grid = OccupancyGrid(np.zeros((5, 5), bool), 0.1, (0.0, 0.0))
    for bad in ({"num_beams": 0}, {"max_range": -1.0}, {"noise_std": -0.1}):
        with pytest.raises(ConfigError):
            ScanSimulator(grid, LidarConfig(**bad))


def test_cast_from_many_poses_equals_single_scans():
    """ScanSimulator.cast (many poses, a subset of beams) is exactly the single-pose scan."""
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    scanner = ScanSimulator(circuit.grid, LidarConfig())
    poses = np.array([circuit.track.pose_at(s) for s in np.linspace(0.0, 80.0, 17)])
    poses = np.vstack([poses, [[1e6, 0.0, 0.0]], [[0.0, 0.0, np.nan]]])  # off the map, bad yaw
    beams = np.arange(0, 1080, 24)
    many = scanner.cast(poses, beams)
    assert many.shape == (poses.shape[0], beams.size)
    for row, pose in zip(many, poses, strict=True):
        np.testing.assert_array_equal(row, scanner.scan(pose)[beams])
    np.testing.assert_array_equal(scanner.cast(poses), np.array([scanner.scan(p) for p in poses]))


def test_noise_is_rng_normal_added_after_the_cap_bit_for_bit(esp, ref_scans) -> None:
    """A noisy scan is the clean scan plus ``rng.normal(0, noise_std, num_beams)`` from the
    same generator state, exactly; one draw per scan, nothing else."""
    sim = ScanSimulator(esp, LidarConfig())
    ours, theirs = np.random.default_rng(8), np.random.default_rng(8)
    for pose in ref_scans["poses"]:
        expected = sim.scan(pose) + theirs.normal(0.0, sim.cfg.noise_std, sim.num_beams)
        np.testing.assert_array_equal(sim.scan(pose, ours), expected)
    assert ours.random() == theirs.random()  # the streams are at the same place


def test_scanners_of_one_grid_share_one_read_only_field(esp) -> None:
    a, b = ScanSimulator(esp, LidarConfig()), ScanSimulator(esp, LidarConfig(num_beams=90))
    assert a._field is b._field and not a._field.flags.writeable
    np.testing.assert_array_equal(a._field, safe_step_field(esp))


@pytest.mark.parametrize("bits", [np.random.PCG64, np.random.Philox, np.random.SFC64])
def test_draw_normals_are_numpys_draws(bits):
    """The compiled draws are NumPy's standard normals from the same state, tails
    included (a million draws reach the ziggurat's slow paths), and leave the generator
    where NumPy's would."""
    ours, numpys = np.random.Generator(bits(7)), np.random.Generator(bits(7))
    out = np.empty(1_000_000)
    draw_normals(ours, out)
    assert np.array_equal(out, numpys.standard_normal(out.size))
    assert np.abs(out).max() > 4.0  # the tail was sampled
    assert ours.random() == numpys.random()
