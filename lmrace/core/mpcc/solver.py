r"""The MPCC solved by real-time iteration: one (or a few) OSQP QPs per control step.

Each step (:meth:`Mpcc.solve`):

1. **Linearisation point.** The previous solution shifted by one stage (the caller moves it
   into its current frame first, see :meth:`Mpcc.shifted`), or, on a cold start, a guess
   built from the reference: along the centre line from s_0 at the car's speed v_c (at
   least ``cold_speed``, reached from the measured speed at the acceleration limit),
   heading Φ(s̄_k), steering atan(L κ(s̄_k)). The guess is made consistent where the QP
   needs it: x̄_0 = x_init, ψ̄ unwrapped next to the car's heading, s̄_k = s_0 + dt Σ p̄
   inside the reference's range, inputs inside their bounds and speeds at least
   ``linearisation_speed``. The speeds are bounded by the reference's speed envelope at
   s̄_{k+1} (``speed_envelope``: every stage or the last one), and never below what the
   car can brake down to from its measured speed (the QP stays feasible).
2. **QP** (:class:`~lmrace.core.mpcc.qp.MpccQp`) assembled around it and solved by one
   OSQP instance set up once per horizon (``update(q, l, u, Px, Ax)``, warm-started with a
   zero step and the previous step's multipliers shifted one stage).
3. **Step** z̄ ← z̄ + δz; repeated ``sqp_iterations`` times (``cold_sqp_iterations``
   after a cold start).

Status: only OSQP's "solved" passes; "solved inaccurate" passes and is counted as such;
anything else is a failure the caller falls back from (:class:`MpccSolution.ok`).
OSQP installs its own SIGINT handler while it iterates, so Ctrl-C during a solve ends it
with the status "interrupted" instead of raising in Python (OSQP 1.x has no run-time
switch for it): :func:`solve_qp` re-raises it as :class:`KeyboardInterrupt`, never as a
solver failure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lmrace.core.mpcc.model import PROGRESS, PSI, SPEED, STEER, S
from lmrace.core.mpcc.params import MpccParams
from lmrace.core.mpcc.qp import MpccQp, QpData
from lmrace.core.mpcc.reference import Reference

TWO_PI = 2.0 * np.pi
"""A full turn (rad)."""
SLAB_SEARCH = 2.0
"""Half-length of the reference searched around s̄_k for the cross-section through the
predicted position p̄_k (m)."""


@dataclass(frozen=True)
class QpResult:
    """One OSQP solve: the step δz, the multipliers, the status and ADMM iterations."""

    x: np.ndarray
    y: np.ndarray
    status: str
    ok: bool
    inaccurate: bool
    iterations: int


def _osqp_settings(params: MpccParams) -> dict[str, object]:
    return {
        "verbose": False,
        "eps_abs": params.eps_abs,
        "eps_rel": params.eps_rel,
        "max_iter": params.max_iter,
        "check_termination": params.check_termination,
        "polishing": False,
        "warm_starting": True,
        "adaptive_rho": True,  # iteration-based (deterministic), unlike the time-based rule
    }


class OsqpWorkspace:
    """One OSQP instance with the fixed sparsity of an :class:`MpccQp`."""

    def __init__(self, qp: MpccQp) -> None:
        self.qp = qp
        self._solver = None

    def reset(self) -> None:
        """Forget the instance (the next solve sets it up afresh)."""
        self._solver = None


def solve_qp(work: OsqpWorkspace, data: QpData, y0: np.ndarray | None) -> QpResult:
    """Solve one QP (set up on first use, then updated in place), warm-started at δz = 0.

    Raises:
        KeyboardInterrupt: when OSQP reports that SIGINT interrupted the solve.
    """
    import osqp

    n_var = work.qp.layout.n_var
    try:
        if work._solver is None:
            p_mat, a_mat = work.qp.matrices(data)
            solver = osqp.OSQP()
            solver.setup(p_mat, data.q, a_mat, data.l, data.u, **_osqp_settings(work.qp.params))
            work._solver = solver
        else:
            work._solver.update(q=data.q, l=data.l, u=data.u, Px=data.p_data, Ax=data.a_data)
        y = np.zeros(work.qp.layout.n_con) if y0 is None else y0
        work._solver.warm_start(x=data.warm_x, y=y)
        res = work._solver.solve(raise_error=False)
    except (ValueError, osqp.OSQPException) as exc:  # bad data (NaN, l > u): a failure
        work.reset()
        return QpResult(np.zeros(n_var), np.zeros(0), f"setup error: {exc}", False, False, 0)
    info = res.info
    status_val = info.status_val
    if status_val == osqp.SolverStatus.OSQP_SIGINT:
        raise KeyboardInterrupt
    solved = status_val == osqp.SolverStatus.OSQP_SOLVED
    inaccurate = status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
    ok = (solved or inaccurate) and bool(np.all(np.isfinite(res.x)))
    return QpResult(
        x=np.asarray(res.x, dtype=float).copy() if ok else np.zeros(n_var),
        y=np.asarray(res.y, dtype=float).copy() if ok else np.zeros(0),
        status=str(info.status),
        ok=ok,
        inaccurate=inaccurate,
        iterations=int(info.iter),
    )


@dataclass(frozen=True)
class MpccSolution:
    """The plan of one step.

    Attributes:
        states: (N + 1, 4) predicted states [X, Y, ψ, s] (the caller's frame).
        inputs: (N, 3) planned inputs [δ, v, p]; inputs[0] is applied now.
        track_slack: (N,) track-constraint slack σ_k of stages 1..N (m).
        friction_slack: (N,) friction slack φ_k of stages 0..N-1 (m/s²).
        status: OSQP's status of the last QP (or the failure).
        ok: every QP of the step solved (possibly inaccurately).
        inaccurate: some QP of the step was "solved inaccurate".
        cold: the step started from a cold-start guess.
        qp_iterations: the ADMM iterations of each QP of the step (its length: the QPs).
    """

    states: np.ndarray
    inputs: np.ndarray
    track_slack: np.ndarray
    friction_slack: np.ndarray
    status: str
    ok: bool
    inaccurate: bool
    cold: bool
    qp_iterations: tuple[int, ...]


class Mpcc:
    """Real-time-iteration MPCC on one horizon (see the module docstring)."""

    def __init__(self, params: MpccParams) -> None:
        self.params = params
        self.qp = MpccQp(params)
        self.work = OsqpWorkspace(self.qp)
        self.reset()

    def reset(self) -> None:
        """Forget the previous solution, the multipliers and the OSQP instance."""
        self.solution: MpccSolution | None = None
        self._y: np.ndarray | None = None
        self.work.reset()

    # ------------------------------------------------------------------ guesses
    def shifted(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last solution moved one stage forward, (states (N + 1, 4), inputs (N, 3)),
        in the frame it was planned in; the last stage repeats its input and is
        extrapolated with the model. None without a (successful) solution."""
        sol = self.solution
        if sol is None or not sol.ok:
            return None
        inputs = np.vstack([sol.inputs[1:], sol.inputs[-1:]])
        last = sol.states[-1]
        u = inputs[-1]
        dt = self.params.dt
        nxt = last + dt * np.array(
            [
                u[SPEED] * np.cos(last[PSI]),
                u[SPEED] * np.sin(last[PSI]),
                u[SPEED] * np.tan(u[STEER]) / self.params.wheelbase,
                u[PROGRESS],
            ]
        )
        return np.vstack([sol.states[1:], nxt]), inputs

    def cold_guess(
        self, ref: Reference, x_init: np.ndarray, speed: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """A guess from the reference: along the centre line from s_0 at the car's speed."""
        prm = self.params
        n = prm.horizon
        ramp = max(float(speed), 0.0) + prm.accel * prm.dt * np.arange(1, n + 1)
        v = np.minimum(ramp, max(min(float(speed), prm.max_speed), prm.cold_speed))
        s = x_init[S] + prm.dt * np.concatenate([[0.0], np.cumsum(v)])
        smp = ref.sample(s)
        states = np.column_stack([smp.point, smp.phi, s])
        states[0, :2] = x_init[:2]
        steer = np.clip(np.arctan(prm.wheelbase * smp.kappa[:-1]), -prm.max_steer, prm.max_steer)
        return states, np.column_stack([steer, v, v])

    def _prepare(
        self, guess: tuple[np.ndarray, np.ndarray], ref: Reference, x_init: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The guess made consistent with x_init, the bounds and the reference's range."""
        prm = self.params
        states, inputs = guess[0].copy(), guess[1].copy()
        states[:, PSI] -= TWO_PI * np.round((states[0, PSI] - x_init[PSI]) / TWO_PI)
        states[0] = x_init
        inputs[:, STEER] = np.clip(inputs[:, STEER], -prm.max_steer, prm.max_steer)
        floor = min(max(prm.linearisation_speed, prm.min_speed), prm.max_speed)
        inputs[:, SPEED] = np.clip(inputs[:, SPEED], floor, prm.max_speed)
        inputs[:, PROGRESS] = np.clip(inputs[:, PROGRESS], 0.0, prm.max_progress_rate)
        s = x_init[S] + prm.dt * np.concatenate([[0.0], np.cumsum(inputs[:, PROGRESS])])
        s = np.minimum(s, max(ref.s_max, x_init[S]))
        states[:, S] = s
        inputs[:, PROGRESS] = np.diff(s) / prm.dt
        return states, inputs

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        ref: Reference,
        x_init: np.ndarray,
        steer_prev: float,
        speed_prev: float,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        speed_cap: np.ndarray | None = None,
    ) -> MpccSolution:
        """Plan from ``x_init`` (4,) on ``ref``.

        Args:
            ref: the reference, in the frame of ``x_init``.
            x_init: the measured state [X, Y, ψ, s].
            steer_prev: δ_{-1} of the steering-rate limit, the last planned steering (rad).
            speed_prev: the measured speed (m/s).
            guess: linearisation point (states, inputs), e.g. :meth:`shifted` moved into
                this frame; None for a cold start from the reference.
            speed_cap: (N,) speed bound per stage (default: ``max_speed``).

        Returns:
            The solution; on failure (``ok`` False) the previous solution is kept for
            :meth:`shifted` and the next call should start cold.
        """
        prm = self.params
        n = prm.horizon
        cold = guess is None
        states, inputs = self._prepare(
            self.cold_guess(ref, x_init, speed_prev) if cold else guess, ref, x_init
        )
        speed_prev = float(np.clip(speed_prev, prm.min_speed, prm.max_speed))
        steer_prev = float(np.clip(steer_prev, -prm.max_steer, prm.max_steer))
        cap = np.full(n, prm.max_speed) if speed_cap is None else np.array(speed_cap, float)
        if prm.speed_envelope == "all":
            cap = np.minimum(cap, ref.envelope_at(states[1:, S]))
        elif prm.speed_envelope == "terminal":
            cap[-1] = min(cap[-1], float(ref.envelope_at(states[-1:, S])[0]))
        # a bound the car cannot brake down to in time would make the QP infeasible
        reachable = speed_prev - prm.decel * prm.dt * np.arange(1, n + 1)
        cap = np.clip(np.maximum(cap, reachable), prm.min_speed, prm.max_speed)
        s_range = (ref.s_min, max(ref.s_max, float(x_init[S])))
        y = None if cold or self._y is None else self.qp.shift_duals(self._y)
        lay = self.qp.layout
        iterations: list[int] = []
        inaccurate = False
        n_qp = prm.cold_sqp_iterations if cold else prm.sqp_iterations
        res = None
        for it in range(n_qp):
            smp = ref.sample(states[1:, S])
            across = ref.project_many(states[1:, :2], states[1:, S], SLAB_SEARCH)
            data = self.qp.assemble(
                states, inputs, smp, ref.sample(across), x_init, steer_prev, speed_prev,
                cap, s_range,
            )  # fmt: skip
            res = solve_qp(self.work, data, y)
            iterations.append(res.iterations)
            if not res.ok:
                self._y = None
                return MpccSolution(
                    states, inputs, np.zeros(n), np.zeros(n), res.status, False,
                    inaccurate, cold, tuple(iterations),
                )  # fmt: skip
            inaccurate |= res.inaccurate
            states = states + res.x[lay.x]
            inputs = inputs + res.x[lay.u]
            y = res.y
            if it + 1 < n_qp:  # the next linearisation point keeps the speed floor
                states, inputs = self._prepare((states, inputs), ref, x_init)
        assert res is not None
        self._y = res.y
        sol = MpccSolution(
            states=states,
            inputs=inputs,
            track_slack=np.maximum(res.x[lay.sigma], 0.0),
            friction_slack=np.maximum(res.x[lay.phi], 0.0),
            status=res.status,
            ok=True,
            inaccurate=inaccurate,
            cold=cold,
            qp_iterations=tuple(iterations),
        )
        self.solution = sol
        return sol


__all__ = ["Mpcc", "MpccSolution", "OsqpWorkspace", "QpResult", "solve_qp"]
