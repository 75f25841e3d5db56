"""Local map extraction: reference scans on esp, analytic synthetic scans, robustness."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lmrace.core.config import LidarConfig
from lmrace.core.localmap import (
    DEFAULT_PARAMS,
    LocalMap,
    LocalMapParams,
    _visible_run,
    extract,
    to_vehicle_frame,
    to_world,
)

ANGLES = LidarConfig().angles()
MAX_RANGE = LidarConfig().max_range
ESP_HALF_WIDTH = 0.95  # the esp centre-line file's half-widths (m)
SHARED = Path(__file__).resolve().parents[2] / "shared"


# --------------------------------------------------------------------------- helpers


def cast(walls: list[np.ndarray], angles: np.ndarray = ANGLES, max_range: float = MAX_RANGE):
    """Exact ranges from the origin to the nearest of the polyline ``walls`` (capped)."""
    d = np.column_stack([np.cos(angles), np.sin(angles)])[:, None, :]
    best = np.full(angles.shape[0], max_range)
    for wall in walls:
        p, e = wall[:-1][None], np.diff(wall, axis=0)[None]
        den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
        ok = np.abs(den) > 1e-12
        den = np.where(ok, den, 1.0)
        t = (p[..., 0] * e[..., 1] - p[..., 1] * e[..., 0]) / den
        u = (p[..., 0] * d[..., 1] - p[..., 1] * d[..., 0]) / den
        hit = ok & (t > 0) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))
    return best


def line(x0: float, y0: float, x1: float, y1: float, step: float = 0.5) -> np.ndarray:
    n = max(int(np.hypot(x1 - x0, y1 - y0) / step), 1) + 1
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n)])


def curve_track(turn: float, radius: float = 5.0, half: float = 1.0):
    """Straight from x=-5 to x=3, an arc of ``radius`` turning by ``turn`` rad (positive =
    left), then 20 m straight on. Returns (centre, right wall, left wall), each (n, 2)."""
    straight = line(-5.0, 0.0, 3.0, 0.0, 0.05)
    sign = 1.0 if turn >= 0.0 else -1.0
    phi = np.linspace(0.0, abs(turn), 400)[1:]
    arc = np.column_stack([3.0 + radius * np.sin(phi), sign * radius * (1.0 - np.cos(phi))])
    end = arc[-1] if arc.shape[0] else straight[-1]
    heading = np.array([np.cos(turn), np.sin(turn)])
    exit_ = end + np.linspace(0.05, 20.0, 400)[:, None] * heading
    centre = np.vstack([straight, arc, exit_])
    centre = centre[np.concatenate([[True], np.hypot(*np.diff(centre, axis=0).T) > 1e-3])]
    tangent = np.gradient(centre, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    return centre, centre - half * normal, centre + half * normal


def dist_to_polyline(points: np.ndarray, poly: np.ndarray, step: float = 0.01) -> np.ndarray:
    """Minimum distance of each point (n, 2) to a densely interpolated polyline (m)."""
    seg = np.diff(poly, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    parts = [
        poly[i]
        + np.linspace(0.0, 1.0, max(int(lengths[i] / step), 1), endpoint=False)[:, None] * seg[i]
        for i in range(seg.shape[0])
    ]
    dense = np.vstack([*parts, poly[-1:]])
    out = np.empty(points.shape[0])
    for i0 in range(0, points.shape[0], 64):
        chunk = points[i0 : i0 + 64]
        out[i0 : i0 + 64] = np.sqrt(
            ((chunk[:, None, :] - dense[None, :, :]) ** 2).sum(-1).min(axis=1)
        )
    return out


def check_consistent(lm: LocalMap, params: LocalMapParams = DEFAULT_PARAMS) -> None:
    """Shapes, finiteness, unit normals, arc lengths, flags and lengths agree."""
    assert isinstance(lm, LocalMap)
    assert isinstance(lm.reason, str)
    assert not lm.reason.startswith("internal error"), lm.reason
    m = lm.centre.shape[0]
    assert lm.centre.shape == (m, 2) and lm.widths.shape == (m, 2)
    assert lm.normals.shape == (m, 2) and lm.s.shape == (m,)
    assert lm.projected.shape == (m,) and lm.projected.dtype == bool
    assert lm.long_boundary.ndim == 2 and lm.long_boundary.shape[1] == 2
    assert lm.short_boundary.ndim == 2 and lm.short_boundary.shape[1] == 2
    assert lm.visible_pairs.ndim == 3 and lm.visible_pairs.shape[1:] == (2, 2)
    assert lm.projected_pairs.ndim == 3 and lm.projected_pairs.shape[1:] == (2, 2)
    for name in LocalMap.ARRAY_FIELDS:
        arr = getattr(lm, name)
        assert not arr.flags.writeable, name
        if arr.dtype != bool:
            assert np.all(np.isfinite(arr)), name
    assert lm.is_empty == (m == 0)
    for value in (lm.visible_m, lm.projected_m, lm.total_m):
        assert np.isfinite(value) and value >= 0.0
    assert 0 <= lm.projected_start <= m
    if lm.is_empty:
        assert lm.reason
        assert lm.total_m == 0.0
        return
    assert m >= 2
    np.testing.assert_allclose(np.linalg.norm(lm.normals, axis=1), 1.0, atol=1e-9)
    assert lm.s[0] == 0.0 and np.all(np.diff(lm.s) > 0.0)
    assert lm.total_m == pytest.approx(lm.s[-1])
    assert lm.visible_m + lm.projected_m == pytest.approx(lm.total_m)
    assert not lm.projected[: lm.projected_start].any()
    assert lm.projected[lm.projected_start :].all()
    assert np.all(lm.widths >= 0.0) and np.all(lm.widths <= params.w_max)
    spacing = np.diff(lm.s)
    assert np.all(spacing >= params.centre_spacing - 1e-9) or m == 2
    if lm.visible_pairs.shape[0]:
        widths = np.linalg.norm(lm.visible_pairs[:, 0] - lm.visible_pairs[:, 1], axis=1)
        assert np.all(widths < params.w_max)
    if lm.projected_pairs.shape[0]:
        widths = np.linalg.norm(lm.projected_pairs[:, 0] - lm.projected_pairs[:, 1], axis=1)
        if params.width_source == "nominal":
            np.testing.assert_allclose(widths, params.track_width, atol=1e-9)
        else:  # one width for the whole projection: the track's as measured, or nominal
            np.testing.assert_allclose(widths, widths[0], atol=1e-9)


# --------------------------------------------------------------------------- reference


@pytest.fixture(scope="module")
def esp(reference_dir, real_maps_dir):
    scans = np.load(reference_dir / "ref_scans.npz")
    track = np.loadtxt(real_maps_dir("esp") / "esp_centerline.csv", delimiter=",")
    loop = np.vstack([track[:, :2], track[:1, :2]])
    return scans, loop, track


@pytest.mark.parametrize("key", ["ranges", "noisy_ranges_fresh_rng_seed12345"])
@pytest.mark.parametrize("i", range(5))
def test_reference_scans_match_true_centre_line(esp, key, i):
    scans, loop, track = esp
    np.testing.assert_allclose(scans["nominal_beam_angles"], ANGLES, atol=1e-12)
    lm = extract(scans[key][i], ANGLES)
    check_consistent(lm)
    assert lm.reason == ""
    assert lm.total_m > 2.0
    visible = ~lm.projected
    assert visible.sum() >= 2
    world = to_world(lm.centre, scans["poses"][i])
    err = dist_to_polyline(world, loop)
    assert err[visible].mean() < 0.10
    # Widths against the file's half-widths (0.95 m nominal, 0.82-0.95 m in places) at
    # the nearest centre-line row: [right, left] in both.
    nearest = np.argmin(((world[visible, None, :] - track[None, :, :2]) ** 2).sum(-1), axis=1)
    assert np.abs(lm.widths[visible] - track[nearest, 2:]).mean() < 0.15
    assert np.abs(lm.widths[visible] - ESP_HALF_WIDTH).mean() < 0.15


def test_frames_round_trip():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(20, 2)) * 5
    pose = np.array([3.0, -2.0, 2.5])
    np.testing.assert_allclose(to_vehicle_frame(to_world(pts, pose), pose), pts, atol=1e-12)
    np.testing.assert_allclose(to_world([[1.0, 0.0]], [1.0, 2.0, np.pi / 2]), [[1.0, 3.0]])


# --------------------------------------------------------------------------- synthetic


def test_straight_corridor():
    ranges = cast([line(-50, -1, 50, -1), line(-50, 1, 50, 1)])
    lm = extract(ranges, ANGLES)
    check_consistent(lm)
    assert lm.reason == ""
    assert lm.total_m > 10.0
    assert np.abs(lm.centre[:, 1]).max() < 0.05
    np.testing.assert_allclose(np.abs(lm.normals[:, 1]), 1.0, atol=1e-3)
    visible = ~lm.projected
    np.testing.assert_allclose(lm.widths[visible], 1.0, atol=0.05)
    assert lm.centre[0, 0] < 0.0 < lm.centre[-1, 0]  # the map starts behind the car


@pytest.mark.parametrize("turn", [np.pi / 2, -np.pi / 2, np.pi])
def test_curves_bend_the_right_way(turn):
    centre, right, left = curve_track(turn)
    lm = extract(cast([right, left]), ANGLES)
    check_consistent(lm)
    assert lm.total_m > 6.0
    visible = ~lm.projected
    err = dist_to_polyline(lm.centre, centre)
    assert err[visible].mean() < 0.10
    assert err.mean() < 0.25
    assert np.abs(lm.widths[visible] - 1.0).mean() < 0.1
    heading = np.arctan2(*np.diff(lm.centre, axis=0)[:, ::-1].T)
    assert np.sign(turn) * (heading[-1] - heading[0]) > 0.5
    assert np.sign(turn) * lm.centre[-1, 1] > 1.0
    # The outer wall is the longer one.
    assert lm.long_side == ("right" if turn > 0 else "left")


def test_one_wall_in_range_is_projected_at_nominal_width():
    p = DEFAULT_PARAMS
    lm = extract(cast([line(-50, -1, 50, -1)]), ANGLES)
    check_consistent(lm)
    assert "right wall" in lm.reason
    assert lm.long_side == "right" and lm.short_boundary.shape[0] == 0
    assert lm.visible_m == 0.0 and lm.projected.all() and lm.projected_start == 0
    assert lm.total_m > 5.0
    np.testing.assert_allclose(lm.widths, p.track_width / 2)
    np.testing.assert_allclose(lm.centre[:, 1], -1.0 + p.track_width / 2, atol=0.05)
    # and the mirror image
    lm = extract(cast([line(-50, 1, 50, 1)]), ANGLES)
    check_consistent(lm)
    assert lm.long_side == "left"
    np.testing.assert_allclose(lm.centre[:, 1], 1.0 - p.track_width / 2, atol=0.05)


def test_dead_end_without_any_gap_is_split_not_degenerate():
    walls = [np.array([[-50.0, -1.0], [5.0, -1.0], [5.0, 1.0], [-50.0, 1.0]])]
    ranges = cast(walls)
    assert ranges.max() < 6.0  # one continuous wall, no gap anywhere
    lm = extract(ranges, ANGLES)
    check_consistent(lm)
    assert not lm.is_empty
    assert "split" in lm.reason
    assert np.abs(lm.centre[:, 1]).max() < 0.2  # not on a wall
    assert lm.centre[-1, 0] > 3.0


def test_walls_on_one_side_only_use_the_first():
    # The right wall has an opening; the left wall is out of range.
    ranges = cast([line(-50, -1, 4, -1), line(7, -1, 50, -1)])
    lm = extract(ranges, ANGLES)
    check_consistent(lm)
    assert lm.long_side == "right" and lm.short_boundary.shape[0] == 0
    assert np.all(lm.centre[:, 1] > -0.5)


def test_far_wall_behind_right_is_not_taken_for_the_right_wall():
    # Just out of a corner: the rear-right beams see a far wall before the right wall.
    walls = [line(0.5, -1, 50, -1), line(-50, 1, 50, 1), line(-1.6, -1.3, 1.0, -9, 0.2)]
    ranges = cast(walls)
    lm = extract(ranges, ANGLES)
    check_consistent(lm)
    assert lm.reason == ""
    np.testing.assert_allclose(lm.right_boundary[:, 1], -1.0, atol=1e-6)
    assert np.abs(lm.centre[:, 1]).max() < 0.05
    # The author's first/last rule pairs the far wall with the left wall and fails.
    author = extract(ranges, ANGLES, dataclasses.replace(DEFAULT_PARAMS, wall_choice="first_last"))
    check_consistent(author)
    assert author.visible_m == 0.0


def test_walls_touching_the_car():
    ranges = cast([line(-50, -0.02, 50, -0.02), line(-50, 1.9, 50, 1.9)])
    check_consistent(extract(ranges, ANGLES))


def test_visible_run_rules():
    xs = np.arange(0.0, 4.01, 0.4)
    long_b = np.column_stack([xs, np.full_like(xs, -1.0)])
    short_b = np.column_stack([xs, np.full_like(xs, 1.0)])
    i0, i1, k = _visible_run(long_b, short_b, DEFAULT_PARAMS)
    assert (i0, i1) == (0, xs.shape[0])  # the last pair is kept (author's off-by-one)
    np.testing.assert_array_equal(k, np.arange(xs.shape[0]))
    # Wide pairs before the first valid one are dropped, the run ends at the first gap.
    wide = long_b.copy()
    wide[:2, 1] = -5.0
    wide[6, 1] = -5.0
    assert _visible_run(wide, short_b, DEFAULT_PARAMS)[:2] == (2, 6)
    # A long boundary running past the short one's end leaves the visible run there.
    longer = np.column_stack([np.arange(0.0, 8.01, 0.4), np.full(21, -1.0)])
    i0, i1, _ = _visible_run(longer, short_b, DEFAULT_PARAMS)
    assert (i0, i1) == (0, xs.shape[0])
    relaxed = dataclasses.replace(DEFAULT_PARAMS, clip_short_ends=False)
    assert _visible_run(longer, short_b, relaxed)[1] > xs.shape[0]


# --------------------------------------------------------------------------- robustness


@pytest.mark.parametrize(
    "ranges",
    [
        np.full(1080, MAX_RANGE),
        np.zeros(1080),
        np.full(1080, np.nan),
        np.full(1080, np.inf),
        np.full(1080, -1.0),
        np.full(1080, 1.0),  # a circle round the car
        np.array([]),
        np.array([2.0]),
    ],
    ids=["max", "zeros", "nan", "inf", "negative", "circle", "len0", "len1"],
)
def test_degenerate_scans_never_raise(ranges):
    angles = ANGLES if ranges.shape[0] == 1080 else np.linspace(-2.35, 2.35, ranges.shape[0])
    lm = extract(ranges, angles)
    check_consistent(lm)
    if ranges.shape[0] != 1080 or not np.all(np.isfinite(ranges)) or ranges.max() <= 0:
        assert lm.is_empty and lm.reason


def test_bad_inputs_give_empty_maps():
    assert extract(np.ones(5), np.ones(4)).is_empty
    assert extract(["a", "b"], [0.0, 1.0]).reason
    assert extract(np.ones((2, 540)), ANGLES).n >= 0  # reshaped, not rejected


def test_empty_map_is_cheap_and_shaped():
    lm = LocalMap.empty("why")
    check_consistent(lm)
    assert lm.as_track().shape == (0, 4)
    assert lm.visible_pairs.shape == (0, 2, 2)


def test_invalid_params_raise():
    with pytest.raises(ValueError):
        LocalMapParams(split_distance=0.0)
    with pytest.raises(ValueError):
        LocalMapParams(min_segment_points=0)


SPECIAL = st.sampled_from(
    [0.0, -1.0, np.nan, np.inf, -np.inf, MAX_RANGE, MAX_RANGE + 0.02, 1e-300, 1e300, 0.01]
)
RANGE = st.one_of(SPECIAL, st.floats(-5.0, 40.0, allow_nan=False))
FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@FUZZ
@given(arrays(np.float64, st.integers(0, 1200), elements=RANGE))
def test_random_scans_never_raise(ranges):
    n = ranges.shape[0]
    check_consistent(extract(ranges, np.linspace(-2.35, 2.35, n)))


@FUZZ
@given(
    arrays(np.float64, st.integers(0, 40), elements=RANGE),
    arrays(np.float64, st.integers(0, 40), elements=st.floats(-10, 10) | SPECIAL),
)
def test_tiny_and_mismatched_inputs_never_raise(ranges, angles):
    check_consistent(extract(ranges, angles))


@FUZZ
@given(
    st.integers(0, 4),
    st.lists(st.tuples(st.integers(0, 1079), st.integers(1, 200), SPECIAL), max_size=6),
    st.floats(0.0, 0.2),
    st.integers(0, 2**32 - 1),
)
def test_corrupted_reference_scans_never_raise(esp, i, corruptions, noise, seed):
    scans, _, _ = esp
    ranges = scans["ranges"][i] + np.random.default_rng(seed).normal(0.0, noise, 1080)
    for start, length, value in corruptions:
        ranges[start : start + length] = value
    check_consistent(extract(ranges, ANGLES))


@FUZZ
@given(
    arrays(np.float64, (2, 6, 2), elements=st.floats(-12, 12)),
    st.floats(0.3, 4.0),
)
def test_random_polyline_worlds_never_raise(vertices, offset):
    walls = [vertices[0], vertices[1] + [0.0, offset]]
    check_consistent(extract(cast(walls), ANGLES))


@FUZZ
@given(st.floats(0.5, 2.3), st.floats(-2.5, 2.5), st.floats(-0.6, 0.6))
def test_random_corridors(width, turn, yaw):
    """Curved corridors (narrower than w_max) seen from a rotated car: a consistent map
    whose measured widths add up to the corridor's width."""
    _, right, left = curve_track(turn, radius=6.0, half=width / 2)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    lm = extract(cast([right @ rot.T, left @ rot.T]), ANGLES)
    check_consistent(lm)
    assert not lm.is_empty
    assert lm.reason == ""
    visible = ~lm.projected
    assert np.abs(lm.widths[visible].sum(axis=1) - width).mean() < 0.1


