"""The MPCC: model linearisation, errors, reference, QP assembly, solver and both planners."""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from types import SimpleNamespace

import numpy as np
import osqp
import pytest

from lmrace.core.config import RunConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.localmap_fusion import odometry_motion
from lmrace.core.maps import find_track, load_circuit
from lmrace.core.mpcc import Mpcc, MpccParams, Reference
from lmrace.core.mpcc import model as mdl
from lmrace.core.mpcc.qp import MpccQp
from lmrace.core.mpcc.reference import with_envelope
from lmrace.core.mpcc.solver import OsqpWorkspace, QpResult, solve_qp
from lmrace.core.planners.base import MapObservation, ScanObservation, build_planner
from lmrace.core.planners.registry import planner_spec
from lmrace.core.report.mpcc import plot_mpcc_plan
from lmrace.core.report.paper import paper_lap_time
from lmrace.core.track import Track

RNG = np.random.default_rng(7)


def straight_reference(length: float = 60.0, half_width: float = 1.0) -> Reference:
    pts = np.column_stack([np.linspace(-2.0, length, 200), np.zeros(200)])
    return Reference.from_path(pts, np.full((200, 2), half_width), 2.0, 10.0)


def circle_track(radius: float = 5.0, n: int = 120) -> Track:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    pts = radius * np.column_stack([np.cos(a), np.sin(a)])
    return Track(pts, np.full((n, 2), 1.0), name="circle")


