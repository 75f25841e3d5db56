r"""The MPCC's model: kinematic bicycle, contouring errors, friction and the car's speed loop.

State and input (Liniger's contouring formulation with the paper's kinematic bicycle)::

    x = [X, Y, ψ, s]     position (m), heading (rad), progress along the reference (m)
    u = [δ, v, p]        steering (rad), speed (m/s), progress rate ṡ (m/s)

Continuous model and its forward-Euler discretisation over ``dt``           (model)

    Ẋ = v cos ψ,  Ẏ = v sin ψ,  ψ̇ = v tan δ / L,  ṡ = p,     x⁺ = x + dt f(x, u)

Linearisation around (x̄, ū) (:func:`linearise`)                             (LTV)

    x⁺ ≈ x̄⁺ + A (x - x̄) + B (u - ū),   x̄⁺ = x̄ + dt f(x̄, ū)
    A = I + dt ∂f/∂x:  A[X, ψ] = -dt v̄ sin ψ̄,  A[Y, ψ] = dt v̄ cos ψ̄
    B = dt ∂f/∂u:      B[X, v] = dt cos ψ̄,  B[Y, v] = dt sin ψ̄,
                       B[ψ, δ] = dt v̄ / (L cos² δ̄),  B[ψ, v] = dt tan δ̄ / L,  B[s, p] = dt

Contouring and lag errors (Liniger et al. 2015) of a position p against the reference
point c(s) with tangent angle Φ(s) and curvature κ(s) (:func:`contouring_errors`)::

    e_c = sin Φ (X - X_r) - cos Φ (Y - Y_r)      (> 0: the car is right of the reference)
    e_l = -cos Φ (X - X_r) - sin Φ (Y - Y_r)     (> 0: the car is behind the reference point)

and their gradients in (X, Y, s) (:func:`error_gradients`, from dc/ds = t, dt/ds = κ n)::

    ∇e_c = (sin Φ, -cos Φ, -κ e_l),     ∇e_l = (-cos Φ, -sin Φ, 1 + κ e_c)

Friction (:func:`lateral_acceleration`): the steady-state lateral acceleration of the
kinematic bicycle, a_y = v² tan δ / L, bounded by μ g; linearised around (v̄, δ̄) with
∂a_y/∂v = 2 v̄ tan δ̄ / L and ∂a_y/∂δ = v̄² / (L cos² δ̄).

The car's speed loop (:func:`speed_command`): the simulated car tracks a speed set-point
with a proportional loop, v̇ = k (v_cmd - v), a first-order lag of 1/k (~0.2 s when
speeding up). The MPCC plans the car's speed; the set-point that brings the car from v to
the planned v_0 in one planner period is the loop's inverse,
v_cmd = v + (v_0 - v) / (1 - e^{-k dt}).

All functions are vectorised over leading stage axes.
"""

from __future__ import annotations

import math

import numpy as np

NX = 4
"""State size: X, Y, ψ, s."""
NU = 3
"""Input size: δ, v, p."""
X, Y, PSI, S = range(NX)
"""Indices of the state entries."""
STEER, SPEED, PROGRESS = range(NU)
"""Indices of the input entries."""


def derivative(x: np.ndarray, u: np.ndarray, wheelbase: float) -> np.ndarray:
    """f(x, u) of the kinematic bicycle with progress, shape (..., 4).

    Args:
        x: (..., 4) states [X, Y, ψ, s].
        u: (..., 3) inputs [δ, v, p].
        wheelbase: L (m).
    """
    v, psi = u[..., SPEED], x[..., PSI]
    return np.stack(
        [
            v * np.cos(psi),
            v * np.sin(psi),
            v * np.tan(u[..., STEER]) / wheelbase,
            u[..., PROGRESS],
        ],
        axis=-1,
    )


def euler_step(x: np.ndarray, u: np.ndarray, dt: float, wheelbase: float) -> np.ndarray:
    """x⁺ = x + dt f(x, u) (the MPCC's discrete model), shape (..., 4)."""
    return x + dt * derivative(x, u, wheelbase)


