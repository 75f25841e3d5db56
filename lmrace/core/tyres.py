"""Tyres of the single-track model that saturate: Pacejka's Magic Formula, the lateral
force first and the acceleration limited to the grip it leaves (a friction ellipse;
``VehicleParams.tyre: saturating``; the linear tyres are :mod:`lmrace.core.vehicle`'s).

Both functions are compiled (numba) and called from the vehicle model's derivative.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def magic_formula(slip: float, stiffness: float, peak: float, shape: float) -> float:
    """Lateral force of an axle, Pacejka's Magic Formula without curvature factor (N).

        F = D sin(C atan(B alpha)),   B = K / (C D)                       (Magic Formula)

    (H. B. Pacejka, *Tire and Vehicle Dynamics*, 3rd ed., 2012, sec. 4.3.2, with E = 0),
    with D = ``peak`` the largest force, C = ``shape`` and K = ``stiffness`` the cornering
    stiffness (N/rad), so that F = K alpha at small slip: the linear tyre. The force peaks
    at D where B alpha = tan(pi / (2C)) and falls towards D sin(C pi / 2) in a full slide.
    """
    b = stiffness / (shape * peak)
    return peak * math.sin(shape * math.atan(b * slip))


@njit(cache=True)
def _lateral(
    delta: float, v: float, r: float, beta: float, fz_f: float, fz_r: float, mu: float,
    lf: float, lr: float, c_sf: float, c_sr: float, shape: float,
) -> tuple[float, float]:
    """(F_yf, F_yr) of the Magic Formula at the axle loads ``fz_f``, ``fz_r`` (N)."""
    alpha_f = delta - beta - lf * r / v
    alpha_r = -beta + lr * r / v
    fy_f = magic_formula(alpha_f, mu * c_sf * fz_f, mu * fz_f, shape)
    fy_r = magic_formula(alpha_r, mu * c_sr * fz_r, mu * fz_r, shape)
    return fy_f, fy_r


@njit(cache=True)
def axle_forces(
    delta: float, v: float, r: float, beta: float, a: float, h: float, mu: float, m: float,
    wheelbase: float, lf: float, lr: float, c_sf: float, c_sr: float, g: float, shape: float,
) -> tuple[float, float, float]:
    """Lateral axle forces (N) and the acceleration the grip allows (m/s^2).

    Slip angles as the linear model (small angles): alpha_f = delta - beta - l_f r / v,
    alpha_r = -beta + l_r r / v. Axle loads with load transfer, F_z = m (g l_r - a h) / l
    (front) and m (g l_f + a h) / l (rear). Stiffness K = mu C_S F_z, the linear model's;
    peak D = mu F_z.

    Friction ellipse, lateral first: at the loads of the requested acceleration ``a`` the
    axles use the shares u = |F_y| / (mu F_z) of their grip; the acceleration is then
    limited to what the more loaded axle leaves, |a| <= mu g sqrt(1 - u^2), as a car whose
    wheels never spin or lock (traction and brake control), and the forces are evaluated
    again at the loads of that acceleration.

    Returns:
        (F_yf, F_yr, a): the forces at the final loads and the allowed acceleration.
    """
    for _ in range(2):  # the requested acceleration, then the one the grip allows
        fz_f = m * (g * lr - a * h) / wheelbase
        fz_r = m * (g * lf + a * h) / wheelbase
        fy_f, fy_r = _lateral(delta, v, r, beta, fz_f, fz_r, mu, lf, lr, c_sf, c_sr, shape)
        use = max(abs(fy_f) / (mu * fz_f), abs(fy_r) / (mu * fz_r))
        room = mu * g * math.sqrt(max(1.0 - use * use, 0.0))
        a = min(max(a, -room), room)
    return fy_f, fy_r, a