def random_point(n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.column_stack(
        [RNG.normal(0, 3, (n, 2)), RNG.uniform(-np.pi, np.pi, n), RNG.uniform(0, 9, n)]
    )
    u = np.column_stack(
        [RNG.uniform(-0.35, 0.35, n), RNG.uniform(0.5, 8.0, n), RNG.uniform(0, 9, n)]
    )
    return x, u


# --------------------------------------------------------------------------- model


def test_the_linearised_model_matches_the_nonlinear_step_to_first_order():
    x, u = random_point(50)
    dx, du = RNG.normal(size=x.shape), RNG.normal(size=u.shape) * [0.05, 1.0, 1.0]
    a, b = mdl.jacobians(x, u, 0.04, 0.33)
    errors = []
    for eps in (1e-3, 5e-4):
        exact = mdl.euler_step(x + eps * dx, u + eps * du, 0.04, 0.33)
        lin = mdl.euler_step(x, u, 0.04, 0.33) + eps * (
            np.einsum("nij,nj->ni", a, dx) + np.einsum("nij,nj->ni", b, du)
        )
        errors.append(np.abs(exact - lin).max())
    assert errors[0] < 1e-5  # second order in eps
    assert 3.0 < errors[0] / errors[1] < 5.0  # halving eps quarters the error


def test_contour_and_lag_errors_have_the_right_sign_in_every_quadrant():
    for phi in (0.4, 2.0, -2.6, -1.1):  # one tangent angle per quadrant
        tangent = np.array([math.cos(phi), math.sin(phi)])
        left = np.array([-tangent[1], tangent[0]])
        ref = np.array([[1.0, -2.0]])
        e_c, e_l = mdl.contouring_errors(ref + 0.3 * left, ref, np.array([phi]))
        assert e_c[0] == pytest.approx(-0.3) and e_l[0] == pytest.approx(0.0, abs=1e-12)
        e_c, e_l = mdl.contouring_errors(ref - 0.2 * tangent, ref, np.array([phi]))
        assert e_l[0] == pytest.approx(0.2) and e_c[0] == pytest.approx(0.0, abs=1e-12)


def test_error_gradients_match_finite_differences_on_a_curve():
    radius = 5.0  # a left-hand circle c(s) = R (cos s/R, sin s/R), Φ = s/R + π/2, κ = 1/R

    def reference(s):
        return radius * np.column_stack(
            [np.cos(s / radius), np.sin(s / radius)]
        ), s / radius + np.pi / 2

    s = np.array([3.0, 10.0, 25.0])
    point, phi = reference(s)
    pos = point + np.array([[0.3, -0.2], [-0.4, 0.1], [0.2, 0.5]])
    e_c, e_l = mdl.contouring_errors(pos, point, phi)
    g_c, g_l = mdl.error_gradients(phi, np.full(3, 1.0 / radius), e_c, e_l)
    h = 1e-5
    for axis, delta in ((0, [h, 0.0]), (1, [0.0, h])):
        up = mdl.contouring_errors(pos + delta, point, phi)
        dn = mdl.contouring_errors(pos - delta, point, phi)
        assert np.allclose((up[0] - dn[0]) / (2 * h), g_c[:, axis], atol=1e-6)
        assert np.allclose((up[1] - dn[1]) / (2 * h), g_l[:, axis], atol=1e-6)
    up = mdl.contouring_errors(pos, *reference(s + h))
    dn = mdl.contouring_errors(pos, *reference(s - h))
    assert np.allclose((up[0] - dn[0]) / (2 * h), g_c[:, 2], atol=1e-6)
    assert np.allclose((up[1] - dn[1]) / (2 * h), g_l[:, 2], atol=1e-6)


def test_the_speed_command_brings_a_first_order_loop_to_the_target_in_one_period():
    for v, target, k in ((2.0, 2.34, 4.755), (6.0, 5.73, 19.02)):
        cmd = mdl.speed_command(v, target, 0.04, 4.755, 19.02)
        reached = cmd + (v - cmd) * math.exp(-k * 0.04)
        assert reached == pytest.approx(target)
    assert mdl.speed_command(3.0, 4.0, 0.04, 0.0, 0.0) == 4.0  # no inversion


def test_odometry_moves_the_previous_plan_into_the_new_frame():
    states = np.array([[1.0, 0.0, 0.0, 5.0], [2.0, 0.5, 0.3, 6.0]])
    motion = odometry_motion(speed=5.0, yaw_rate=0.0, period=0.04)
    moved = mdl.into_new_frame(states, motion)
    assert np.allclose(moved[:, 0], states[:, 0] - 0.2) and np.allclose(moved[:, 1:], states[:, 1:])
    turned = mdl.into_new_frame(states, (0.0, 0.0, math.pi / 2))
    assert np.allclose(turned[0, :3], [0.0, -1.0, -math.pi / 2])


# --------------------------------------------------------------------------- reference


def test_a_closed_reference_is_continuous_across_the_start_line():
    track = circle_track()
    ref = Reference.from_track(track)
    s = np.array([track.length - 0.01, track.length + 0.01])
    smp = ref.sample(s)
    assert np.linalg.norm(smp.point[1] - smp.point[0]) == pytest.approx(0.02, abs=1e-3)
    assert smp.phi[1] - smp.phi[0] == pytest.approx(0.02 / 5.0, abs=1e-3)  # no 2 pi jump
    near_end = ref.project(track.at(0.3), s_guess=track.length - 0.2)
    assert near_end == pytest.approx(track.length + 0.3, abs=1e-3)  # unwrapped next to the guess
    many = ref.project_many(track.at(np.array([1.0, 7.0])), np.array([1.2, 6.5]), 2.0)
    assert np.allclose(many, [1.0, 7.0], atol=1e-3)


def test_the_speed_envelope_respects_the_lateral_limit_and_the_end_speed():
    params = MpccParams(mu=0.6)
    ref = with_envelope(Reference.from_track(circle_track(3.0)), params.envelope_limits(), 0.0)
    assert np.allclose(ref.envelope, math.sqrt(0.6 * 9.81 * 3.0), rtol=1e-3)
    line = with_envelope(straight_reference(20.0), params.envelope_limits(), 1.0, v_end=2.0)
    assert line.envelope_at(np.array([line.s_end + 1.0]))[0] == pytest.approx(2.0)
    assert line.envelope_at(np.array([0.0]))[0] == pytest.approx(8.0)  # far from the end


# --------------------------------------------------------------------------- QP assembly


def qp_inputs(n: int):
    """A linearisation point of horizon ``n`` on a curved reference, and the QP's data."""
    prm = MpccParams(horizon=n)
    ref = Reference.from_track(circle_track())
    mpcc = Mpcc(prm)
    x_init = np.array([5.2, 0.1, math.pi / 2 + 0.05, 0.0])
    states, inputs = mpcc._prepare(mpcc.cold_guess(ref, x_init, 4.0), ref, x_init)
    states[1:, :2] += RNG.normal(0, 0.05, (n, 2))
    inputs[:, 0] += RNG.normal(0, 0.02, n)
    smp = ref.sample(states[1:, 3])
    slab = ref.sample(ref.project_many(states[1:, :2], states[1:, 3], 2.0))
    cap = np.full(n, 7.0)
    args = (states, inputs, smp, slab, x_init, 0.01, 4.0, cap, (-np.inf, np.inf))
    return prm, MpccQp(prm), args


def loop_reference(prm: MpccParams, args) -> dict[str, np.ndarray]:
    """The QP of :mod:`lmrace.core.mpcc.qp`, written stage by stage from its docstring."""
    states, inputs, smp, slab, x_init, steer_prev, speed_prev, cap, s_range = args
    n, dt, wb = prm.horizon, prm.dt, prm.wheelbase
    nx = 4 * (n + 1)
    ix = lambda k, j: 4 * k + j  # noqa: E731
    iu = lambda k, j: nx + 3 * k + j  # noqa: E731
    isig = lambda k: nx + 3 * n + k - 1  # noqa: E731 (stage k = 1..n)
    iphi = lambda k: nx + 4 * n + k  # noqa: E731
    iwv = lambda k: nx + 5 * n + k  # noqa: E731
    iwd = lambda k: nx + 6 * n + k  # noqa: E731
    nv = nx + 7 * n
    P, q = np.zeros((nv, nv)), np.zeros(nv)
    rows = []  # (coefficients {var: value}, l, u), appended block by block as in Layout
    for j in range(4):
        rows.append(("init", {ix(0, j): 1.0}, x_init[j] - states[0, j], x_init[j] - states[0, j]))
    for k in range(n):
        xb, ub = states[k], inputs[k]
        c, s = math.cos(xb[2]), math.sin(xb[2])
        delta, v = ub[0], ub[1]
        nxt = xb + dt * np.array([v * c, v * s, v * math.tan(delta) / wb, ub[2]])
        defect = nxt - states[k + 1]
        rows.append(
            (
                "dyn",
                {ix(k + 1, 0): 1, ix(k, 0): -1, ix(k, 2): dt * v * s, iu(k, 1): -dt * c},
                defect[0],
                defect[0],
            )
        )
        rows.append(
            (
                "dyn",
                {ix(k + 1, 1): 1, ix(k, 1): -1, ix(k, 2): -dt * v * c, iu(k, 1): -dt * s},
                defect[1],
                defect[1],
            )
        )
        rows.append(
            (
                "dyn",
                {
                    ix(k + 1, 2): 1,
                    ix(k, 2): -1,
                    iu(k, 0): -dt * v / (wb * math.cos(delta) ** 2),
                    iu(k, 1): -dt * math.tan(delta) / wb,
                },
                defect[2],
                defect[2],
            )
        )
        rows.append(("dyn", {ix(k + 1, 3): 1, ix(k, 3): -1, iu(k, 2): -dt}, defect[3], defect[3]))
    track_hi, track_lo, fric_hi, fric_lo = [], [], [], []
    for k in range(1, n + 1):
        nrm = np.array([-math.sin(slab.phi[k - 1]), math.cos(slab.phi[k - 1])])
        off = nrm @ (states[k, :2] - slab.point[k - 1])
        wr, wl = np.maximum(slab.widths[k - 1] - prm.margin, 0.0)
        track_hi.append(("t", {ix(k, 0): nrm[0], ix(k, 1): nrm[1], isig(k): -1}, -np.inf, wl - off))
        track_lo.append(("t", {ix(k, 0): nrm[0], ix(k, 1): nrm[1], isig(k): 1}, -wr - off, np.inf))
        # cost of the errors, Gauss-Newton at c(s̄_k)
        phi, kap = smp.phi[k - 1], smp.kappa[k - 1]
        d = states[k, :2] - smp.point[k - 1]
        ec = math.sin(phi) * d[0] - math.cos(phi) * d[1]
        el = -math.cos(phi) * d[0] - math.sin(phi) * d[1]
        for w, e, g in (
            (prm.weight_contour, ec, [math.sin(phi), -math.cos(phi), -kap * el]),
            (prm.weight_lag, el, [-math.cos(phi), -math.sin(phi), 1 + kap * ec]),
        ):
            idx = [ix(k, 0), ix(k, 1), ix(k, 3)]
            for a in range(3):
                q[idx[a]] += 2 * w * e * g[a]
                for b in range(3):
                    P[idx[a], idx[b]] += 2 * w * g[a] * g[b]
    q[ix(n, 3)] -= prm.weight_progress
    for k in range(n):
        delta, v = inputs[k, 0], inputs[k, 1]
        ay = v * v * math.tan(delta) / wb
        dav, dad = 2 * v * math.tan(delta) / wb, v * v / (wb * math.cos(delta) ** 2)
        g = prm.mu * 9.81
        fric_hi.append(("f", {iu(k, 1): dav, iu(k, 0): dad, iphi(k): -1}, -np.inf, g - ay))
        fric_lo.append(("f", {iu(k, 1): dav, iu(k, 0): dad, iphi(k): 1}, -g - ay, np.inf))
    rows += track_hi + track_lo + fric_hi + fric_lo
    for var, prev, wfun in ((1, speed_prev, iwv), (0, steer_prev, iwd)):
        for k in range(n):
            before = inputs[k - 1, var] if k else prev
            coef = {wfun(k): 1.0, iu(k, var): -1.0}
            if k:
                coef[iu(k - 1, var)] = 1.0
            rows.append(("r", coef, inputs[k, var] - before, inputs[k, var] - before))
    for k in range(n):
        t = dt * (k + 1)
        lo = [
            max(-prm.max_steer, steer_prev - prm.max_steer_rate * t),
            max(prm.min_speed, speed_prev - prm.decel * t),
            0.0,
        ]
        hi = [
            min(prm.max_steer, steer_prev + prm.max_steer_rate * t),
            min(cap[k], speed_prev + prm.accel * t),
            prm.max_progress_rate,
        ]
        for j in range(3):
            rows.append(
                ("b", {iu(k, j): 1.0}, lo[j] - inputs[k, j], max(hi[j], lo[j]) - inputs[k, j])
            )
    rows += [("b", {isig(k): 1.0}, 0.0, np.inf) for k in range(1, n + 1)]
    rows += [("b", {iphi(k): 1.0}, 0.0, np.inf) for k in range(n)]
    rows += [("b", {iwv(k): 1.0}, -prm.decel * dt, prm.accel * dt) for k in range(n)]
    rows += [
        ("b", {iwd(k): 1.0}, -prm.max_steer_rate * dt, prm.max_steer_rate * dt) for k in range(n)
    ]
    for k in range(1, n + 1):
        sb = states[k, 3]
        rows.append(
            (
                "s",
                {ix(k, 3): 1.0},
                max(-prm.trust_progress, s_range[0] - sb),
                min(prm.trust_progress, s_range[1] - sb),
            )
        )
    for k in range(n):
        P[iu(k, 0), iu(k, 0)] += 2 * prm.weight_steer
        P[iu(k, 1), iu(k, 1)] += 2 * prm.weight_speed
        P[iu(k, 2), iu(k, 2)] += 2 * prm.weight_progress_rate
        steer_ref = np.clip(math.atan(wb * smp.kappa[k]), -prm.max_steer, prm.max_steer)
        q[iu(k, 0)] += 2 * prm.weight_steer * (inputs[k, 0] - steer_ref)
        q[iu(k, 1)] += 2 * prm.weight_speed * inputs[k, 1]
        q[iu(k, 2)] += 2 * prm.weight_progress_rate * inputs[k, 2]
        P[iwv(k), iwv(k)] += 2 * prm.weight_speed_rate
        P[iwd(k), iwd(k)] += 2 * prm.weight_steer_rate
        P[iphi(k), iphi(k)] += 2 * prm.friction_slack_quadratic
        q[iphi(k)] += prm.friction_slack_linear
    for k in range(1, n + 1):
        P[isig(k), isig(k)] += 2 * prm.slack_quadratic
        q[isig(k)] += prm.slack_linear
    P += prm.regularisation * np.eye(nv)
    A = np.zeros((len(rows), nv))
    for i, (_, coef, _, _) in enumerate(rows):
        for j, value in coef.items():
            A[i, j] += value
    lo = np.array([r[2] for r in rows])
    hi = np.array([r[3] for r in rows])
    return {"P": np.triu(P), "q": q, "A": A, "l": lo, "u": hi}


def test_the_qp_assembly_equals_a_stage_by_stage_reference():
    prm, qp, args = qp_inputs(12)
    data = qp.assemble(*args)
    p_mat, a_mat = qp.matrices(data)
    ref = loop_reference(prm, args)
    assert np.allclose(p_mat.toarray(), ref["P"], atol=1e-9)
    assert np.allclose(a_mat.toarray(), ref["A"], atol=1e-12)
    assert np.allclose(data.q, ref["q"], atol=1e-9)
    assert np.array_equal(np.isinf(data.l), np.isinf(ref["l"]))
    finite = np.isfinite(ref["l"])
    assert np.allclose(data.l[finite], ref["l"][finite], atol=1e-12)
    finite = np.isfinite(ref["u"])
    assert np.allclose(data.u[finite], ref["u"][finite], atol=1e-12)


def python_calls(fn) -> int:
    calls = 0

    def count(frame, event, arg):
        nonlocal calls
        if event in ("call", "c_call"):
            calls += 1

    sys.setprofile(count)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return calls


def test_the_qp_assembly_costs_the_same_python_calls_for_any_horizon():
    counts = []
    for n in (10, 40):
        _, qp, args = qp_inputs(n)
        qp.assemble(*args)  # warm caches
        counts.append(python_calls(lambda qp=qp, args=args: qp.assemble(*args)))
    assert counts[0] == counts[1]


def test_the_sparsity_never_changes_between_steps():
    _, qp, args = qp_inputs(15)
    first = qp.matrices(qp.assemble(*args))
    states, inputs = args[0].copy(), args[1].copy()
    inputs[:, 0] = 0.0  # tan(δ̄) = 0: a structural entry becomes zero but stays stored
    second = qp.matrices(qp.assemble(states, inputs, *args[2:]))
    for a, b in zip(first, second, strict=True):
        assert a.nnz == b.nnz and np.array_equal(a.indices, b.indices)


# --------------------------------------------------------------------------- solver


def test_on_a_straight_corridor_the_plan_runs_at_the_speed_limit_on_the_centre_line():
    ref = straight_reference(200.0)
    prm = MpccParams()
    mpcc = Mpcc(prm)
    pose, v, steer, guess = np.array([0.0, 0.2, 0.0]), 0.0, 0.0, None  # 0.2 m off, at rest
    for _ in range(100):  # 4 s, the kinematic bicycle driving itself
        x = np.append(pose, ref.project(pose[:2]))
        sol = mpcc.solve(ref, x, steer, v, guess)
        assert sol.ok
        steer, v = sol.inputs[0, 0], sol.inputs[0, 1]
        pose = mdl.euler_step(x, sol.inputs[0], prm.dt, prm.wheelbase)[:3]
        guess = mpcc.shifted()
    assert np.all(sol.inputs[:, 1] > 7.99)
    assert np.all(np.abs(sol.states[:, 1]) < 0.01) and np.all(np.abs(sol.states[:, 2]) < 0.01)


def test_the_steering_compensation_undoes_a_steady_understeer():
    spec = planner_spec("local-mpcc")
    driver = build_planner(spec, resolve_config(spec))
    driver.reset()
    planned, speed, ratio = 0.05, 5.0, 0.8  # the car turns at 80 % of the kinematic rate
    command = 0.0
    for _ in range(40):
        yaw_rate = ratio * speed * math.tan(command) / driver.config.wheelbase
        obs = ScanObservation(np.zeros(1080), speed=speed, yaw_rate=yaw_rate, steer_cmd=command)
        command = driver.command(planned, speed, obs).steer
    kinematic = math.atan(ratio * math.tan(command))  # what the car's yaw rate amounts to
    assert kinematic == pytest.approx(planned, abs=1e-4)
    accelerating = driver.command(0.0, 4.2, ScanObservation(np.zeros(1080), speed=4.0))
    assert accelerating.speed > 4.2  # the speed loop's lag is inverted


def test_keyboard_interrupt_is_raised_not_counted_as_a_failure():
    _, qp, args = qp_inputs(10)
    work = OsqpWorkspace(qp)
    data = qp.assemble(*args)
    solve_qp(work, data, None)  # sets the instance up

    class Interrupted:
        def update(self, **kwargs):
            pass

        def warm_start(self, **kwargs):
            pass

        def solve(self, raise_error=False):
            info = SimpleNamespace(
                status_val=osqp.SolverStatus.OSQP_SIGINT, status="interrupted", iter=1
            )
            return SimpleNamespace(
                info=info, x=np.zeros(qp.layout.n_var), y=np.zeros(qp.layout.n_con)
            )

    work._solver = Interrupted()
    with pytest.raises(KeyboardInterrupt):
        solve_qp(work, data, None)


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix", reason="POSIX signals")
def test_ctrl_c_during_a_real_solve_stops_it_promptly():
    prm = MpccParams(horizon=300, eps_abs=1e-15, eps_rel=1e-15, max_iter=20000,
                     check_termination=1000, cold_sqp_iterations=1)  # fmt: skip
    ref = straight_reference(300.0)
    mpcc = Mpcc(prm)
    x = np.array([0.0, 0.0, 0.0, ref.project(np.zeros(2))])
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    start = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        mpcc.solve(ref, x, 0.0, 3.0)
    assert time.perf_counter() - start < 2.0  # the whole solve takes seconds


def test_a_failed_solve_falls_back_and_is_counted(monkeypatch):
    spec = planner_spec("local-mpcc")
    planner = build_planner(spec, resolve_config(spec))
    planner.reset()
    corridor = straight_corridor_scan()
    for _ in range(5):
        planner.plan(ScanObservation(corridor, speed=3.0))
    assert planner.stats()["qp_failures"] == 0
    import lmrace.core.mpcc.solver as solver_module

    n_var = planner.mpcc.qp.layout.n_var
    failed = QpResult(np.zeros(n_var), np.zeros(0), "maximum iterations reached", False, False, 9)
    monkeypatch.setattr(solver_module, "solve_qp", lambda work, data, y: failed)
    for _ in range(25):
        action = planner.plan(ScanObservation(corridor, speed=3.0))
        assert abs(action.steer) <= 0.4 and 0.0 <= action.speed
    stats = planner.stats()
    assert stats["qp_failures"] == 25
    assert stats["fallback_previous"] == planner.config.horizon - 1
    assert stats["fallback_slow"] == 25 - stats["fallback_previous"]
    assert stats["fallbacks"] == 25


def straight_corridor_scan() -> np.ndarray:
    from lmrace.core.grid import OccupancyGrid
    from lmrace.core.lidar import ScanSimulator

    res, half_width, length = 0.05, 1.0, 40.0
    nrows, ncols = int(6 * half_width / res), int(length / res)
    occupied = np.ones((nrows, ncols), dtype=bool)
    y = (np.arange(nrows) + 0.5) * res - 3 * half_width
    occupied[np.abs(y) < half_width, 1:-1] = False
    grid = OccupancyGrid(occupied=occupied, resolution=res, origin=(0.0, -3 * half_width))
    return ScanSimulator(grid, RunConfig().lidar).scan(np.array([5.0, 0.0, 0.0]))


def test_the_local_planner_drives_straight_down_a_corridor():
    spec = planner_spec("local-mpcc")
    planner = build_planner(spec, resolve_config(spec))
    planner.reset()
    scan = straight_corridor_scan()
    for _ in range(10):
        action = planner.plan(ScanObservation(scan, speed=4.0))
    assert abs(action.steer) < 0.02 and action.speed > 4.0
    plan = planner.snapshot()
    assert plan.source == "mpcc" and np.all(np.abs(plan.path[:, 1]) < 0.1)


def test_the_global_planner_follows_a_circle_and_draws_its_plan(tmp_path):
    track = circle_track(6.0)
    spec = planner_spec("global-mpcc")
    cfg = resolve_config(spec, None, ["planner.smoothing_band=0"])
    planner = build_planner(spec, cfg, track=track, grid=None)
    planner.reset()
    pose = track.pose_at(0.0)
    for _ in range(5):
        action = planner.plan(MapObservation(scan=np.full(1080, 10.0), speed=5.0, pose=pose))
    assert action.steer > 0.0  # a left-hand circle
    plan = planner.snapshot()
    _, offsets = track.project(plan.states[:, :2])
    assert np.all(np.abs(offsets) < 0.6)
    assert plot_mpcc_plan(plan, tmp_path / "plan.png").stat().st_size > 10_000


# --------------------------------------------------------------------------- whole laps


@pytest.mark.slow
@pytest.mark.parametrize(("name", "mu"), [("global-mpcc", 0.7), ("local-mpcc", 0.6)])
def test_a_whole_lap_on_aut_beats_the_papers_mpcc(name, mu, real_maps_dir):
    circuit = load_circuit(find_track("aut", [real_maps_dir("aut")]))
    spec = planner_spec(name)
    cfg = resolve_config(spec, None, [f"planner.mu={mu}"])
    lap = run_race(circuit, spec, cfg, 1).laps[0]
    assert lap.status == "complete"
    assert lap.lap_time < paper_lap_time(name, mu, "aut")
    assert lap.stats["qp_failures"] <= 2