def linearise(x: np.ndarray, u: np.ndarray, dt: float, wheelbase: float) -> dict[str, np.ndarray]:
    """The non-constant entries of A_k and B_k of (LTV) and the predicted x̄⁺, per stage.

    Args:
        x: (N, 4) linearisation states x̄_k.
        u: (N, 3) linearisation inputs ū_k.
        dt: step (s).
        wheelbase: L (m).

    Returns:
        ``a_x_psi``, ``a_y_psi``, ``b_x_v``, ``b_y_v``, ``b_psi_steer``, ``b_psi_v`` (each
        (N,)) and ``next`` (N, 4) = x̄_k + dt f(x̄_k, ū_k). The other entries are fixed:
        A's diagonal is 1 and B[s, p] = dt.
    """
    psi, steer, v = x[:, PSI], u[:, STEER], u[:, SPEED]
    c, s = np.cos(psi), np.sin(psi)
    cos_d = np.cos(steer)
    return {
        "a_x_psi": -dt * v * s,
        "a_y_psi": dt * v * c,
        "b_x_v": dt * c,
        "b_y_v": dt * s,
        "b_psi_steer": dt * v / (wheelbase * cos_d * cos_d),
        "b_psi_v": dt * np.tan(steer) / wheelbase,
        "next": euler_step(x, u, dt, wheelbase),
    }


def jacobians(
    x: np.ndarray, u: np.ndarray, dt: float, wheelbase: float
) -> tuple[np.ndarray, np.ndarray]:
    """Dense A (N, 4, 4) and B (N, 4, 3) of (LTV), assembled from :func:`linearise`."""
    lin = linearise(x, u, dt, wheelbase)
    n = x.shape[0]
    a = np.broadcast_to(np.eye(NX), (n, NX, NX)).copy()
    a[:, X, PSI] = lin["a_x_psi"]
    a[:, Y, PSI] = lin["a_y_psi"]
    b = np.zeros((n, NX, NU))
    b[:, X, SPEED] = lin["b_x_v"]
    b[:, Y, SPEED] = lin["b_y_v"]
    b[:, PSI, STEER] = lin["b_psi_steer"]
    b[:, PSI, SPEED] = lin["b_psi_v"]
    b[:, S, PROGRESS] = dt
    return a, b


def contouring_errors(
    position: np.ndarray, ref_point: np.ndarray, phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(e_c, e_l) of positions (n, 2) against reference points (n, 2) with tangent angles
    Φ (n,) (rad): e_c > 0 right of the reference, e_l > 0 behind the reference point (m)."""
    dx = position[..., 0] - ref_point[..., 0]
    dy = position[..., 1] - ref_point[..., 1]
    sin_phi, cos_phi = np.sin(phi), np.cos(phi)
    return sin_phi * dx - cos_phi * dy, -cos_phi * dx - sin_phi * dy


def error_gradients(
    phi: np.ndarray, kappa: np.ndarray, e_c: np.ndarray, e_l: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """∇e_c and ∇e_l with respect to (X, Y, s), each (n, 3), at errors (e_c, e_l) (n,)."""
    sin_phi, cos_phi = np.sin(phi), np.cos(phi)
    grad_c = np.stack([sin_phi, -cos_phi, -kappa * e_l], axis=-1)
    grad_l = np.stack([-cos_phi, -sin_phi, 1.0 + kappa * e_c], axis=-1)
    return grad_c, grad_l


def lateral_acceleration(
    speed: np.ndarray, steer: np.ndarray, wheelbase: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a_y = v² tan δ / L (m/s²) and its partial derivatives (∂/∂v, ∂/∂δ), each (n,)."""
    tan_d = np.tan(steer)
    cos_d = np.cos(steer)
    a_y = speed * speed * tan_d / wheelbase
    return a_y, 2.0 * speed * tan_d / wheelbase, speed * speed / (wheelbase * cos_d * cos_d)


def speed_command(
    speed: float, target: float, period: float, gain_up: float, gain_down: float
) -> float:
    """The speed set-point that brings a first-order speed loop from ``speed`` to
    ``target`` in ``period`` seconds: v + (target - v) / (1 - exp(-k period)), with the
    loop gain k = ``gain_up`` when speeding up, ``gain_down`` when slowing down (1/s).
    A gain of 0 means no inversion (the target itself)."""
    gain = gain_up if target > speed else gain_down
    if gain <= 0.0:
        return float(target)
    return float(speed + (target - speed) / (1.0 - math.exp(-gain * period)))


def into_new_frame(states: np.ndarray, motion: tuple[float, float, float]) -> np.ndarray:
    """States (n, 4) of the previous vehicle frame expressed in the frame that moved by
    ``motion`` = (Δx, Δy, Δψ) (:func:`lmrace.core.localmap_fusion.odometry_motion`); s is
    unchanged."""
    dx, dy, dpsi = motion
    c, s = math.cos(dpsi), math.sin(dpsi)
    out = states.copy()
    rx, ry = states[:, X] - dx, states[:, Y] - dy
    out[:, X] = c * rx + s * ry
    out[:, Y] = -s * rx + c * ry
    out[:, PSI] = states[:, PSI] - dpsi
    return out