# --------------------------------------------------------------------------- measured width


def one_wall_ends(width: float, right_end: float = 3.0) -> np.ndarray:
    """A straight corridor ``width`` wide whose left wall is seen to x = 20, the right one
    only to ``right_end``: the map beyond is projected from the left wall."""
    return cast(
        [line(-5.0, -width / 2, right_end, -width / 2), line(-5.0, width / 2, 20.0, width / 2)]
    )


@pytest.mark.parametrize("width", [1.4, 2.45])
def test_measured_width_projects_the_track_as_it_is(width):
    """A track wider or narrower than the nominal 1.8 m: with ``width_source="measured"``
    the unseen wall is projected at the width seen, so the centre line stays in the
    middle where the visible part ends; the nominal projection moves it sideways."""
    nominal = LocalMapParams(w_max=3.0)
    measured = LocalMapParams(w_max=3.0, width_source="measured")
    scan = one_wall_ends(width)
    lm_n, lm_m = extract(scan, ANGLES, nominal), extract(scan, ANGLES, measured)
    check_consistent(lm_n, nominal)
    check_consistent(lm_m, measured)
    assert lm_m.projected.any() and lm_m.long_side == "left"
    proj = lm_m.projected
    assert np.abs(lm_m.centre[proj, 1]).max() < 0.05  # the corridor's middle, y = 0
    np.testing.assert_allclose(lm_m.widths[proj], width / 2, atol=0.05)
    shift = abs(width - nominal.track_width) / 2
    assert np.median(np.abs(lm_n.centre[lm_n.projected, 1])) > shift - 0.05


