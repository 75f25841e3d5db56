"""The simulated car: single-track dynamics, actuator constraints and the command controller.

This module reproduces the vehicle model of the paper's simulator (itself the F1TENTH gym
model): a **dynamic single-track (bicycle) model** with linear tyres and load transfer, a
**kinematic single-track fallback** at low speed, the actuator constraints applied inside
the derivative, and the controller that turns a planner command (steering angle, speed) into
actuator inputs (steering rate, acceleration).

Tyres (``VehicleParams.tyre``). ``linear``, the paper's: the lateral force is mu C_S F_z
alpha without bound, so no corner is ever too fast unless the car hits a wall.
``saturating``: the same model in force form with each axle's force from Pacejka's Magic
Formula under a friction ellipse (:mod:`lmrace.core.tyres`), and the
acceleration limited by the same grip mu g: the force equals the linear model's at small
slip and peaks at mu F_z, so ``mu`` becomes the road's friction and the car can slide.

State
    float64 array of shape (7,), laid out as :data:`STATE_FIELDS`::

        0 x         world x of the centre of gravity (m)
        1 y         world y of the centre of gravity (m)
        2 delta     front steering angle (rad)
        3 v         longitudinal speed at the centre of gravity, signed (m/s)
        4 yaw       heading (rad), wrapped once per step into [0, 2 pi] (see below)
        5 yaw_rate  (rad/s)
        6 beta      slip angle at the centre of gravity (rad)

Input
    u = (steering rate sv (rad/s), longitudinal acceleration a (m/s^2)).

One dynamics step of ``dt`` seconds (:func:`dynamics_step`) does, in this order:

1. **Steering delay.** The steering target is the steering command given
   ``steer_delay_steps`` dynamics steps earlier (0 for the first steps after a reset). The
   speed command is not delayed.
2. **Controller** (:func:`actuator_command`). Bang-bang steering: sv = sign(target - delta) *
   sv_max when |target - delta| > steer_deadband, else 0. Proportional speed control:
   a = k_p * (v_cmd - v), with k_p = 10 a_max / v_max (v > 0, speeding up),
   10 a_max / -v_min (v > 0, slowing down), 2 a_max / v_max (v <= 0, speeding up) or
   2 a_max / -v_min (v <= 0, slowing down); "speeding up" means v_cmd - v > 0 strictly.
3. **Constraints** (:func:`steering_rate_constraint`, :func:`accel_constraint`), judged on
   the state at the start of the step. Steering rate: 0 when pushing further past a steering
   limit, else clipped to [sv_min, sv_max]; the angle itself is never clamped, so it may
   overshoot s_max by up to one increment sv_max * dt. Acceleration: 0 when pushing further
   past a speed limit, else clipped to [-a_max, a+], with the power limit
   a+ = a_max * v_switch / v above v_switch and a_max below.
4. **Integration** of x' = f(x, u) (:func:`derivative`): explicit Euler (the paper's
   simulator) or classic RK4. RK4 holds the constrained input of step 3 constant over its
   four stages (a zero-order hold of the actuators); the model branch is chosen per stage.
   An RK4 that evaluates the constrained f at each stage (as the gym's does) would
   re-apply the constraints on every stage state instead; the two agree except when a stage
   crosses a steering or speed limit. Stability: with dt = 0.01 Euler amplifies the
   yaw-rate mode of the dynamic model (|1 + dt lambda| > 1) for 0.5 <= |v| < ~0.57 m/s, just
   above the kinematic switch; the reference behaves the same, and RK4 is stable there.
5. **Yaw wrap**, once: yaw > 2 pi -> yaw - 2 pi, else yaw < 0 -> yaw + 2 pi. This mirrors
   the reference simulator (its traces store the wrapped yaw) and is harmless, since the model
   uses yaw only through cos and sin. It does not guarantee [0, 2 pi] after a large jump;
   compare yaws modulo 2 pi.

The numba kernels take the parameters packed by :func:`params_array` (layout
:data:`PARAM_FIELDS`); :class:`Vehicle` is the stateful wrapper the simulator steps, and
:func:`replay` runs a whole command sequence open loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lmrace.core.config import ConfigError, VehicleParams
from lmrace.core.tyres import axle_forces

# --------------------------------------------------------------------------- layouts

STATE_FIELDS: tuple[str, ...] = ("x", "y", "delta", "v", "yaw", "yaw_rate", "beta")
"""Names of the 7 state entries, in array order (units in the module docstring)."""
STATE_SIZE = len(STATE_FIELDS)

S_X, S_Y, S_DELTA, S_V, S_YAW, S_YAW_RATE, S_BETA = range(STATE_SIZE)
"""Indices of the state entries."""

KP_FACTOR_MOVING = 10.0
"""Speed-controller gain factor when v > 0: k_p = factor * a_max / v_max (or / -v_min)."""
KP_FACTOR_STANDSTILL = 2.0
"""Speed-controller gain factor when v <= 0: k_p = factor * a_max / v_max (or / -v_min)."""

PARAM_FIELDS: tuple[str, ...] = (
    "mu",
    "C_Sf",
    "C_Sr",
    "lf",
    "lr",
    "h",
    "m",
    "I_z",
    "s_min",
    "s_max",
    "sv_min",
    "sv_max",
    "v_switch",
    "a_max",
    "v_min",
    "v_max",
    "g",
    "kinematic_speed",
    "steer_deadband",
    # derived
    "wheelbase",
    "kp_fwd_accel",
    "kp_fwd_brake",
    "kp_rev_accel",
    "kp_rev_brake",
    "tyre",
    "tyre_shape",
)
"""Layout of the float64 parameter array of :func:`params_array`.

