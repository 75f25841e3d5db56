r"""Forward-backward minimum-time speed profile on a fixed path .

Given the path's curvature κ_i at N points and the element lengths Δs_i between them, find
the fastest speeds v_i that respect the tyre friction, the motor and v_max. The friction
model is the author's ggv: constant tyre limits a_x,max = a_y,max = 8.5 m/s² at μ = 1,
scaled by μ, combined through the exponent p (p = 1: a diamond, linear in a_y, the TPH
default; p = 2: the friction ellipse).

Lateral limit (per point)                                                      (lateral)
    v_lat,i = min( sqrt(μ a_y,max / |κ_i|), v_max )       (v_max where κ = 0)

Available longitudinal acceleration at speed v on curvature κ                  (ggv)
    a_y = v² |κ|,  a_av(v, κ) = μ a_x,max (1 - (a_y / (μ a_y,max))^p)^(1/p)
    (a_av = 0 when a_y ≥ μ a_y,max)

Forward pass (acceleration), i = 0..N-2                                       (forward)
    a = min(a_av(v_i, κ_i), a_machine) - c_d v_i² / m
    v_{i+1} ← min(v_{i+1}, sqrt(v_i² + 2 a Δs_i))

Backward pass (braking), i = N-1..1, no machine limit, drag helps               (backward)
    a₁ = a_av(v_i, κ_i) + c_d v_i² / m,  ṽ = sqrt(v_i² + 2 a₁ Δs_{i-1})
    a₂ = a_av(ṽ, κ_{i-1}) + c_d ṽ² / m    (re-evaluated at the predicted point)
    v_{i-1} ← min(v_{i-1}, ṽ, sqrt(v_i² + 2 a₂ Δs_{i-1}))

Open segments start with v_0 ← min(v_lat,0, v_start) and, when ``v_end`` is given, end with
v_{N-1} ← min(v_{N-1}, v_end) before the backward pass.

Closed loops (periodic profile). The point k* of lowest lateral limit keeps its limit in
the periodic solution (without drag a_av ≥ 0, so no constraint can push any point below the
global minimum), so the loop is rotated to start at k*, closed by repeating k* at the end,
and solved as an open segment with v_start = v_end = v_lat,k*. This gives the same
periodic profile as TPH's "two laps forward, two laps backward" in one pass. With drag > 0
it is still a valid profile, but the pass from k* may be conservative near it.

Times                                                                          (time)
    a_x,i = (v_{i+1}² - v_i²) / (2 Δs_i),   Δt_i = 2 Δs_i / (v_i + v_{i+1})
(the exact time of constant acceleration over Δs_i), lap time = Σ Δt_i; closed loops
include the closing element (v_N = v_0).

The passes are sequential; they are compiled with numba (``cache=True``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np
from numba import njit

__all__ = ["SpeedLimits", "SpeedParams", "SpeedProfile", "lateral_limit", "speed_profile"]


@dataclass(frozen=True)
class SpeedLimits:
    """The friction and acceleration a speed profile assumes (the author's values by default).

    Planner configurations inherit these fields (``planner.mu``, ``planner.ax_max``, ...);
    :meth:`speed_params` turns them into the profile's :class:`SpeedParams`.
    """

    mu: float = 0.6
    """Tyre-road friction coefficient the profile assumes (-)."""
    ax_max: float = 8.5
    """Longitudinal tyre limit at μ = 1 (m/s²); scaled by μ."""
    ay_max: float = 8.5
    """Lateral tyre limit at μ = 1 (m/s²); scaled by μ (use g for a pure μ g model)."""
    a_machine: float = 8.5
    """Motor acceleration limit, not scaled by μ (m/s²)."""
    v_max: float = 8.0
    """Speed cap (m/s)."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "mu": (0.05, 2.0),
        "ax_max": (0.1, 50.0),
        "ay_max": (0.1, 50.0),
        "a_machine": (0.1, 50.0),
        "v_max": (0.1, 30.0),
    }
    """Sensible ranges (checked by the configuration loader)."""

    def speed_params(self, **extra: float) -> SpeedParams:
        """These limits as :class:`SpeedParams` (``extra``: exponent, drag_coeff, mass)."""
        names = [f.name for f in fields(SpeedLimits)]
        return SpeedParams(**{name: getattr(self, name) for name in names}, **extra)

    def grip_share(self, share: float) -> float:
        """``share`` of the lateral grip the profile assumes, share · μ · ay_max (m/s²)."""
        return share * self.mu * self.ay_max

    def check_limits(self) -> list[str]:
        """Problems with these limits (for a planner's ``__post_init__``)."""
        names = [f.name for f in fields(SpeedLimits)]
        return [f"{name} must be > 0" for name in names if not getattr(self, name) > 0]