def test_measured_width_needs_enough_visible_pairs():
    p = LocalMapParams(w_max=3.0, width_source="measured", min_width_pairs=10_000)
    lm = extract(one_wall_ends(2.45), ANGLES, p)
    check_consistent(lm, p)
    np.testing.assert_allclose(lm.widths[lm.projected], p.track_width / 2)
    assert np.isnan(lm.measured_width)


def test_a_scan_too_short_to_measure_projects_at_the_width_hint():
    """Too few visible pairs to measure the width: the projection takes the caller's hint
    (the width an earlier scan measured), so the centre line stays in the middle of a
    2.45 m corridor instead of moving (2.45 - 1.8) / 2 m towards the seen wall; a scan
    that can measure ignores the hint and reports what it measured."""
    short = LocalMapParams(w_max=3.0, width_source="measured", min_width_pairs=10_000)
    scan = one_wall_ends(2.45)
    lm = extract(scan, ANGLES, short, width_hint=2.45)
    check_consistent(lm, short)
    np.testing.assert_allclose(lm.widths[lm.projected], 2.45 / 2)
    assert np.abs(lm.centre[lm.projected, 1]).max() < 0.05
    measured = LocalMapParams(w_max=3.0, width_source="measured")
    lm = extract(scan, ANGLES, measured, width_hint=1.0)
    assert lm.measured_width == pytest.approx(2.45, abs=0.05)
    np.testing.assert_allclose(lm.widths[lm.projected], lm.measured_width / 2)


