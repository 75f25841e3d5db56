r"""The MPCC's quadratic program: fixed sparsity, numbers assembled in a few numpy calls.

One QP is the Gauss-Newton SQP step around a linearisation point z̄ = (x̄_0..x̄_N,
ū_0..ū_{N-1}), in the deviation δz = z - z̄ (so OSQP's tolerances act on the step, not
on world coordinates). Variables, in this order::

    δx_k (k = 0..N, 4 each) | δu_k (k = 0..N-1, 3 each) | σ_k track slack (k = 1..N) |
    φ_k friction slack (k = 0..N-1) | w_k = (v_k - v_{k-1}, δ_k - δ_{k-1}) the input
    increments (k = 0..N-1, 2 each)                                     (11N + 4 in all)

Cost, ½ δzᵀ P δz + qᵀ δz, the second-order model of                        (cost)

    Σ_{k=1..N} [q_c e_c(x_k)² + q_l e_l(x_k)²] - q_p s_N
    + Σ_{k=0..N-1} [q_δ (δ_k - δ_ref,k)² + q_v v_k² + q_pr p_k² + q_Δv w_v,k² + q_Δδ w_δ,k²]
    + Σ_k [ρ₁ σ_k + ρ₂ σ_k²] + Σ_k [ρ_f1 φ_k + ρ_f2 φ_k²] + ½ ε ‖δz‖²

with the errors linearised (Gauss-Newton) at the reference point c(s̄_k):
e ≈ ē + ∇ē · (δX, δY, δs), ∇ from :func:`~lmrace.core.mpcc.model.error_gradients`;
δ_ref,k = atan(L κ(s̄_{k+1})) is the steering that follows the reference's own curvature
(clipped to ±δ_max); δ_{-1} is the last planned steering and v_{-1} the measured speed.

Constraints, l ≤ A δz ≤ u, in row blocks (each stage-major)::

    init      δx_0 = x_init - x̄_0                                                   4
    dynamics  δx_{k+1} - A_k δx_k - B_k δu_k = x̄_k + dt f(x̄_k, ū_k) - x̄_{k+1}        4N
    track     n_k·δp_k ∓ σ_k ≶ ±(w_{l/r,k} - m) - n_k·(p̄_k - c_k),  k = 1..N         2N
              (c_k, n_k, w_k: the reference at the projection of p̄_k, the track's own
              cross-section where the stage is predicted to be)
    friction  -μg ≤ ā_y,k + ∂a_y/∂v δv_k + ∂a_y/∂δ δδ_k ∓ φ_k ≤ μg (a_y linearised)      2N
    rates     w_k - (u_k - u_{k-1}) = 0 for v and δ                                   2N
    bounds    |δ_k| ≤ δ_max, v_k ∈ [v_min, v_cap,k], p_k ∈ [0, p_max], σ, φ ≥ 0,
              w_v,k ∈ [-a_dec dt, a_acc dt], |w_δ,k| ≤ δ̇_max dt                      7N
              (the input boxes tightened by what the increments imply from u_{-1}:
              v_k ∈ v_{-1} + [-a_dec, a_acc] dt (k + 1), likewise δ_k)
    trust     |s_k - s̄_k| ≤ Δs, and s_k inside the reference's range                   N

(The increments are variables of their own: the rate limits become equalities, which
OSQP weights by a 1000 times larger ρ, plus boxes, and their costs diagonal; OSQP took
slightly fewer iterations on this form than on difference inequalities. The tightened
input boxes matter more: accelerating from rest, with every increment at its bound, ADMM
otherwise needed thousands of iterations to carry the bound along the chain. The track
is a slab per stage, exact at the cross-section through the predicted position; s̄_k may
lag or lead that position, most where the reference bends sharply, and the slab at
c(s̄_k) would then be turned against the track.) The sparsity of P (upper triangle) and A
never changes, so OSQP is set up once and each step only its numbers change
(``update(q, l, u, Px, Ax)``).

Assembly (:meth:`MpccQp.assemble`): every block's numbers are whole-horizon arrays, and a
:class:`Pattern` maps the concatenated blocks onto the CSC data in one ``bincount``
(duplicate positions summed). No Python loop runs over the stages, so the number of
Python-level calls does not depend on N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from lmrace.core.mpcc.model import (
    NU,
    NX,
    PROGRESS,
    PSI,
    SPEED,
    STEER,
    S,
    X,
    Y,
    contouring_errors,
    error_gradients,
    lateral_acceleration,
    linearise,
)
from lmrace.core.mpcc.params import MpccParams
from lmrace.core.mpcc.reference import RefSample

INF = np.inf


Block = tuple[np.ndarray, np.ndarray, float | None]
"""One block of a :class:`Pattern`: rows, columns and its constant value, or None for a
block whose values change every step."""


class Pattern:
    """A fixed sparsity pattern built from blocks of (row, column) entries.

    Args:
        shape: (rows, columns) of the matrix.
        blocks: (rows, columns, value) of each block; constant blocks give their value,
            the others None and receive their values in :meth:`data`, in block order.
        upper: keep the upper triangle (entries below the diagonal are mirrored), as
            OSQP wants P.
    """

    def __init__(self, shape: tuple[int, int], blocks: list[Block], upper: bool) -> None:
        rows = np.concatenate([np.ravel(r) for r, _, _ in blocks]).astype(np.int64)
        cols = np.concatenate([np.ravel(c) for _, c, _ in blocks]).astype(np.int64)
        if upper:
            rows, cols = np.minimum(rows, cols), np.maximum(rows, cols)
        n_rows, n_cols = shape
        keys, self.inverse = np.unique(cols * n_rows + rows, return_inverse=True)
        self.indices = (keys % n_rows).astype(np.int64)
        self.indptr = np.searchsorted(keys // n_rows, np.arange(n_cols + 1)).astype(np.int64)
        self.shape = shape
        self.nnz = int(keys.size)
        bounds = np.cumsum([0] + [int(np.size(r)) for r, _, _ in blocks])
        self._flat = np.zeros(bounds[-1])
        self._slices = []
        for (_, _, value), start, stop in zip(blocks, bounds[:-1], bounds[1:], strict=True):
            if value is None:
                self._slices.append(slice(start, stop))
            else:
                self._flat[start:stop] = value

    def data(self, values: list[np.ndarray | float]) -> np.ndarray:
        """CSC data (nnz,) with the values of the changing blocks (in block order)."""
        flat = self._flat
        for where, value in zip(self._slices, values, strict=True):
            flat[where] = value
        return np.bincount(self.inverse, weights=flat, minlength=self.nnz)

    def matrix(self, data: np.ndarray) -> sp.csc_matrix:
        """The CSC matrix with these data (explicit zeros kept)."""
        return sp.csc_matrix((data, self.indices, self.indptr), shape=self.shape)


@dataclass(frozen=True)
class QpData:
    """The numbers of one QP: OSQP's q, l, u, the CSC data of P (upper) and A, and the
    primal warm start (a zero step, the increments of the linearisation point)."""

    q: np.ndarray
    l: np.ndarray
    u: np.ndarray
    p_data: np.ndarray
    a_data: np.ndarray
    warm_x: np.ndarray


class Layout:
    """Indices of the variables and the row blocks of the QP of horizon ``n``."""

    ROW_BLOCKS = ("init", "dynamics", "track_hi", "track_lo", "fric_hi", "fric_lo",
                  "rate_v", "rate_d", "bound_u", "bound_sigma", "bound_phi", "bound_w_v",
                  "bound_w_d", "trust")  # fmt: skip

    def __init__(self, n: int) -> None:
        self.n = n
        k = np.arange(n)
        self.x = NX * np.arange(n + 1)[:, None] + np.arange(NX)  # (n + 1, 4)
        base = NX * (n + 1)
        self.u = base + NU * k[:, None] + np.arange(NU)  # (n, 3)
        self.sigma = base + NU * n + k  # track slack of stage k + 1
        self.phi = base + (NU + 1) * n + k  # friction slack of stage k
        self.w_v = base + (NU + 2) * n + k  # speed increment v_k - v_{k-1}
        self.w_d = base + (NU + 3) * n + k  # steering increment δ_k - δ_{k-1}
        self.n_var = base + (NU + 4) * n
        sizes = {"init": NX, "dynamics": NX * n, "bound_u": NU * n}  # the others: n
        start, self.rows = 0, {}
        for name in self.ROW_BLOCKS:
            size = sizes.get(name, n)
            self.rows[name] = np.arange(start, start + size)
            start += size
        self.n_con = start
        self.dyn = self.rows["dynamics"].reshape(n, NX)


class MpccQp:
    """The MPCC's QP for a fixed horizon: its sparsity, and its numbers at a linearisation."""

    def __init__(self, params: MpccParams) -> None:
        self.params = params
        n = params.horizon
        lay = self.layout = Layout(n)
        xs, us, r = lay.x, lay.u, lay.rows
        dyn = lay.dyn
        k1 = np.arange(1, n)
        var = None
        a_blocks: list[Block] = [
            (r["init"], xs[0], 1.0),
            (dyn, xs[1:], 1.0),  # +I on x_{k+1}
            (dyn, xs[:-1], -1.0),  # -I on x_k
            (dyn[:, X], xs[:-1, PSI], var),
            (dyn[:, Y], xs[:-1, PSI], var),
            (dyn[:, X], us[:, SPEED], var),
            (dyn[:, Y], us[:, SPEED], var),
            (dyn[:, PSI], us[:, STEER], var),
            (dyn[:, PSI], us[:, SPEED], var),
            (dyn[:, S], us[:, PROGRESS], -params.dt),
            (r["track_hi"], xs[1:, X], var),
            (r["track_hi"], xs[1:, Y], var),
            (r["track_hi"], lay.sigma, -1.0),
            (r["track_lo"], xs[1:, X], var),
            (r["track_lo"], xs[1:, Y], var),
            (r["track_lo"], lay.sigma, 1.0),
            (r["fric_hi"], us[:, SPEED], var),
            (r["fric_hi"], us[:, STEER], var),
            (r["fric_hi"], lay.phi, -1.0),
            (r["fric_lo"], us[:, SPEED], var),
            (r["fric_lo"], us[:, STEER], var),
            (r["fric_lo"], lay.phi, 1.0),
            (r["rate_v"], lay.w_v, 1.0),
            (r["rate_v"], us[:, SPEED], -1.0),
            (r["rate_v"][1:], us[k1 - 1, SPEED], 1.0),
            (r["rate_d"], lay.w_d, 1.0),
            (r["rate_d"], us[:, STEER], -1.0),
            (r["rate_d"][1:], us[k1 - 1, STEER], 1.0),
            (r["bound_u"], us.ravel(), 1.0),
            (r["bound_sigma"], lay.sigma, 1.0),
            (r["bound_phi"], lay.phi, 1.0),
            (r["bound_w_v"], lay.w_v, 1.0),
            (r["bound_w_d"], lay.w_d, 1.0),
            (r["trust"], xs[1:, S], 1.0),
        ]
        self.a_pattern = Pattern((lay.n_con, lay.n_var), a_blocks, upper=False)
        err = (X, Y, S)
        pairs = [(i, j) for a, i in enumerate(err) for j in err[a:]]
        self._pairs = [(err.index(i), err.index(j)) for i, j in pairs]
        diag = np.arange(lay.n_var)
        p_blocks: list[Block] = [(xs[1:, i], xs[1:, j], var) for i, j in pairs]
        p_blocks += [
            (diag, diag, params.regularisation),
            (us[:, STEER], us[:, STEER], 2.0 * params.weight_steer),
            (us[:, SPEED], us[:, SPEED], 2.0 * params.weight_speed),
            (us[:, PROGRESS], us[:, PROGRESS], 2.0 * params.weight_progress_rate),
            (lay.sigma, lay.sigma, 2.0 * params.slack_quadratic),
            (lay.phi, lay.phi, 2.0 * params.friction_slack_quadratic),
            (lay.w_v, lay.w_v, 2.0 * params.weight_speed_rate),
            (lay.w_d, lay.w_d, 2.0 * params.weight_steer_rate),
        ]
        self.p_pattern = Pattern((lay.n_var, lay.n_var), p_blocks, upper=True)
        # Dual rows of stage k + 1 -> stage k (the last stage keeps its own): shifts a
        # solution's multipliers one stage forward for the next step's warm start.
        shift = np.arange(lay.n_con)
        for name, rows in r.items():
            if name != "init":  # every other block is stage-major, rows.size // n per stage
                block = rows.reshape(n, rows.size // n)
                shift[block[:-1].ravel()] = block[1:].ravel()
        self._stage_shift = shift

    def shift_duals(self, y: np.ndarray) -> np.ndarray:
        """The multipliers ``y`` (n_con,) of one step moved one stage forward."""
        return y[self._stage_shift]

    # ------------------------------------------------------------------ numbers
    def assemble(
        self,
        states: np.ndarray,
        inputs: np.ndarray,
        ref: RefSample,
        slab: RefSample,
        x_init: np.ndarray,
        steer_prev: float,
        speed_prev: float,
        speed_cap: np.ndarray,
        s_range: tuple[float, float],
    ) -> QpData:
        """The QP's numbers at the linearisation point (states, inputs).

        Args:
            states: (N + 1, 4) x̄_k.
            inputs: (N, 3) ū_k.
            ref: the reference at s̄_1..s̄_N (N entries), for the contouring errors.
            slab: the reference at the projections of p̄_1..p̄_N, for the track slabs.
            x_init: (4,) the measured state x_0.
            steer_prev: δ_{-1}, the last planned steering (rad).
            speed_prev: the measured speed v_{-1} (m/s).
            speed_cap: (N,) upper speed bound per stage (m/s).
            s_range: (lowest, highest) progress the reference covers (m).
        """
        prm, lay = self.params, self.layout
        n, dt = prm.horizon, prm.dt
        lin = linearise(states[:-1], inputs, dt, prm.wheelbase)
        pos = states[1:, :2]
        e_c, e_l = contouring_errors(pos, ref.point, ref.phi)
        g_c, g_l = error_gradients(ref.phi, ref.kappa, e_c, e_l)
        normal = slab.normal
        a_y, dav, dad = lateral_acceleration(inputs[:, SPEED], inputs[:, STEER], prm.wheelbase)
        one, zero = np.ones(n), np.zeros(n)

        a_data = self.a_pattern.data(
            [
                -lin["a_x_psi"], -lin["a_y_psi"], -lin["b_x_v"], -lin["b_y_v"],
                -lin["b_psi_steer"], -lin["b_psi_v"],
                normal[:, 0], normal[:, 1], normal[:, 0], normal[:, 1],
                dav, dad, dav, dad,
            ]
        )  # fmt: skip
        qc, ql = prm.weight_contour, prm.weight_lag
        p_data = self.p_pattern.data(
            [2.0 * (qc * g_c[:, i] * g_c[:, j] + ql * g_l[:, i] * g_l[:, j])
             for i, j in self._pairs]
        )  # fmt: skip
        q = np.zeros(lay.n_var)
        grad_err = 2.0 * (qc * e_c[:, None] * g_c + ql * e_l[:, None] * g_l)  # (N, 3)
        q[lay.x[1:, X]] = grad_err[:, 0]
        q[lay.x[1:, Y]] = grad_err[:, 1]
        q[lay.x[1:, S]] = grad_err[:, 2]
        q[lay.x[n, S]] -= prm.weight_progress
        steer, speed = inputs[:, STEER], inputs[:, SPEED]
        d_steer = np.diff(steer, prepend=steer_prev)
        d_speed = np.diff(speed, prepend=speed_prev)
        steer_ref = np.clip(np.arctan(prm.wheelbase * ref.kappa), -prm.max_steer, prm.max_steer)
        q[lay.u[:, STEER]] = 2.0 * prm.weight_steer * (steer - steer_ref)
        q[lay.u[:, SPEED]] = 2.0 * prm.weight_speed * speed
        q[lay.u[:, PROGRESS]] = 2.0 * prm.weight_progress_rate * inputs[:, PROGRESS]
        q[lay.sigma] = prm.slack_linear
        q[lay.phi] = prm.friction_slack_linear

        lo = np.empty(lay.n_con)
        hi = np.empty(lay.n_con)
        r = lay.rows
        lo[r["init"]] = hi[r["init"]] = x_init - states[0]
        lo[lay.dyn] = hi[lay.dyn] = lin["next"] - states[1:]
        offset = np.einsum("ij,ij->i", normal, pos - slab.point)
        usable = np.maximum(slab.widths - prm.margin, 0.0)
        lo[r["track_hi"]], hi[r["track_hi"]] = -INF, usable[:, 1] - offset
        lo[r["track_lo"]], hi[r["track_lo"]] = -usable[:, 0] - offset, INF
        grip = prm.max_lateral_accel
        lo[r["fric_hi"]], hi[r["fric_hi"]] = -INF, grip - a_y
        lo[r["fric_lo"]], hi[r["fric_lo"]] = -grip - a_y, INF
        lo[r["rate_v"]] = hi[r["rate_v"]] = d_speed
        lo[r["rate_d"]] = hi[r["rate_d"]] = d_steer
        lo[r["bound_w_v"]], hi[r["bound_w_v"]] = -prm.decel * dt, prm.accel * dt
        step_d = prm.max_steer_rate * dt
        lo[r["bound_w_d"]], hi[r["bound_w_d"]] = -step_d, step_d
        # boxes tightened by what the rate limits imply from u_{-1} (same feasible set;
        # ADMM then meets the acceleration limit of every stage as a bound, not only at
        # the end of a chain of active increments)
        steps = dt * np.arange(1, n + 1)
        v_lo = np.maximum(prm.min_speed, speed_prev - prm.decel * steps)
        v_hi = np.minimum(speed_cap, speed_prev + prm.accel * steps)
        d_lo = np.maximum(-prm.max_steer, steer_prev - prm.max_steer_rate * steps)
        d_hi = np.minimum(prm.max_steer, steer_prev + prm.max_steer_rate * steps)
        u_lo = np.stack([d_lo, v_lo, zero], axis=1)
        u_hi = np.stack([d_hi, np.maximum(v_hi, v_lo), prm.max_progress_rate * one], axis=1)
        lo[r["bound_u"]] = (u_lo - inputs).ravel()
        hi[r["bound_u"]] = (u_hi - inputs).ravel()
        lo[r["bound_sigma"]], hi[r["bound_sigma"]] = 0.0, INF
        lo[r["bound_phi"]], hi[r["bound_phi"]] = 0.0, INF
        s_bar = states[1:, S]
        lo[r["trust"]] = np.maximum(-prm.trust_progress, s_range[0] - s_bar)
        hi[r["trust"]] = np.minimum(prm.trust_progress, s_range[1] - s_bar)
        warm = np.zeros(lay.n_var)
        warm[lay.w_v], warm[lay.w_d] = d_speed, d_steer
        return QpData(q=q, l=lo, u=hi, p_data=p_data, a_data=a_data, warm_x=warm)

    def matrices(self, data: QpData) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """(P upper triangle, A) as CSC matrices (for the solver's setup and for tests)."""
        return self.p_pattern.matrix(data.p_data), self.a_pattern.matrix(data.a_data)
