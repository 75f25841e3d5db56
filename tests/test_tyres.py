"""Saturating tyres: the skid pad plateaus at mu g, small slips match the linear tyres, and
the linear model (the paper's) is untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lmrace.core.config import VehicleParams
from lmrace.core.tyres import axle_forces, magic_formula
from lmrace.core.vehicle import S_BETA, S_V, S_YAW_RATE, Vehicle, accel_constraint, params_array

DT = 0.01
RAMP = 0.25
"""Speed-command ramp of the skid pad (m/s per s): slow enough to be nearly steady."""


def skid_pad(mu: float, steer: float, seconds: float = 60.0) -> np.ndarray:
    """Lateral acceleration v (r + beta') of a car held at ``steer`` while its speed command
    rises slowly (the radius grows once the tyres saturate), 1 s moving average."""
    car = Vehicle(VehicleParams(mu=mu, tyre="saturating"), DT)
    car.reset(np.zeros(3))
    n = int(seconds / DT)
    a_y = np.empty(n)
    beta_prev = 0.0
    for k in range(n):
        car.step(steer, 1.0 + RAMP * k * DT)
        x = car.state
        a_y[k] = x[S_V] * (x[S_YAW_RATE] + (x[S_BETA] - beta_prev) / DT)
        beta_prev = x[S_BETA]
    window = int(1.0 / DT)
    return np.convolve(a_y, np.ones(window) / window, mode="valid")


@pytest.mark.parametrize("mu", [0.5, 1.0])
@pytest.mark.parametrize("steer", [0.2, 0.3, 0.4])
def test_skid_pad_plateaus_at_mu_g(mu, steer):
    a_y = skid_pad(mu, steer)
    peak = float(a_y.max())
    assert abs(peak / (mu * 9.81) - 1.0) < 0.03, peak
    late = a_y[-500:]  # sliding wide at the end of the ramp: still at the limit
    assert np.all(late < 1.03 * mu * 9.81)


def test_linear_tyres_never_saturate():
    car = Vehicle(VehicleParams(), DT)  # the paper's model
    car.reset(np.zeros(3))
    for k in range(4000):
        car.step(0.3, 1.0 + RAMP * k * DT)
    x = car.state
    assert x[S_V] * x[S_YAW_RATE] > 3 * VehicleParams().mu * 9.81


@pytest.mark.parametrize("slip_deg", [0.05, 0.3, 0.7, 1.0])
def test_small_slips_agree_with_the_linear_tyres(slip_deg):
    car = VehicleParams(tyre="saturating", mu=0.7)
    slip = math.radians(slip_deg)
    for stiffness, load in ((car.C_Sf, 1.6), (car.C_Sr, 1.5)):
        k = 0.7 * stiffness * load
        force = magic_formula(slip, k, 0.7 * load, car.tyre_shape)
        assert force == pytest.approx(k * slip, rel=0.01)
    # and the axle forces of the model at that front slip (the car going straight)
    f_f = car.g * car.lr  # the front axle's static load term (m^2/s^2)
    fy_f, _, a = axle_forces(slip, 3.0, 0.0, 0.0, 0.0, car.h, car.mu, car.m,
                             car.wheelbase, car.lf, car.lr, car.C_Sf, car.C_Sr, car.g,
                             car.tyre_shape)  # fmt: skip
    linear = car.mu * car.C_Sf * (car.m * f_f / car.wheelbase) * slip
    assert fy_f == pytest.approx(linear, rel=0.01) and a == 0.0


def test_cornering_leaves_less_grip_for_the_acceleration():
    car = VehicleParams(tyre="saturating", mu=0.7)
    args = (car.h, car.mu, car.m, car.wheelbase, car.lf, car.lr, car.C_Sf, car.C_Sr, car.g,
            car.tyre_shape)  # fmt: skip
    _, _, straight = axle_forces(0.0, 5.0, 0.0, 0.0, 9.0, *args)
    assert straight == pytest.approx(0.7 * 9.81)
    fy_f, _, cornering = axle_forces(0.25, 5.0, 0.0, 0.0, 9.0, *args)  # front slip 0.25 rad
    use = fy_f / (car.mu * car.m * (car.g * car.lr - cornering * car.h) / car.wheelbase)
    assert 0.8 < use < 1.0  # the front axle near its peak ...
    assert 0.0 < cornering < 0.6 * straight  # ... leaves little grip to accelerate
    assert cornering == pytest.approx(0.7 * 9.81 * (1 - use**2) ** 0.5, rel=0.05)


def test_the_force_peaks_at_the_grip_and_braking_is_limited_by_it():
    peak = 0.5 * 10.0
    slips = np.linspace(0.0, 1.5, 3001)
    forces = np.array([magic_formula(s, 0.5 * 4.7 * 10.0, peak, 1.5) for s in slips])
    assert forces.max() == pytest.approx(peak, rel=1e-6)
    p = params_array(VehicleParams(tyre="saturating", mu=0.5))
    assert accel_constraint(3.0, -9.0, p) == pytest.approx(-0.5 * 9.81)
    assert accel_constraint(3.0, 9.0, p) == pytest.approx(0.5 * 9.81)
    linear = params_array(VehicleParams())
    assert accel_constraint(3.0, -9.0, linear) == -9.0  # the paper's: only a_max


@pytest.mark.parametrize("speed", [5.0, 6.0, 7.0])
def test_a_gentle_step_steer_settles_as_with_the_linear_tyres(speed):
    """Open loop at constant speed, steering held at 0.02 rad (a_y ~ 1 m/s^2): both tyre
    models settle to the same yaw rate, without divergence (the bang-bang steering dithers
    between 0 and one 0.032 rad increment, so the yaw rate is compared as window means)."""
    rates = {}
    for tyre in ("linear", "saturating"):
        car = Vehicle(VehicleParams(mu=0.7, tyre=tyre), DT)
        state = np.zeros(7)
        state[S_V] = speed
        car.set_state(state)
        history = []
        for _ in range(300):
            car.step(0.02, speed)
            history.append(car.state[S_YAW_RATE])
        before, late = np.mean(history[-200:-100]), np.mean(history[-100:])
        assert late == pytest.approx(before, rel=0.02)  # settled, not diverging
        rates[tyre] = late
    assert rates["saturating"] == pytest.approx(rates["linear"], rel=0.05)