def test_wide_track_stays_visible_with_the_planner_thresholds():
    """Walls 2.5 m apart (the public F1TENTH tracks measure 2.45-2.52 m between their
    walls): at the author's w_max of 2.5 m the visible run breaks wherever noise pushes a
    pair over it; at 3 m the whole corridor is visible."""
    from lmrace.core.planners.local_two_stage_config import PLANNER_LOCALMAP

    rng = np.random.default_rng(3)
    walls = [line(-5.0, -1.25, 20.0, -1.25), line(-5.0, 1.25, 20.0, 1.25)]
    short_runs = 0
    for _ in range(10):
        scan = cast(walls) + rng.normal(0.0, 0.01, ANGLES.shape[0])
        author = extract(scan, ANGLES, DEFAULT_PARAMS)
        ours = extract(scan, ANGLES, PLANNER_LOCALMAP)
        check_consistent(ours, PLANNER_LOCALMAP)
        assert ours.visible_m > 12.0
        short_runs += author.visible_m < 0.5 * ours.visible_m
    assert short_runs >= 3


# --------------------------------------------------------------------------- compiled kernels


def test_compiled_kernels_match_numpy():
    from lmrace.core.localmap_geometry import left_normals, nearest_indices, ray_hits, resample_wall

    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.normal(0.05, 0.02, (300, 2)), axis=0)
    # normals: central differences as np.gradient
    tangent = np.gradient(pts, axis=0)
    ref = np.column_stack([-tangent[:, 1], tangent[:, 0]]) / np.hypot(*tangent.T)[:, None]
    np.testing.assert_allclose(left_normals(pts), ref, atol=1e-12)
    # nearest neighbours
    other = rng.normal(0.0, 3.0, (40, 2))
    k, d2 = nearest_indices(pts, other)
    full = ((pts[:, None] - other[None]) ** 2).sum(-1)
    np.testing.assert_array_equal(k, full.argmin(axis=1))
    np.testing.assert_allclose(d2, full.min(axis=1), atol=1e-12)
    # rays along +y from points below a horizontal segment
    origins = np.column_stack([np.linspace(0.0, 1.0, 5), np.zeros(5)])
    dirs = np.tile([0.0, 1.0], (5, 1))
    poly = np.array([[-1.0, 2.0], [2.0, 2.0]])
    np.testing.assert_allclose(ray_hits(origins, dirs, poly), 2.0)
    assert np.isinf(ray_hits(origins, -dirs, poly)).all()
    # resampling: raw arc length (window 1), no smoothing, is linear interpolation
    out = resample_wall(pts, 1, 0.0, 0.4, 0)
    s_raw = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    grid = np.linspace(0.0, s_raw[-1], out.shape[0])
    expect = np.column_stack([np.interp(grid, s_raw, pts[:, 0]), np.interp(grid, s_raw, pts[:, 1])])
    np.testing.assert_allclose(out, expect, atol=1e-9)
    assert out.shape[0] == int(s_raw[-1] / 0.4) + 1


