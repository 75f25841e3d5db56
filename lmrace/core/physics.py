"""One planner period of the race loop in one compiled call (numba).

:func:`planner_period` holds a planner command for ``substeps`` dynamics steps and, after
**every** dynamics step, checks the body against the grid (a crash ends the lap at that
time) and tests the start line for the finishing crossing; then it follows the car's
progress along the centre line. It is the loop of :meth:`lmrace.core.simulator.Simulator.step`
(whose docstring is the specification) without the Python between its parts, and with the
same floating-point operations in the same order, so it gives the same numbers bit for bit
as the dynamics, collision and tracker functions called one by one.

Lap line: the line through the lap's start pose, perpendicular to the start heading. With
``along(p) = (p - origin) . heading`` the car crosses it forwards inside a dynamics step
when ``along`` goes from < 0 to >= 0; the crossing counts when the car has covered at least
``min_cover`` of centre line and passes within ``half_length`` of the origin; the finish
time is interpolated linearly inside that step, ``t - dt + dt * (-along_0 / (along_1 -
along_0))``.

The arrays are laid out as the ``*_FIELDS`` constants say; :class:`PeriodArrays` builds
them for one car.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from lmrace.core.collision import collides_at
from lmrace.core.track import TRACKER_LOST, tracker_search
from lmrace.core.vehicle import S_X, S_Y, S_YAW, dynamics_step

RUNNING, CRASH, COMPLETE = 0, 1, 2
"""Codes of :func:`planner_period`'s outcome (a timeout is the caller's decision)."""

CONFIG_FIELDS = (
    "dt", "resolution", "origin_x", "origin_y", "min_cover", "tracker_ds", "length",
    "lost_distance",
)  # fmt: skip
"""Layout of the float64 ``config`` array: dynamics step (s), grid cell size and origin
(m), distance to cover before the line counts (m), tracker sample spacing (m), loop length
(m), tracker search radius (m)."""
C_DT, C_RES, C_OX, C_OY, C_MIN_COVER, C_DS, C_LENGTH, C_LOST = range(len(CONFIG_FIELDS))

INT_CONFIG_FIELDS = ("substeps", "integrator", "tracker_half")
"""Layout of the int64 ``int_config`` array: dynamics steps per period, integrator code
(:data:`lmrace.core.vehicle.INTEGRATORS`), tracker window half-width (samples)."""
I_SUBSTEPS, I_METHOD, I_HALF = range(len(INT_CONFIG_FIELDS))

LINE_FIELDS = ("origin_x", "origin_y", "dir_x", "dir_y", "half_length")
"""Layout of the float64 ``line`` array: the lap line's origin (m), the start heading
(unit vector) and how far the line reaches either side of the origin (m)."""
L_OX, L_OY, L_DX, L_DY, L_HALF = range(len(LINE_FIELDS))

LAP_FIELDS = ("covered", "s", "lap_time")
"""Layout of the float64 ``lap`` array (read and written): centre-line distance covered
since the start, signed (m); arc length of the car's projection (m); finish or crash time
(s, NaN while running)."""
A_COVERED, A_S, A_LAP_TIME = range(len(LAP_FIELDS))

COUNTER_FIELDS = ("n_dyn", "progress_pending")
"""Layout of the int64 ``counters`` array (read and written): dynamics steps since the
reset (t = n_dyn * dt), and 1 when the tracker lost the car and the caller must find its
arc length globally (:meth:`lmrace.core.track.ProgressTracker.relocate`, then
:func:`advance_covered`)."""
N_DYN, N_PENDING = range(len(COUNTER_FIELDS))


@njit(cache=True, inline="always")
def along_line(x: float, y: float, line: np.ndarray) -> float:
    """Signed distance of (x, y) past the lap line along the start heading (m)."""
    return (x - line[L_OX]) * line[L_DX] + (y - line[L_OY]) * line[L_DY]


@njit(cache=True)
def advance_covered(lap: np.ndarray, s_now: float, length: float) -> None:
    """Add the signed arc from ``lap[A_S]`` to ``s_now`` (the shorter way round the loop of
    ``length`` metres) to ``lap[A_COVERED]``, then set ``lap[A_S] = s_now``."""
    delta_s = (s_now - lap[A_S] + length / 2) % length
    lap[A_COVERED] += delta_s - length / 2
    lap[A_S] = s_now


@njit(cache=True)
def planner_period(
    steer: float,
    speed: float,
    state: np.ndarray,
    steer_buf: np.ndarray,
    buf_head: np.ndarray,
    vehicle_params: np.ndarray,
    body_points: np.ndarray,
    occupied: np.ndarray,
    tracker_points: np.ndarray,
    tracker_arc: np.ndarray,
    tracker_index: np.ndarray,
    config: np.ndarray,
    int_config: np.ndarray,
    line: np.ndarray,
    lap: np.ndarray,
    counters: np.ndarray,
) -> int:
    """Hold (steer (rad), speed (m/s)) for one planner period; return the outcome code.

    Args:
        steer, speed: the planner command.
        state, steer_buf, buf_head, vehicle_params: the car
            (:func:`lmrace.core.vehicle.dynamics_step`), updated in place.
        body_points, occupied: collision test points (m) and grid
            (:func:`lmrace.core.collision.collides_at`).
        tracker_points, tracker_arc, tracker_index: the progress tracker's samples and
            its (1,) current index (:class:`lmrace.core.track.ProgressTracker`), the index
            updated in place.
        config, int_config, line: constants (:data:`CONFIG_FIELDS`,
            :data:`INT_CONFIG_FIELDS`, :data:`LINE_FIELDS`).
        lap, counters: the lap's state (:data:`LAP_FIELDS`, :data:`COUNTER_FIELDS`),
            updated in place.

    Returns:
        :data:`RUNNING`, :data:`CRASH` (``lap[A_LAP_TIME]`` = the time of the colliding
        step; progress not updated, the state may be non-finite) or :data:`COMPLETE`
        (``lap[A_LAP_TIME]`` = the interpolated finish time).
    """
    dt = config[C_DT]
    method = int_config[I_METHOD]
    status = RUNNING
    along = along_line(state[S_X], state[S_Y], line)
    for _ in range(int_config[I_SUBSTEPS]):
        prev_along = along
        dynamics_step(state, steer_buf, buf_head, steer, speed, vehicle_params, dt, method)
        crashed = collides_at(
            state[S_X], state[S_Y], state[S_YAW], body_points, occupied,
            config[C_RES], config[C_OX], config[C_OY],
        )  # fmt: skip
        counters[N_DYN] += 1
        t = counters[N_DYN] * dt
        if crashed:
            lap[A_LAP_TIME] = t
            return CRASH
        x = state[S_X]
        y = state[S_Y]
        along = along_line(x, y, line)
        if prev_along < 0.0 <= along and lap[A_COVERED] >= config[C_MIN_COVER]:
            lateral = -(x - line[L_OX]) * line[L_DY] + (y - line[L_OY]) * line[L_DX]
            if abs(lateral) <= line[L_HALF]:
                frac = -prev_along / (along - prev_along)
                lap[A_LAP_TIME] = t - dt + frac * dt
                status = COMPLETE
                break
    i, s_now = tracker_search(
        state[S_X], state[S_Y], tracker_index[0], int_config[I_HALF], tracker_points,
        tracker_arc, config[C_DS], config[C_LENGTH], config[C_LOST],
    )  # fmt: skip
    if i == TRACKER_LOST:
        counters[N_PENDING] = 1
    else:
        counters[N_PENDING] = 0
        tracker_index[0] = i
        advance_covered(lap, s_now, config[C_LENGTH])
    return status


@dataclass(frozen=True)
class PeriodArrays:
    """The constant arrays :func:`planner_period` takes for one car on one track.

    Attributes:
        config: (len(CONFIG_FIELDS),) float64.
        int_config: (len(INT_CONFIG_FIELDS),) int64.
    """

    config: np.ndarray
    int_config: np.ndarray

    @classmethod
    def build(
        cls,
        dt: float,
        substeps: int,
        integrator: int,
        resolution: float,
        origin: tuple[float, float],
        min_cover: float,
        tracker_ds: float,
        tracker_half: int,
        length: float,
        lost_distance: float,
    ) -> PeriodArrays:
        """Pack the constants (units as :data:`CONFIG_FIELDS`)."""
        config = np.empty(len(CONFIG_FIELDS))
        config[C_DT] = dt
        config[C_RES] = resolution
        config[C_OX], config[C_OY] = origin
        config[C_MIN_COVER] = min_cover
        config[C_DS] = tracker_ds
        config[C_LENGTH] = length
        config[C_LOST] = lost_distance
        int_config = np.array([substeps, integrator, tracker_half], dtype=np.int64)
        return cls(config, int_config)