@dataclass(frozen=True)
class SteerCapLimits(SpeedLimits):
    """:class:`SpeedLimits` for a planner that also caps the speed of the arc it steers
    (v ≤ √(a L / tan|δ|), :func:`lmrace.core.control.steer_speed_cap`), optionally at a
    share of the lateral grip the profile assumes."""

    steer_cap_share: float | None = None
    """If set, the steering speed cap's lateral acceleration is this share of the lateral
    grip the speed profile assumes, share · mu · ay_max, instead of the planner's
    ``steer_cap_accel`` (-; None: ``steer_cap_accel``). The cap then follows the assumed
    friction: on tyres that saturate, an arc pure pursuit steers beyond the grip (joining
    the path, correcting an error) is driven slowly enough."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"steer_cap_share": (0.01, 5.0)}
    """Sensible range (checked by the configuration loader)."""

    def steer_cap_of(self, accel: float | None) -> float | None:
        """The cap's lateral acceleration (m/s²): the grip share when set, else ``accel``."""
        return accel if self.steer_cap_share is None else self.grip_share(self.steer_cap_share)

    def check_limits(self) -> list[str]:
        problems = super().check_limits()
        share = self.steer_cap_share
        if share is not None and not share > 0:
            problems.append(f"steer_cap_share must be > 0 (got {share})")
        return problems


@dataclass(frozen=True)
class SpeedParams(SpeedLimits):
    """Friction, motor and speed limits of the speed profile (author's values by default)."""

    exponent: float = 1.0
    """Combined-slip exponent p: 1 = diamond (TPH default), 2 = friction ellipse (-)."""
    drag_coeff: float = 0.0
    """Aerodynamic drag c_d in F = c_d v² (kg/m); the author uses 0."""
    mass: float = 3.71
    """Vehicle mass, only used with drag (kg)."""


@dataclass(frozen=True)
class SpeedProfile:
    """A speed profile over N points.

    Attributes:
        v: (N,) speeds (m/s).
        a_x: (N,) longitudinal acceleration on the element after each point (m/s²); the
            last entry of an open profile is 0.
        dt: (E,) time per element (s); E = N closed (including the closing element),
            N - 1 open.
        t: (N,) time at each point from the first (s).
        lap_time: Σ dt (s).
    """

    v: np.ndarray
    a_x: np.ndarray
    dt: np.ndarray
    t: np.ndarray
    lap_time: float


@njit(cache=True)
def _a_av(v: float, kappa: float, mu: float, ax: float, ay: float, p: float) -> float:
    """Longitudinal acceleration left by the lateral load at (v, κ) (m/s²)."""
    ratio = v * v * abs(kappa) / (mu * ay)
    if ratio >= 1.0:
        return 0.0
    return mu * ax * (1.0 - ratio**p) ** (1.0 / p)


@njit(cache=True)
def _passes(
    v: np.ndarray,
    kappa: np.ndarray,
    ds: np.ndarray,
    mu: np.ndarray,
    ax: float,
    ay: float,
    a_machine: float,
    p: float,
    drag: float,
) -> None:
    """Forward then backward pass in place on an open segment (len(ds) = len(v) - 1)."""
    n = v.size
    for i in range(n - 1):
        a = min(_a_av(v[i], kappa[i], mu[i], ax, ay, p), a_machine) - drag * v[i] * v[i]
        nxt = v[i] * v[i] + 2.0 * a * ds[i]
        nxt = np.sqrt(nxt) if nxt > 0.0 else 0.0
        if nxt < v[i + 1]:
            v[i + 1] = nxt
    for i in range(n - 1, 0, -1):
        a1 = _a_av(v[i], kappa[i], mu[i], ax, ay, p) + drag * v[i] * v[i]
        pred = np.sqrt(v[i] * v[i] + 2.0 * a1 * ds[i - 1])
        a2 = _a_av(pred, kappa[i - 1], mu[i - 1], ax, ay, p) + drag * pred * pred
        corr = np.sqrt(v[i] * v[i] + 2.0 * a2 * ds[i - 1])
        lim = min(pred, corr)
        if lim < v[i - 1]:
            v[i - 1] = lim


