"""Minimum-curvature QP, speed profile and raceline pipeline."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import free_widths
from lmrace.core.mincurv import cut_crossings
from lmrace.core.mincurv.spline import _layout
from lmrace.core.track import Track
from lmrace.core.trajopt import (
    CrossedNormalsError,
    InfeasibleError,
    MinCurvParams,
    MinCurvSolver,
    RacelineParams,
    SpeedParams,
    TooNarrowError,
    TrajoptError,
    anchor_reference,
    compute_raceline,
    linearise,
    min_curvature,
    numerical_heading_curvature,
    speed_profile,
    spline_curvature,
)

SPACING = 0.4
HALF_WIDTH = 0.9
EXCLUSION = 1.0
LOCAL = MinCurvParams(vehicle_width=EXCLUSION, kappa_bound=0.8)


def ring(radius: float = 5.0, spacing: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """CCW circle (N, 2) and unit half-widths."""
    n = int(round(2 * np.pi * radius / spacing))
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.c_[radius * np.cos(th), radius * np.sin(th)], np.ones((n, 2))


def chicane(n: int = 31, amplitude: float = 0.8, length: float = 12.0) -> np.ndarray:
    """An open S-bend: y = A sin(2π x / L) over one period."""
    x = np.linspace(0.0, length, n)
    return np.c_[x, amplitude * np.sin(2 * np.pi * x / length)]


def local_segments(track: Track, count: int, length: float = 11.0) -> list[np.ndarray]:
    """Centre-line pieces in the car's frame, as a local map gives them (0.4 m spacing)."""
    out = []
    n = int(length / SPACING) + 1
    for s0 in np.linspace(0.0, track.length, count, endpoint=False):
        pts = track.at(s0 - 0.9 + np.arange(n) * SPACING)
        x, y, yaw = track.pose_at(s0)
        c, s = np.cos(yaw), np.sin(yaw)
        rel = pts - np.array([x, y])
        out.append(np.c_[c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
    return out


def load_track(folder, name: str) -> Track:
    data = np.loadtxt(folder / f"{name}_centerline.csv", delimiter=",")
    return Track(data[:, :2], data[:, 2:4], name=name)


@pytest.fixture(scope="module")
def aut(real_maps_dir) -> Track:
    return load_track(real_maps_dir("aut"), "aut")


# --------------------------------------------------------------------------- spline system


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("scaling", ["distance", "none"])
def test_dense_and_sparse_linearisations_agree(closed: bool, scaling: str) -> None:
    """The moment form (fast path) and the 4S coefficient system (reference) are one spline."""
    if closed:
        th = np.sort(np.random.default_rng(1).uniform(0, 2 * np.pi, 50))
        pts = np.c_[5 * np.cos(th) + 0.3 * np.cos(3 * th), 4 * np.sin(th)]
    else:
        pts = chicane()
    prm = MinCurvParams(spline_scaling=scaling)
    dense = linearise(pts, closed, prm, start_heading=0.2)
    sparse = linearise(pts, closed, prm, start_heading=0.2, dense=False)
    assert np.allclose(dense.kappa_ref, sparse.kappa_ref, atol=1e-9)
    assert np.allclose(dense.normals, sparse.normals, atol=1e-9)
    exact = spline_curvature(pts, closed, spline_scaling=scaling, start_heading=0.2)
    assert np.allclose(exact, dense.kappa_ref, atol=1e-9)


def test_spline_curvature_of_a_circle() -> None:
    pts, _ = ring(4.0)
    assert np.allclose(spline_curvature(pts, True), 0.25, atol=1e-4)


# --------------------------------------------------------------------------- QP behaviour


@pytest.mark.parametrize("backend", ["daqp", "osqp", "clarabel", "cvxpy-clarabel"])
def test_straight_corridor_stays_straight(backend: str) -> None:
    x = np.linspace(0.0, 12.0, 31)
    pts = np.c_[x, np.zeros_like(x)]
    res = min_curvature(
        pts,
        np.full((31, 2), HALF_WIDTH),
        closed=False,
        pin_start=True,
        start_heading=0.0,
        end_heading=0.0,
        params=LOCAL,
        backend=backend,
    )
    assert np.abs(res.alpha).max() < 1e-6
    assert np.abs(res.kappa).max() < 1e-6


@pytest.mark.parametrize("backend", ["daqp", "osqp", "cvxpy-clarabel"])
def test_chicane_lowers_exact_curvature(backend: str) -> None:
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    res = min_curvature(pts, widths, closed=False, pin_start=True, params=LOCAL, backend=backend)
    centre = spline_curvature(pts, False)
    heads = {"start_heading": res.start_heading, "end_heading": res.end_heading}
    exact = spline_curvature(res.points, False, **heads)
    assert np.allclose(exact, res.kappa)
    assert np.sum(exact**2) < 0.7 * np.sum(centre**2)
    assert np.all(res.alpha >= res.lower - 1e-7) and np.all(res.alpha <= res.upper + 1e-7)
    assert abs(res.alpha[0]) <= LOCAL.pin_tolerance + 1e-9


def test_bounds_pair_widths_with_normal_side() -> None:
    """Right-pointing normals swap the width columns; α is reported along the given normals."""
    pts = chicane()
    n = pts.shape[0]
    widths = np.column_stack([np.full(n, 0.3), np.full(n, 0.9)])  # [right, left]
    left = min_curvature(pts, widths, closed=False, params=MinCurvParams(), backend="clarabel")
    right = min_curvature(
        pts,
        widths,
        closed=False,
        normals=-left.normals,
        normals_side="right",
        params=MinCurvParams(),
        backend="clarabel",
    )
    assert np.allclose(left.lower, -0.3) and np.allclose(left.upper, 0.9)
    assert np.allclose(right.lower, -0.9) and np.allclose(right.upper, 0.3)
    assert np.allclose(left.points, right.points, atol=1e-6)
    with pytest.raises(ValueError, match="do not point right"):
        min_curvature(pts, widths, closed=False, normals=left.normals, normals_side="right")


def test_consistent_cost_minimises_linearised_curvature() -> None:
    pts = chicane(amplitude=1.2)
    widths = np.full((pts.shape[0], 2), 0.6)
    cons = min_curvature(pts, widths, closed=False, params=MinCurvParams(), backend="clarabel")
    tph = min_curvature(
        pts, widths, closed=False, params=MinCurvParams(cost_form="tph"), backend="clarabel"
    )
    assert np.sum(cons.kappa_lin**2) < np.sum(tph.kappa_lin**2)
    assert np.abs(cons.alpha - tph.alpha).max() > 1e-3


def test_ring_moves_inside_linearisation_artefact() -> None:
    """Fixture F1: frozen tangents model an offset ring as κ = ρ/R², so the QP goes inside."""
    pts, widths = ring(5.0)
    for form in ("consistent", "tph"):
        res = min_curvature(
            pts, widths, closed=True, params=MinCurvParams(kappa_bound=1.0, cost_form=form)
        )
        assert np.allclose(res.alpha, 1.0, atol=1e-6)  # left normals: +1 = inner boundary
        assert np.allclose(res.kappa, 0.25, atol=1e-4)
        assert res.linearisation_error == pytest.approx(0.25 - 4.0 / 25.0, abs=1e-3)
    path = Track(res.points, np.zeros_like(res.points)).resample(0.2)
    seg = np.diff(np.vstack([path.points, path.points[:1]]), axis=0)
    ds = np.hypot(seg[:, 0], seg[:, 1])
    assert ds.sum() == pytest.approx(25.13, abs=0.01)
    prof = speed_profile(path.curvature, ds, SpeedParams(mu=0.6), closed=True)
    assert np.allclose(prof.v, np.sqrt(5.1 * 4.0), atol=1e-3)
    assert prof.lap_time == pytest.approx(5.565, abs=2e-3)


def test_iterations_reduce_the_linearisation_error() -> None:
    pts = chicane(n=41, amplitude=1.5, length=14.0)
    widths = np.full((pts.shape[0], 2), 0.5)
    one = min_curvature(pts, widths, closed=False, params=MinCurvParams())
    many = min_curvature(pts, widths, closed=False, params=MinCurvParams(iterations=6))
    assert many.iterations > 1 and len(many.linearisation_errors) == many.iterations
    assert many.linearisation_error < 0.5 * one.linearisation_error
    assert np.all(many.alpha >= many.lower - 1e-3) and np.all(many.alpha <= many.upper + 1e-3)


def test_exact_curvature_off_returns_the_same_path_with_the_linearised_curvature() -> None:
    """exact_curvature=False skips only the result's spline curvature (one iteration); with
    more iterations the error still steers them, so it is evaluated anyway."""
    pts = chicane(n=41, amplitude=1.5, length=14.0)
    widths = np.full((pts.shape[0], 2), 0.5)
    exact = min_curvature(pts, widths, closed=False, params=MinCurvParams())
    lin = min_curvature(pts, widths, closed=False, params=MinCurvParams(exact_curvature=False))
    assert np.array_equal(lin.points, exact.points)
    assert np.array_equal(lin.kappa, exact.kappa_lin) and not np.array_equal(lin.kappa, exact.kappa)
    assert lin.iterations == 1 and np.isnan(lin.linearisation_error)
    many = MinCurvParams(exact_curvature=False, iterations=3)
    assert np.isfinite(min_curvature(pts, widths, closed=False, params=many).linearisation_error)


def test_anchor_reference_prepends_the_car() -> None:
    pts = np.c_[np.linspace(-0.9, 10.0, 28), np.full(28, 0.2)]
    widths = np.full((28, 2), HALF_WIDTH)
    apts, awid = anchor_reference(pts, widths)
    assert np.allclose(apts[0], 0.0) and np.all(apts[1:, 0] > 0.1)
    assert awid[0] == pytest.approx([HALF_WIDTH - 0.2, HALF_WIDTH + 0.2])
    res = min_curvature(apts, awid, closed=False, pin_start=True, start_heading=0.0, params=LOCAL)
    assert abs(res.alpha[0]) <= LOCAL.pin_tolerance + 1e-9


# --------------------------------------------------------------------------- typed errors


def test_too_narrow_reports_indices() -> None:
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    widths[[4, 9], :] = 0.3
    with pytest.raises(TooNarrowError) as err:
        min_curvature(pts, widths, closed=False, params=LOCAL)
    assert list(err.value.indices) == [4, 9]
    assert isinstance(err.value, TrajoptError)


def test_crossed_normals_report_indices() -> None:
    th = np.linspace(0.0, np.pi, 12)
    pts = np.c_[0.3 * np.cos(th), 0.3 * np.sin(th)]  # radius 0.3, corridor ±1
    with pytest.raises(CrossedNormalsError) as err:
        min_curvature(pts, np.ones((12, 2)), closed=False)
    assert err.value.indices.size > 0 and err.value.pairs.shape[1] == 2


def test_crossed_normals_are_cut_on_the_inside_only() -> None:
    """A left bend of radius 0.8 m in a ±1.2 m corridor: the left normals meet near the
    bend's centre, so the crossings lie left (inside); the cut keeps every right width and
    ends the left corridor short of the crossing, after which the QP solves."""
    th = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 16)
    pts = np.c_[0.8 * np.cos(th), 0.8 + 0.8 * np.sin(th)]  # from (0, 0), turning left
    widths = np.full((16, 2), 1.2)
    params = MinCurvParams(vehicle_width=0.5)
    with pytest.raises(CrossedNormalsError) as err:
        min_curvature(pts, widths, closed=False, params=params)
    off = err.value.offsets
    assert off is not None and off.shape == err.value.pairs.shape
    assert np.all(off > 0.5) and np.all(off < 0.95)  # left, near the centre (0.8 m)
    cut = cut_crossings(widths, err.value, 0.5, 0.8, floor=0.3)
    assert np.array_equal(cut[:, 0], widths[:, 0])
    crossed = np.unique(err.value.pairs)
    assert np.all(cut[crossed, 1] < 0.25 + 0.8 * 0.95)
    assert np.all(cut[crossed, 1] >= 0.3)
    res = min_curvature(pts, cut, closed=False, params=params)
    assert np.all(res.alpha <= cut[:, 1] - 0.25 + 1e-6)


@pytest.mark.parametrize("backend", ["daqp", "osqp", "clarabel", "cvxpy-clarabel"])
def test_impossible_curvature_bound_is_infeasible(backend: str) -> None:
    pts, _ = ring(3.0, spacing=0.3)
    with pytest.raises(InfeasibleError):
        min_curvature(
            pts,
            np.full((pts.shape[0], 2), 0.2),
            closed=True,
            params=MinCurvParams(kappa_bound=0.1),
            backend=backend,
        )


# --------------------------------------------------------------------------- fast path


def solved_beside_cvxpy(solver: MinCurvSolver, aut: Track):
    """(fast, reference) results of ``solver`` and cvxpy on aut's local segments; where
    cvxpy finds the QP infeasible, asserts that ``solver`` does too and yields nothing."""
    widths = np.full((28, 2), HALF_WIDTH)
    for pts in local_segments(aut, 24):
        try:
            ref = min_curvature(
                pts, widths, closed=False, pin_start=True, params=LOCAL, backend="cvxpy-clarabel"
            )
        except TrajoptError:
            with pytest.raises(TrajoptError):
                solver.solve(pts, widths, pin_start=True)
            continue
        yield solver.solve(pts, widths, pin_start=True), ref


def test_fast_path_matches_cvxpy_on_local_segments(aut: Track) -> None:
    checked = 0
    for fast, ref in solved_beside_cvxpy(MinCurvSolver(LOCAL), aut):
        scale = max(ref.cost, 1e-6)
        assert fast.cost == pytest.approx(ref.cost, rel=1e-6, abs=1e-9 * scale)
        if "exact" in fast.status:  # the KKT-verified optimum: unique thanks to the ridge
            assert np.abs(fast.alpha - ref.alpha).max() < 1e-4
            checked += 1
    assert checked >= 20


def test_fast_path_matches_cvxpy_on_a_chicane() -> None:
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    for backend in ("cvxpy-clarabel", "clarabel"):
        ref = min_curvature(
            pts, widths, closed=False, pin_start=True, params=LOCAL, backend=backend
        )
        fast = MinCurvSolver(LOCAL).solve(pts, widths, pin_start=True)
        assert np.abs(fast.alpha - ref.alpha).max() < 1e-4, backend


@pytest.mark.parametrize("backend", ["osqp-sparse", "cvxpy-osqp", "quadprog"])
def test_unknown_backend_is_rejected(backend: str) -> None:
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    with pytest.raises(ValueError, match="unknown backend"):
        min_curvature(pts, widths, closed=False, params=LOCAL, backend=backend)  # type: ignore[arg-type]


def test_runtime_does_not_import_cvxpy() -> None:
    """cvxpy is a dev dependency: only the test oracle (``cvxpy-clarabel``) may load it."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from lmrace.core.trajopt import MinCurvSolver, min_curvature\n"
        "x = np.linspace(0.0, 12.0, 31)\n"
        "pts = np.c_[x, 0.8 * np.sin(2 * np.pi * x / 12.0)]\n"
        "w = np.full((31, 2), 0.9)\n"
        "MinCurvSolver().solve(pts, w, pin_start=True)\n"
        "min_curvature(pts, w, closed=False, backend='clarabel')\n"
        "assert 'cvxpy' not in sys.modules, 'cvxpy imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_fast_solver_reuses_its_osqp_instance() -> None:
    solver = MinCurvSolver(LOCAL)
    widths = np.full((31, 2), HALF_WIDTH)
    for amp in (0.4, 0.8, 1.2):
        solver.solve(chicane(amplitude=amp), widths, pin_start=True)
    assert list(solver._qps) == [(31, False)]


# --------------------------------------------------------------------------- speed profile


def test_speed_profile_straight_fixture_f2() -> None:
    s = np.linspace(0.0, 30.0, 151)
    prof = speed_profile(
        np.zeros(151), np.diff(s), SpeedParams(mu=0.6), closed=False, v_start=0.0, v_end=0.0
    )
    assert np.interp(5.0, s, prof.v) == pytest.approx(7.141, abs=1e-3)
    assert s[np.argmax(prof.v >= 8.0 - 1e-9)] == pytest.approx(6.4)
    assert prof.v[0] == 0.0 and prof.v[-1] == 0.0
    assert np.allclose(prof.v, prof.v[::-1])
    assert prof.lap_time == pytest.approx(5.319, abs=1e-3)


def test_speed_profile_closed_is_periodic_and_limited() -> None:
    n = 400
    kappa = 0.6 * np.sin(np.linspace(0, 6 * np.pi, n, endpoint=False)) ** 2
    ds = np.full(n, 0.2)
    prm = SpeedParams(mu=0.6)
    prof = speed_profile(kappa, ds, prm, closed=True)
    assert prof.dt.size == n and prof.lap_time == pytest.approx(prof.dt.sum())
    assert np.all(prof.v <= np.sqrt(0.6 * 8.5 / np.maximum(np.abs(kappa), 1e-12)) + 1e-9)
    assert np.all(prof.a_x <= 0.6 * 8.5 + 1e-9) and np.all(prof.a_x >= -0.6 * 8.5 - 1e-9)
    rolled = speed_profile(np.roll(kappa, 57), ds, prm, closed=True)
    assert np.allclose(np.roll(prof.v, 57), rolled.v)


def test_speed_profile_ellipse_is_faster_than_diamond() -> None:
    kappa = np.concatenate([np.zeros(50), 0.5 * np.sin(np.linspace(0, np.pi, 40)), np.zeros(50)])
    ds = np.full(kappa.size - 1, 0.2)
    diamond = speed_profile(kappa, ds, SpeedParams(), closed=False, v_start=8.0)
    ellipse = speed_profile(kappa, ds, SpeedParams(exponent=2.0), closed=False, v_start=8.0)
    assert ellipse.lap_time < diamond.lap_time


# --------------------------------------------------------------------------- pipeline


def test_numerical_curvature_of_a_circle() -> None:
    pts, _ = ring(5.0)
    psi, kappa = numerical_heading_curvature(pts, True)
    assert np.allclose(kappa, 0.2, atol=2e-3)
    tangent = np.arctan2(pts[:, 0], -pts[:, 1])
    assert np.allclose(np.angle(np.exp(1j * (psi - tangent))), 0.0, atol=1e-6)


def test_numerical_curvature_of_an_open_arc() -> None:
    """Open: the chords are clipped at the ends, so the interior reads 1/R exactly and the
    one-sided ends still see the arc's turn, with the heading of the chords."""
    u = np.linspace(0.0, 2.0, 41)
    pts = 4.0 * np.c_[np.sin(u), 1.0 - np.cos(u)]  # radius 4 m, turning left from +x
    psi, kappa = numerical_heading_curvature(pts, False, psi_window=0.4, kappa_window=0.8)
    assert np.allclose(kappa[6:-6], 0.25, atol=1e-4)
    assert np.all(kappa > 0.1) and np.all(np.isfinite(kappa))
    assert np.allclose(psi[3:-3], u[3:-3], atol=2e-3)


def test_numerical_curvature_of_repeated_points_does_not_raise() -> None:
    """A zero chord gives a non-finite curvature, as numpy's division does, not an error."""
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    _, kappa = numerical_heading_curvature(pts, False, psi_window=0.1, kappa_window=0.1)
    assert kappa.shape == (3,) and not np.all(np.isfinite(kappa))


def test_aut_raceline(aut: Track) -> None:
    """On aut: lower exact Σκ² than the centre line, inside the corridor, author's lap time."""
    prm = RacelineParams(speed=SpeedParams(mu=0.6))
    rl = compute_raceline(aut, prm)
    res = rl.result
    ref_kappa = spline_curvature(rl.reference.points, True)
    assert np.allclose(res.kappa, spline_curvature(res.points, True))
    assert res.sum_sq_curvature < np.sum(ref_kappa**2)  # the smoothed centre line
    raw = aut.resample(0.2)
    assert res.sum_sq_curvature < 0.6 * np.sum(spline_curvature(raw.points, True) ** 2)
    assert np.all(res.alpha >= res.lower - 1e-6) and np.all(res.alpha <= res.upper + 1e-6)
    _, d = aut.project(rl.points)
    assert np.all(np.abs(d) <= prm.half_width - prm.vehicle_width / 2 + 0.02)
    assert rl.lap_time == pytest.approx(18.78, abs=0.15)  # reference: 18.78 (consistent cost)
    rows = rl.rows()
    assert rows.shape == (rl.points.shape[0], 7) and rows[0, 0] == 0.0


def test_aut_raceline_parity_settings(aut: Track) -> None:
    """TPH cost + the author's open estimate reproduce the reference 18.84 s / 17.50 s."""
    prm = RacelineParams(
        curvature="numerical", profile="open", mincurv=MinCurvParams(cost_form="tph")
    )
    laps = [
        compute_raceline(aut, replace(prm, speed=SpeedParams(mu=mu))).lap_time for mu in (0.6, 0.7)
    ]
    assert laps[0] == pytest.approx(18.84, abs=0.1)
    assert laps[1] == pytest.approx(17.50, abs=0.1)


def test_fast_path_cache_is_per_size() -> None:
    assert _layout(28, False) is _layout(28, False)


# --------------------------------------------------------------------------- global planner


def ellipse_track() -> Track:
    th = np.linspace(0.0, 2 * np.pi, 300, endpoint=False)
    pts = np.c_[12.0 * np.cos(th), 7.0 * np.sin(th)]
    return Track(pts, np.full((300, 2), HALF_WIDTH), name="ellipse")


def test_global_two_stage_config_defaults_and_overrides() -> None:
    from lmrace.core.config import ConfigError, load_run_config
    from lmrace.core.planners.global_two_stage import GlobalTwoStageConfig

    cfg = load_run_config(GlobalTwoStageConfig).planner
    assert cfg == GlobalTwoStageConfig()
    assert (cfg.mu, cfg.v_max, cfg.lookahead_const, cfg.lookahead_speed) == (0.7, 8.0, 0.6, 0.0875)
    over = load_run_config(
        GlobalTwoStageConfig, overrides=["planner.mu=0.6", "planner.localisation=true"]
    ).planner
    assert over.mu == 0.6 and over.localisation == "true"
    assert over.raceline_params().speed.mu == 0.6
    with pytest.raises(ConfigError):
        load_run_config(GlobalTwoStageConfig, overrides=["planner.mu=-1"])


def test_global_two_stage_caches_its_raceline(tmp_path) -> None:
    from lmrace.core.planners.base import MapObservation
    from lmrace.core.planners.global_two_stage import GlobalTwoStage, GlobalTwoStageConfig

    track = ellipse_track()
    first = GlobalTwoStage(GlobalTwoStageConfig(), track, cache_dir=tmp_path)
    again = GlobalTwoStage(GlobalTwoStageConfig(), track, cache_dir=tmp_path)
    other = GlobalTwoStage(GlobalTwoStageConfig(mu=0.6), track, cache_dir=tmp_path)
    assert not first.from_cache and again.from_cache and not other.from_cache
    assert len(list(tmp_path.glob("*.npz"))) == 2
    assert np.allclose(first.raceline.v, again.raceline.v)
    assert again.raceline.lap_time == pytest.approx(first.raceline.lap_time)
    assert other.raceline.lap_time > first.raceline.lap_time
    pose = track.start_pose
    action = again.plan(MapObservation(scan=np.zeros(4), speed=0.0, pose=pose))
    assert abs(action.steer) <= 0.4 and action.speed > 0
    assert again.stats() == {"raceline_fallback": 0}


def test_raceline_csv_format() -> None:
    from lmrace.core.results import raceline_csv_text

    line = compute_raceline(ellipse_track())
    text = raceline_csv_text(line, "test").splitlines()
    assert text[0] == "# test"
    assert text[1] == "# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2"
    rows = np.array([[float(v) for v in row.split(";")] for row in text[2:]])
    assert rows.shape == (line.points.shape[0], 7)
    chord = rows[1, 1:3] - rows[-1, 1:3]  # central chord at row 0
    heading = np.arctan2(chord[1], chord[0])
    assert np.angle(np.exp(1j * (rows[0, 3] - (heading - np.pi / 2)))) == pytest.approx(0, abs=1e-3)


# --------------------------------------------------------------------------- DAQP, consistency


def test_daqp_fast_path_matches_cvxpy_on_local_segments(aut: Track) -> None:
    """The active-set solve is the QP's exact optimum (unique thanks to the ridge)."""
    checked = 0
    for fast, ref in solved_beside_cvxpy(MinCurvSolver(replace(LOCAL, backend="daqp")), aut):
        assert fast.backend == "daqp"
        assert np.abs(fast.alpha - ref.alpha).max() < 1e-4
        checked += 1
    assert checked >= 20


def test_daqp_and_osqp_give_the_same_local_plans(aut: Track) -> None:
    daqp = MinCurvSolver(replace(LOCAL, backend="daqp", ridge=0.01))
    osqp = MinCurvSolver(replace(LOCAL, ridge=0.01))
    widths = np.full((28, 2), HALF_WIDTH)
    for pts in local_segments(aut, 12):
        try:
            a = daqp.solve(pts, widths, pin_start=True, start_heading=0.0)
        except TrajoptError:
            continue
        b = osqp.solve(pts, widths, pin_start=True, start_heading=0.0)
        assert np.abs(a.alpha - b.alpha).max() < 1e-6


def test_offsets_along_normals_finds_the_nearest_crossing() -> None:
    from lmrace.core.mincurv.prior import offsets_along_normals

    x = np.linspace(0.0, 10.0, 26)
    points = np.c_[x, np.zeros_like(x)]
    normals = np.tile([0.0, 1.0], (x.size, 1))
    path = np.c_[np.linspace(-1.0, 6.0, 15), np.full(15, 0.3)]  # ends at x = 6
    offsets, found = offsets_along_normals(points, normals, path, max_offset=1.0)
    assert np.all(found == (x <= 6.0))
    np.testing.assert_allclose(offsets[found], 0.3)
    assert np.all(offsets[~found] == 0.0)
    _, found_far = offsets_along_normals(points, normals, path + [0.0, 2.0], max_offset=1.0)
    assert not found_far.any()


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_consistency_term_pulls_the_path_to_the_previous_one(backend: str) -> None:
    """A straight corridor: the plain optimum is the centre line; a previous path 0.3 m to
    the left pulls the new one towards it, the more the heavier its weight, and only where
    it exists."""
    x = np.linspace(0.0, 12.0, 31)
    pts = np.c_[x, np.zeros_like(x)]
    widths = np.full((31, 2), HALF_WIDTH)
    prior = np.c_[np.linspace(-1.0, 8.0, 20), np.full(20, 0.3)]
    params = replace(LOCAL, backend=backend)
    kw = {"closed": False, "pin_start": True, "start_heading": 0.0, "params": params}
    plain = min_curvature(pts, widths, **kw)
    light = min_curvature(pts, widths, prior_path=prior, prior_weight=0.01, **kw)
    heavy = min_curvature(pts, widths, prior_path=prior, prior_weight=10.0, **kw)
    assert np.abs(plain.alpha).max() < 1e-6
    mid = (x > 3.0) & (x < 7.0)
    assert np.all(heavy.alpha[mid] > light.alpha[mid]) and np.all(light.alpha[mid] > 0.0)
    assert np.abs(heavy.alpha[mid] - 0.3).max() < 0.05
    assert abs(heavy.alpha[0]) <= params.pin_tolerance + 1e-9  # the pin still holds


def test_consistency_term_needs_a_dense_backend() -> None:
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    with pytest.raises(ValueError, match="dense backend"):
        min_curvature(
            pts, widths, closed=False, params=LOCAL, backend="clarabel",
            prior_path=pts, prior_weight=1.0,
        )  # fmt: skip


def test_daqp_interrupt_is_not_a_qp_failure(monkeypatch) -> None:
    """A Ctrl-C during a DAQP solve reaches Python as KeyboardInterrupt, never as a
    TrajoptError the planner would count as a failed QP."""
    import daqp

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(daqp, "solve", interrupted)
    pts = chicane()
    widths = np.full((pts.shape[0], 2), HALF_WIDTH)
    with pytest.raises(KeyboardInterrupt):
        MinCurvSolver(replace(LOCAL, backend="daqp")).solve(pts, widths, pin_start=True)


# --------------------------------------------------------------------------- walls of the map

MAP_RES = 0.02
"""Cell size of the test maps (m)."""


def ellipse_walls(half_free: float) -> OccupancyGrid:
    """A grid around :func:`ellipse_track` whose walls are ``half_free`` from its centre line
    on both sides (less than the file's HALF_WIDTH), from the distance to a dense ellipse."""
    xs = np.arange(-14.0, 14.0, MAP_RES) + MAP_RES / 2
    ys = np.arange(-9.0, 9.0, MAP_RES) + MAP_RES / 2
    gx, gy = np.meshgrid(xs, ys)
    th = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    dense = np.c_[12.0 * np.cos(th), 7.0 * np.sin(th)]
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(dense).query(np.c_[gx.ravel(), gy.ravel()])
    occupied = (distance > half_free).reshape(gx.shape)
    return OccupancyGrid(occupied, MAP_RES, (-14.0, -9.0))


def test_free_widths_measure_the_walls() -> None:
    track = ellipse_track()
    free = free_widths(ellipse_walls(0.6), track.points, track.normals)
    assert free.shape == (track.points.shape[0], 2)
    assert np.allclose(free, 0.6, atol=2 * MAP_RES)


def test_raceline_keeps_its_margin_from_the_walls_of_the_map() -> None:
    """The file says 0.9 m each side, the map has 0.6 m: with the grid the raceline keeps
    wall_margin from the walls (measured along its own normals), without it it does not."""
    track, grid = ellipse_track(), ellipse_walls(0.6)
    margin = 0.45
    prm = RacelineParams(half_width=None, wall_margin=margin)
    cut = compute_raceline(track, prm, grid)
    blind = compute_raceline(track, prm)
    room = free_widths(grid, cut.points, cut.path.normals).min()
    assert room >= margin - 2 * MAP_RES
    assert free_widths(grid, blind.points, blind.path.normals).min() < margin - 0.1
    assert cut.lap_time > blind.lap_time  # less room, a slower line
    off = compute_raceline(track, replace(prm, wall_margin=None), grid)
    assert np.array_equal(off.points, blind.points)


@pytest.mark.parametrize("closed", [False, True])
def test_the_compiled_spline_and_profile_steps_match_their_numpy_definitions(closed: bool) -> None:
    """The compiled steps of the QP's linearisation, of the speed profile and of the path
    geometry give, bit for bit, what their numpy definitions give."""
    from lmrace.core.control import path_segments
    from lmrace.core.localmap_geometry import chord_lengths
    from lmrace.core.mincurv.linearise import _sensitivity
    from lmrace.core.mincurv.spline import _moment_d1, _normals_from_d1
    from lmrace.core.speed import SpeedParams, _lateral, _times, lateral_limit

    rng = np.random.default_rng(7)
    n = 40
    pts = np.cumsum(rng.normal(0.2, 0.1, (n, 2)), axis=0)
    nxt = np.roll(pts, -1, axis=0) if closed else pts[1:]
    base = pts if closed else pts[:-1]
    chords = np.hypot(nxt[:, 0] - base[:, 0], nxt[:, 1] - base[:, 1])
    np.testing.assert_array_equal(chord_lengths(pts, closed), chords)
    segs = path_segments(pts, closed)
    direction = nxt - base
    np.testing.assert_array_equal(segs.direction, direction)
    np.testing.assert_array_equal(segs.len2, np.einsum("ij,ij->i", direction, direction))
    np.testing.assert_array_equal(segs.length, np.sqrt(segs.len2))
    # node derivatives of the moment form
    m = rng.normal(0.0, 1.0, (n, 2))
    g_e = rng.normal(0.0, 1.0, 2)
    h = chords
    if closed:
        d1 = (nxt - pts) / h[:, None] - h[:, None] * (2.0 * m + np.roll(m, -1, axis=0)) / 6.0
    else:
        d1 = (pts[1:] - pts[:-1]) / h[:, None] - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        d1 = np.vstack([d1, g_e[None, :]])
    np.testing.assert_array_equal(_moment_d1(pts, h, m, closed, None if closed else g_e), d1)
    norm = np.hypot(d1[:, 0], d1[:, 1])
    nrm = np.stack([-d1[:, 1] / norm, d1[:, 0] / norm], axis=1)
    np.testing.assert_array_equal(_normals_from_d1(d1), nrm)
    w = rng.normal(0.0, 1.0, (n, n + 2))
    dx, dy = rng.normal(0.0, 1.0, n), rng.normal(0.0, 1.0, n)
    e = w[:, :n] * (np.outer(dx, nrm[:, 1]) - np.outer(dy, nrm[:, 0]))
    np.testing.assert_array_equal(_sensitivity(w, dx, dy, nrm, n), e)
    # speed profile: the lateral limit and the times of a profile
    prm = SpeedParams()
    kappa = rng.normal(0.0, 0.3, n)
    kappa[3] = 0.0
    mu = np.full(n, prm.mu)
    with np.errstate(divide="ignore"):
        v_lat = np.minimum(np.sqrt(mu * prm.ay_max / np.abs(kappa)), prm.v_max)
    np.testing.assert_array_equal(_lateral(kappa, mu, prm.ay_max, prm.v_max), v_lat)
    np.testing.assert_array_equal(lateral_limit(kappa.reshape(4, 10), prm), v_lat.reshape(4, 10))
    v = rng.uniform(1.0, 8.0, n)
    v_next = np.roll(v, -1) if closed else v[1:]
    v_now = v if closed else v[:-1]
    a_el = (v_next**2 - v_now**2) / (2.0 * chords)
    dt = 2.0 * chords / (v_now + v_next)
    a_x, dt_k, t = _times(v, chords, closed)
    np.testing.assert_array_equal(a_x, a_el if closed else np.concatenate([a_el, [0.0]]))
    np.testing.assert_array_equal(dt_k, dt)
    np.testing.assert_array_equal(t, np.concatenate([[0.0], np.cumsum(dt)])[:n])
