"""Tyres of the single-track model that saturate: Pacejka's Magic Formula under a friction
ellipse (``VehicleParams.tyre: saturating``; the linear tyres are :mod:`lmrace.core.vehicle`'s).

Both functions are compiled (numba) and called from the vehicle model's derivative.
"""

from __future__ import annotations

import math

from numba import njit

ELLIPSE_FLOOR = 1e-3
"""Smallest lateral share of the friction ellipse a saturating axle keeps (-): a wheel
braking or driving at the friction limit still steers a little, and the Magic Formula's
B = C_S / (C share) stays finite."""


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
def axle_forces(
    delta: float, v: float, r: float, beta: float, a: float, f_f: float, f_r: float,
    mu: float, m: float, wheelbase: float, lf: float, lr: float, c_sf: float, c_sr: float,
    g: float, shape: float,
) -> tuple[float, float]:
    """Lateral forces (N) of the front and rear axle of the saturating single-track model.

    Slip angles as the linear model (small angles): alpha_f = delta - beta - l_f r / v,
    alpha_r = -beta + l_r r / v. Axle loads F_z = m f / l with f = g l_r - a h (front,
    ``f_f``) and g l_f + a h (rear, ``f_r``). Stiffness K = mu C_S F_z, the linear model's.
    Friction ellipse: the longitudinal acceleration a uses the share |a| / (mu g) of every
    axle's grip, which leaves D = mu F_z sqrt(1 - (a / (mu g))^2) (at least
    :data:`ELLIPSE_FLOOR` of it) for the lateral force.

    Args:
        delta, v, r, beta: steering (rad), speed (m/s), yaw rate (rad/s), slip angle (rad).
        a: longitudinal acceleration (m/s^2).
        f_f, f_r: the load terms g l_r - a h and g l_f + a h (m^2/s^2).
        mu, m, wheelbase, lf, lr, c_sf, c_sr, g: the vehicle (``VehicleParams``).
        shape: the Magic Formula's C.
    """
    use = min(abs(a) / (mu * g), 1.0)
    share = max(math.sqrt(1.0 - use * use), ELLIPSE_FLOOR)
    fz_f = m * f_f / wheelbase
    fz_r = m * f_r / wheelbase
    alpha_f = delta - beta - lf * r / v
    alpha_r = -beta + lr * r / v
    fy_f = magic_formula(alpha_f, mu * c_sf * fz_f, mu * fz_f * share, shape)
    fy_r = magic_formula(alpha_r, mu * c_sr * fz_r, mu * fz_r * share, shape)
    return fy_f, fy_r