def lateral_limit(
    kappa: np.ndarray, params: SpeedParams, mu: np.ndarray | None = None
) -> np.ndarray:
    """v_lat,i = min(sqrt(μ_i a_y,max / |κ_i|), v_max), (N,) m/s."""
    k = np.asarray(kappa, dtype=float)
    m = np.full(k.shape, params.mu) if mu is None else np.broadcast_to(mu, k.shape)
    flat_k = np.ascontiguousarray(k.reshape(-1))
    flat_m = np.ascontiguousarray(m, dtype=float).reshape(-1)
    return _lateral(flat_k, flat_m, params.ay_max, params.v_max).reshape(k.shape)


@njit(cache=True, error_model="numpy")
def _lateral(kappa: np.ndarray, mu: np.ndarray, ay: float, v_max: float) -> np.ndarray:
    """(lateral) per point: sqrt(μ_i a_y / |κ_i|), capped at v_max (v_max where κ = 0)."""
    out = np.empty(kappa.size)
    for i in range(kappa.size):
        v = np.sqrt(mu[i] * ay / abs(kappa[i]))
        out[i] = v_max if v > v_max else v
    return out


@njit(cache=True, error_model="numpy")
def _times(
    v: np.ndarray, ds: np.ndarray, closed: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time) a_x (N,), Δt (elements) and the time t (N,) at every point of a profile v
    (N,) over elements ``ds``; an open segment's last a_x is 0."""
    n = v.size
    a_x = np.zeros(n)
    dt = np.empty(ds.size)
    t = np.zeros(n)
    for i in range(ds.size):
        v0, v1 = v[i], v[(i + 1) % n]
        a_x[i] = (v1 * v1 - v0 * v0) / (2.0 * ds[i])
        dt[i] = 2.0 * ds[i] / (v0 + v1)
        if i + 1 < n:
            t[i + 1] = t[i] + dt[i]
    return a_x, dt, t


def speed_profile(
    kappa: np.ndarray,
    ds: np.ndarray,
    params: SpeedParams | None = None,
    *,
    closed: bool,
    v_start: float | None = None,
    v_end: float | None = None,
    mu: np.ndarray | None = None,
) -> SpeedProfile:
    """Minimum-time speed profile by the forward-backward method.

    Args:
        kappa: (N,) signed curvature at the points (1/m).
        ds: element lengths (m): (N,) for a closed loop (element i joins point i to
            i+1, the last one closes the loop), (N-1,) for an open segment.
        params: limits; ``params.mu`` unless ``mu`` gives a value per point.
        closed: periodic loop (else an open segment).
        v_start: open only, the speed at the first point is at most this (m/s); None: no
            condition beyond the lateral limit.
        v_end: open only, the speed at the last point is at most this (m/s); None: free
            (the lateral limit and v_max only).
        mu: (N,) friction per point, overriding ``params.mu``.

    Returns:
        The profile with speeds, accelerations, element times and the lap time.
    """
    prm = params or SpeedParams()
    k = np.ascontiguousarray(kappa, dtype=float)
    d = np.ascontiguousarray(ds, dtype=float)
    n = k.size
    if n < 2:
        raise ValueError("a speed profile needs at least 2 points")
    if d.size != (n if closed else n - 1):
        raise ValueError(f"ds must have {n if closed else n - 1} elements, got {d.size}")
    if np.any(d <= 0.0):
        raise ValueError("element lengths must be positive")
    m = np.full(n, prm.mu) if mu is None else np.ascontiguousarray(mu, dtype=float)
    if m.shape != (n,):
        raise ValueError(f"mu must have {n} elements, got shape {m.shape}")
    v_lat = _lateral(k, m, prm.ay_max, prm.v_max)  # (lateral), on contiguous arrays
    drag = prm.drag_coeff / prm.mass
    args = (prm.ax_max, prm.ay_max, prm.a_machine, prm.exponent, drag)
    if closed:
        start = int(np.argmin(v_lat))
        order = np.concatenate([np.arange(start, n), np.arange(start + 1)])  # k* ... k*
        v = v_lat[order].copy()
        _passes(v, k[order], np.roll(d, -start), m[order], *args)
        v_loop = np.empty(n)
        v_loop[order[:-1]] = v[:-1]
        v = v_loop
    else:
        v = v_lat.copy()
        if v_start is not None:
            v[0] = min(v[0], float(v_start))
        if v_end is not None:
            v[-1] = min(v[-1], float(v_end))
        _passes(v, k, d, m, *args)
    a_x, dt, t = _times(v, d, closed)
    return SpeedProfile(v=v, a_x=a_x, dt=dt, t=t, lap_time=float(np.sum(dt)))