The first 19 entries are the :class:`VehicleParams` fields of the same name (SI units).
Derived entries: ``wheelbase`` = lf + lr (m); the speed-controller gains (1/s)
``kp_fwd_accel`` = 10 a_max / v_max, ``kp_fwd_brake`` = 10 a_max / -v_min (used when v > 0),
``kp_rev_accel`` = 2 a_max / v_max, ``kp_rev_brake`` = 2 a_max / -v_min (used when v <= 0);
``tyre`` the tyre model's code (:data:`TYRES`) and ``tyre_shape`` its shape factor C.
``steer_delay_steps`` is not in the array: it is the length of the steering buffer.
"""
PARAM_SIZE = len(PARAM_FIELDS)

(
    P_MU,
    P_C_SF,
    P_C_SR,
    P_LF,
    P_LR,
    P_H,
    P_M,
    P_I_Z,
    P_S_MIN,
    P_S_MAX,
    P_SV_MIN,
    P_SV_MAX,
    P_V_SWITCH,
    P_A_MAX,
    P_V_MIN,
    P_V_MAX,
    P_G,
    P_KIN_SPEED,
    P_STEER_DEADBAND,
    P_WHEELBASE,
    P_KP_FWD_ACCEL,
    P_KP_FWD_BRAKE,
    P_KP_REV_ACCEL,
    P_KP_REV_BRAKE,
    P_TYRE,
    P_TYRE_SHAPE,
) = range(PARAM_SIZE)
"""Indices into the parameter array (see :data:`PARAM_FIELDS`)."""

TYRES: dict[str, int] = {"linear": 0, "saturating": 1}
"""Tyre model names of :class:`VehicleParams` and their kernel codes."""
_SATURATING = 1

INTEGRATORS: dict[str, int] = {"euler": 0, "rk4": 1}
"""Integrator names accepted by :class:`Vehicle` and :func:`replay`, with their kernel codes."""
_EULER = 0
_RK4 = 1

TWO_PI = 2.0 * math.pi


def params_array(p: VehicleParams) -> np.ndarray:
    """Pack ``p`` into the float64 array of shape (PARAM_SIZE,) that the kernels take.

    Layout: :data:`PARAM_FIELDS`. Raises :class:`ConfigError` for parameters the model
    cannot run with (non-positive mass, inertia, wheelbase, v_max, -v_min or a_max, s_min >=
    s_max, sv_min >= sv_max, a negative steering delay).
    """
    problems = []
    if not p.m > 0:
        problems.append(f"m must be > 0 (got {p.m})")
    if not p.I_z > 0:
        problems.append(f"I_z must be > 0 (got {p.I_z})")
    if not p.lf + p.lr > 0:
        problems.append(f"lf + lr must be > 0 (got {p.lf + p.lr})")
    if not p.v_max > 0:
        problems.append(f"v_max must be > 0 (got {p.v_max})")
    if not p.v_min < 0:
        problems.append(f"v_min must be < 0 (got {p.v_min})")
    if not p.a_max > 0:
        problems.append(f"a_max must be > 0 (got {p.a_max})")
    if not p.s_min < p.s_max:
        problems.append(f"s_min must be < s_max (got {p.s_min}, {p.s_max})")
    if not p.sv_min < p.sv_max:
        problems.append(f"sv_min must be < sv_max (got {p.sv_min}, {p.sv_max})")
    if p.steer_delay_steps < 0:
        problems.append(f"steer_delay_steps must be >= 0 (got {p.steer_delay_steps})")
    if problems:
        raise ConfigError("vehicle: " + "; ".join(problems))
    values = {name: float(getattr(p, name)) for name in PARAM_FIELDS[:P_WHEELBASE]}
    values["wheelbase"] = p.lf + p.lr
    # Same operation order as the reference controller: (factor * a_max) / limit.
    values["kp_fwd_accel"] = KP_FACTOR_MOVING * p.a_max / p.v_max
    values["kp_fwd_brake"] = KP_FACTOR_MOVING * p.a_max / -p.v_min
    values["kp_rev_accel"] = KP_FACTOR_STANDSTILL * p.a_max / p.v_max
    values["kp_rev_brake"] = KP_FACTOR_STANDSTILL * p.a_max / -p.v_min
    values["tyre"] = float(TYRES[p.tyre])
    values["tyre_shape"] = float(p.tyre_shape)
    return np.array([values[name] for name in PARAM_FIELDS], dtype=np.float64)


def integrator_code(name: str) -> int:
    """Kernel code of the integrator ``name`` ("euler" or "rk4"); ConfigError otherwise."""
    try:
        return INTEGRATORS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"integrator: {name!r} is not one of {', '.join(INTEGRATORS)}") from None


# --------------------------------------------------------------------------- kernels


@njit(cache=True)
def steering_rate_constraint(delta: float, sv: float, p: np.ndarray) -> float:
    """Constrained steering rate (rad/s) at steering angle ``delta`` (rad).

    0 when at or past a steering limit and pushing further, else clipped to [sv_min, sv_max].
    """
    if (delta <= p[P_S_MIN] and sv <= 0.0) or (delta >= p[P_S_MAX] and sv >= 0.0):
        return 0.0
    if sv <= p[P_SV_MIN]:
        return p[P_SV_MIN]
    if sv >= p[P_SV_MAX]:
        return p[P_SV_MAX]
    return sv


@njit(cache=True)
def accel_constraint(v: float, a: float, p: np.ndarray) -> float:
    """Constrained longitudinal acceleration (m/s^2) at speed ``v`` (m/s).

    Positive limit a+ = a_max * v_switch / v when v > v_switch (constant power), else a_max.
    0 when at or past a speed limit and pushing further, else clipped to [-a-, a+] with
    a- = a_max; with saturating tyres both are also at most the grip mu g (the tyres cannot
    transmit more, :mod:`lmrace.core.tyres`).
    """
    if v > p[P_V_SWITCH]:
        pos_limit = p[P_A_MAX] * p[P_V_SWITCH] / v
    else:
        pos_limit = p[P_A_MAX]
    if (v <= p[P_V_MIN] and a <= 0.0) or (v >= p[P_V_MAX] and a >= 0.0):
        return 0.0
    neg_limit = -p[P_A_MAX]
    if p[P_TYRE] == _SATURATING:
        grip = p[P_MU] * p[P_G]
        pos_limit = min(pos_limit, grip)
        neg_limit = max(neg_limit, -grip)
    if a <= neg_limit:
        return neg_limit
    if a >= pos_limit:
        return pos_limit
    return a


@njit(cache=True)
def actuator_command(
    state: np.ndarray, steer_target: float, speed_cmd: float, p: np.ndarray
) -> tuple[float, float]:
    """The actuator controller: (steering rate, acceleration) before constraints.

    Args:
        state: (7,) current state.
        steer_target: steering angle to reach (rad), i.e. the delayed steering command.
        speed_cmd: commanded speed (m/s), not delayed.
        p: parameter array of :func:`params_array`.

    Returns:
        (sv, a): bang-bang steering rate sign(target - delta) * sv_max (0 inside the
        deadband), and a = k_p (speed_cmd - v) with the gain chosen on v > 0 and on the sign
        of the speed error (see the module docstring).
    """
    steer_diff = steer_target - state[S_DELTA]
    if abs(steer_diff) > p[P_STEER_DEADBAND]:
        sv = p[P_SV_MAX] if steer_diff > 0.0 else -p[P_SV_MAX]
    else:
        sv = 0.0
    v = state[S_V]
    vel_diff = speed_cmd - v
    if v > 0.0:
        kp = p[P_KP_FWD_ACCEL] if vel_diff > 0.0 else p[P_KP_FWD_BRAKE]
    else:
        kp = p[P_KP_REV_ACCEL] if vel_diff > 0.0 else p[P_KP_REV_BRAKE]
    return sv, kp * vel_diff


@njit(cache=True)
def is_kinematic(v: float, p: np.ndarray) -> bool:
    """True when the kinematic fallback is used at speed ``v``: |v| < kinematic_speed."""
    return abs(v) < p[P_KIN_SPEED]


@njit(cache=True)
def _model(x, sv: float, a: float, p: np.ndarray):
    """f(x, u) of the single-track model as a 7-tuple; ``x`` is a (7,) array or 7-tuple and
    the input (sv, a) is already constrained. Tuples keep the hot path free of allocations."""
    delta = x[S_DELTA]
    v = x[S_V]
    yaw = x[S_YAW]
    r = x[S_YAW_RATE]
    beta = x[S_BETA]
    lwb = p[P_WHEELBASE]
    if is_kinematic(v, p):
        # Kinematic single-track fallback: no slip, beta frozen.
        return (
            v * math.cos(yaw),
            v * math.sin(yaw),
            sv,
            a,
            v / lwb * math.tan(delta),
            a / lwb * math.tan(delta) + v / (lwb * math.cos(delta) ** 2) * sv,
            0.0,
        )
    # Dynamic single-track model with linear tyres and load transfer.
    mu = p[P_MU]
    c_sf = p[P_C_SF]
    c_sr = p[P_C_SR]
    lf = p[P_LF]
    lr = p[P_LR]
    h = p[P_H]
    g = p[P_G]
    m = p[P_M]
    i_z = p[P_I_Z]
    if p[P_TYRE] == _SATURATING:
        # The same single-track model in force form: I_z r' = l_f F_yf - l_r F_yr and
        # m v (beta' + r) = F_yf + F_yr, with the saturating axle forces; the acceleration
        # gets the grip the lateral forces leave (lmrace.core.tyres, friction ellipse).
        shape = p[P_TYRE_SHAPE]
        fy_f, fy_r, a = axle_forces(
            delta, v, r, beta, a, h, mu, m, lwb, lf, lr, c_sf, c_sr, g, shape
        )
        return (
            v * math.cos(yaw + beta),
            v * math.sin(yaw + beta),
            sv,
            a,
            r,
            (lf * fy_f - lr * fy_r) / i_z,
            (fy_f + fy_r) / (m * v) - r,
        )
    f_f = g * lr - a * h  # axle load terms (load transfer), m^2/s^2
    f_r = g * lf + a * h
    yaw_acc = (
        -mu * m / (v * i_z * lwb) * (lf**2 * c_sf * f_f + lr**2 * c_sr * f_r) * r
        + mu * m / (i_z * lwb) * (lr * c_sr * f_r - lf * c_sf * f_f) * beta
        + mu * m / (i_z * lwb) * lf * c_sf * f_f * delta
    )
    beta_dot = (
        (mu / (v**2 * lwb) * (c_sr * f_r * lr - c_sf * f_f * lf) - 1.0) * r
        - mu / (v * lwb) * (c_sr * f_r + c_sf * f_f) * beta
        + mu / (v * lwb) * c_sf * f_f * delta
    )
    return (
        v * math.cos(yaw + beta),
        v * math.sin(yaw + beta),
        sv,
        a,
        r,
        yaw_acc,
        beta_dot,
    )


@njit(cache=True)
def _shift(x, s: float, k):
    """The 7-tuple x + s * k (x: (7,) array or 7-tuple, k: 7-tuple)."""
    return (
        x[0] + s * k[0],
        x[1] + s * k[1],
        x[2] + s * k[2],
        x[3] + s * k[3],
        x[4] + s * k[4],
        x[5] + s * k[5],
        x[6] + s * k[6],
    )


@njit(cache=True)
def derivative(state: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """State derivative f(x, u), shape (7,), with the actuator constraints applied inside.

    Args:
        state: (7,) state x (layout :data:`STATE_FIELDS`).
        u: (2,) raw actuator input [steering rate (rad/s), acceleration (m/s^2)]; it is
            constrained on ``state`` before use.
        p: parameter array of :func:`params_array`.

    Returns:
        (7,) new array: the dynamic single-track model when |v| >= kinematic_speed, else the
        kinematic single-track fallback.
    """
    sv = steering_rate_constraint(state[S_DELTA], u[0], p)
    a = accel_constraint(state[S_V], u[1], p)
    f = _model(state, sv, a, p)
    out = np.empty(STATE_SIZE)
    for j in range(STATE_SIZE):
        out[j] = f[j]
    return out


@njit(cache=True)
def _integrate(x: np.ndarray, sv: float, a: float, p: np.ndarray, dt: float, method: int) -> None:
    """Advance ``x`` in place by dt with the constrained input (sv, a) held, then wrap yaw."""
    if method == _RK4:
        k1 = _model(x, sv, a, p)
        k2 = _model(_shift(x, 0.5 * dt, k1), sv, a, p)
        k3 = _model(_shift(x, 0.5 * dt, k2), sv, a, p)
        k4 = _model(_shift(x, dt, k3), sv, a, p)
        for j in range(STATE_SIZE):
            x[j] = x[j] + dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    else:
        f = _model(x, sv, a, p)
        for j in range(STATE_SIZE):
            x[j] = x[j] + f[j] * dt
    if x[S_YAW] > TWO_PI:
        x[S_YAW] = x[S_YAW] - TWO_PI
    elif x[S_YAW] < 0.0:
        x[S_YAW] = x[S_YAW] + TWO_PI


@njit(cache=True)
def dynamics_step(
    state: np.ndarray,
    steer_buf: np.ndarray,
    buf_head: np.ndarray,
    steer_cmd: float,
    speed_cmd: float,
    p: np.ndarray,
    dt: float,
    method: int,
) -> None:
    """One full dynamics step of ``dt`` seconds, in place: delay, controller, constraints,
    integration, yaw wrap (module docstring, steps 1-5).

    Args:
        state: (7,) float64 state, updated in place.
        steer_buf: (steer_delay_steps,) float64 ring buffer of past steering commands (rad),
            zeros after a reset; updated in place. Length 0 means no delay.
        buf_head: (1,) int64, index of the oldest entry of ``steer_buf``; updated in place.
        steer_cmd: commanded steering angle (rad), enters the buffer.
        speed_cmd: commanded speed (m/s), used at once.
        p: parameter array of :func:`params_array`.
        dt: step length (s).
        method: integrator code (:data:`INTEGRATORS`).
    """
    n = steer_buf.shape[0]
    if n > 0:
        head = buf_head[0]
        target = steer_buf[head]
        steer_buf[head] = steer_cmd
        head += 1
        buf_head[0] = 0 if head == n else head
    else:
        target = steer_cmd
    sv, a = actuator_command(state, target, speed_cmd, p)
    sv = steering_rate_constraint(state[S_DELTA], sv, p)
    a = accel_constraint(state[S_V], a, p)
    _integrate(state, sv, a, p, dt, method)


@njit(cache=True)
def _replay_kernel(
    commands: np.ndarray,
    out: np.ndarray,
    steer_buf: np.ndarray,
    p: np.ndarray,
    dt: float,
    substeps: int,
    method: int,
) -> None:
    """Fill rows 1.. of ``out`` (K*substeps + 1, 7) from row 0, holding each command."""
    buf_head = np.zeros(1, dtype=np.int64)
    x = out[0].copy()
    row = 1
    for k in range(commands.shape[0]):
        steer_cmd = commands[k, 0]
        speed_cmd = commands[k, 1]
        for _ in range(substeps):
            dynamics_step(x, steer_buf, buf_head, steer_cmd, speed_cmd, p, dt, method)
            out[row] = x
            row += 1


# --------------------------------------------------------------------------- Python API


def _start_state(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,):
        raise ValueError(f"pose must have shape (3,) [x, y, yaw], got {pose.shape}")
    x = np.zeros(STATE_SIZE)
    x[S_X], x[S_Y], x[S_YAW] = pose
    return x


def replay(
    commands: np.ndarray,
    start_pose: np.ndarray,
    params: VehicleParams,
    dt: float = 0.01,
    substeps: int = 4,
    integrator: str = "euler",
) -> np.ndarray:
    """Run a command sequence open loop from rest and return every dynamics state.

    Args:
        commands: (K, 2) planner commands [steer_cmd (rad), speed_cmd (m/s)]; command k is
            held for ``substeps`` dynamics steps.
        start_pose: (3,) x, y (m, centre of gravity), yaw (rad); every other state entry
            starts at 0 and the steering buffer is empty (as :meth:`Vehicle.reset`).
        params: the vehicle.
        dt: dynamics step (s).
        substeps: dynamics steps per command (-).
        integrator: "euler" (the paper's simulator) or "rk4".

    Returns:
        (K * substeps + 1, 7) float64: row 0 the initial state, row i the state after
        dynamics step i (layout :data:`STATE_FIELDS`, yaw wrapped once per step).
    """
    cmds = np.ascontiguousarray(commands, dtype=np.float64)
    if cmds.ndim != 2 or cmds.shape[1] != 2:
        raise ValueError(f"commands must have shape (K, 2), got {cmds.shape}")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    method = integrator_code(integrator)
    p = params_array(params)
    out = np.empty((cmds.shape[0] * substeps + 1, STATE_SIZE))
    out[0] = _start_state(start_pose)
    steer_buf = np.zeros(params.steer_delay_steps)
    _replay_kernel(cmds, out, steer_buf, p, float(dt), int(substeps), method)
    return out


class Vehicle:
    """One simulated car, stepped one dynamics step at a time.

    Args:
        params: the vehicle.
        dt: dynamics step (s).
        integrator: "euler" (the paper's simulator) or "rk4".

    The car starts at rest at the origin; call :meth:`reset` to place it.
    """

    __slots__ = ("params", "dt", "integrator", "_p", "_x", "_view", "_buf", "_head", "_method")

    def __init__(self, params: VehicleParams, dt: float, integrator: str = "euler") -> None:
        if not dt > 0:
            raise ConfigError(f"dt must be > 0 (got {dt})")
        self.params = params
        self.dt = float(dt)
        self.integrator = integrator
        self._method = integrator_code(integrator)
        self._p = params_array(params)
        self._x = np.zeros(STATE_SIZE)
        self._view = self._x.view()
        self._view.flags.writeable = False
        self._buf = np.zeros(params.steer_delay_steps)
        self._head = np.zeros(1, dtype=np.int64)
        # Compile (or load from cache) now rather than inside the first race step.
        dynamics_step(self._x, self._buf, self._head, 0.0, 0.0, self._p, self.dt, self._method)
        self.reset(np.zeros(3))

    def reset(self, pose: np.ndarray) -> None:
        """Zero the state, set x, y, yaw from ``pose`` (3,) (m, m, rad), clear the steer buffer."""
        self._x[:] = _start_state(pose)
        self._buf[:] = 0.0
        self._head[0] = 0

    def set_state(self, state: np.ndarray) -> None:
        """Overwrite the whole (7,) state (the steering buffer is kept)."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},), got {state.shape}")
        self._x[:] = state

    def step(self, steer_cmd: float, speed_cmd: float) -> None:
        """Advance ONE dynamics step of ``dt``: steer_cmd (rad) enters the delay buffer,
        speed_cmd (m/s) acts at once."""
        dynamics_step(
            self._x, self._buf, self._head, steer_cmd, speed_cmd, self._p, self.dt, self._method
        )

    @property
    def state(self) -> np.ndarray:
        """The (7,) state (:data:`STATE_FIELDS`) as a **live read-only view**: it changes with
        every :meth:`step`; copy it to keep a snapshot."""
        return self._view

    @property
    def pose(self) -> np.ndarray:
        """New (3,) array x, y (m, centre of gravity), yaw (rad, wrapped as the state)."""
        return self._x[[S_X, S_Y, S_YAW]]

    @property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """(state, steer_buf, buf_head, params, integrator code): the live arguments of
        :func:`dynamics_step`, for compiled loops that step this car themselves (e.g.
        :func:`lmrace.core.physics.planner_period`); the state is the writable array
        behind :attr:`state`."""
        return self._x, self._buf, self._head, self._p, self._method