def test_the_extraction_kernels_match_their_numpy_definitions():
    """Each compiled step of the extraction gives, bit for bit, what its numpy definition
    gives (the laps of the local planner are the same with either)."""
    from lmrace.core.localmap_geometry import (
        median_distance,
        pick_walls,
        polyline_length,
        project_wall,
        resample_centre,
        scan_points,
        visible_run,
    )

    rng = np.random.default_rng(3)
    # points: finite returns inside the range window, ahead of the car or beside it
    ranges = rng.uniform(0.0, 12.0, ANGLES.shape[0])
    ranges[::17], ranges[5::23] = np.nan, np.inf
    x, y = ranges * np.cos(ANGLES), ranges * np.sin(ANGLES)
    with np.errstate(invalid="ignore"):
        keep = (np.isfinite(ranges) & (ranges > 0.5) & (ranges < 10.0)
                & (x > -1.0) & ((x > 0.0) | (np.abs(y) < 0.4)))  # fmt: skip
    pts = scan_points(ranges, np.cos(ANGLES), np.sin(ANGLES), 0.5, 10.0, -1.0, 0.4)
    np.testing.assert_array_equal(pts, np.column_stack([x[keep], y[keep]]))
    # length of a polyline: its chords summed in order
    wall = np.cumsum(rng.normal(0.1, 0.05, (80, 2)), axis=0)
    assert polyline_length(wall) == np.cumsum(np.hypot(*np.diff(wall, axis=0).T))[-1]
    # the first run of pairs closer than w_max
    d2 = rng.uniform(0.0, 9.0, 80)
    k = np.zeros(80, dtype=np.intp)
    valid = d2 < 2.5 * 2.5
    i0 = int(np.argmax(valid))
    i1 = i0 + int(np.argmin(valid[i0:])) if not valid[i0:].all() else 80
    assert visible_run(wall, wall[:3], k + 1, d2, 2.5, False) == (i0, i1)
    # the wall offset along its normals, cut at a cusp, after the fold-back guard
    normals = np.column_stack([-np.sin(np.linspace(0, 4, 80)), np.cos(np.linspace(0, 4, 80))])
    offset = wall[10:] + 1.2 * normals[10:]
    centre = 0.5 * (wall[10:] + offset)
    forward = np.einsum("ij,ij->i", np.diff(centre, axis=0), np.diff(wall[10:], axis=0)) > 0.0
    n_keep = int(np.argmin(forward)) + 1 if not forward.all() else forward.size + 1
    last, direction = centre[5], np.array([0.6, 0.8])
    ahead = (centre[:n_keep] - last) @ direction > 0.0
    first = int(np.argmax(ahead)) if ahead.any() else n_keep
    rest, off = project_wall(wall, normals, 10, 1.2, True, last, direction)
    np.testing.assert_array_equal(rest, wall[10:][first:n_keep])
    np.testing.assert_array_equal(off, offset[first:n_keep])
    # centre line: repeated midpoints dropped, then linspace and interp over arc length
    raw = np.repeat(wall[:30], 2, axis=0)
    steps = np.hypot(*np.diff(raw, axis=0).T)
    kept = np.concatenate([[True], steps > 1e-9])
    s_raw = np.concatenate([[0.0], np.cumsum(steps[steps > 1e-9])])
    s_out = np.linspace(0.0, s_raw[-1], max(int(s_raw[-1] / 0.1) + 1, 2))
    s, line, s_kept, keep_mask = resample_centre(raw, 0.1, 1e-9)
    np.testing.assert_array_equal(keep_mask, kept)
    np.testing.assert_array_equal(s_kept, s_raw)
    np.testing.assert_array_equal(s, s_out)
    np.testing.assert_array_equal(line[:, 0], np.interp(s_out, s_raw, raw[kept, 0]))
    np.testing.assert_array_equal(line[:, 1], np.interp(s_out, s_raw, raw[kept, 1]))
    # the median pair length
    other = wall + rng.normal(0.0, 1.0, wall.shape)
    lengths = np.sort(np.hypot(*(wall - other).T))
    assert median_distance(wall, other) == 0.5 * (lengths[40] + lengths[39])
    # walls: the nearest candidate on each side, the first of equals; or first and last
    nearest = np.array([[4.0, 1.0], [1.0, -0.5], [1.0, -0.2], [2.0, 0.3], [0.5, -1.0]])
    assert pick_walls(nearest, False) == (4, 3)
    assert pick_walls(nearest[:3], False) == (1, 0)
    assert pick_walls(nearest, True) == (-1, -1)
    assert pick_walls(nearest[1:4], True) == (0, 2)
