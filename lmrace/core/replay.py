"""Open-loop replay: a command log through the vehicle model, with the body's collisions.

A command log is a CSV with a header naming at least ``steer_cmd`` (rad) and ``speed_cmd``
(m/s); other columns (``k``, ``t``, ...) are ignored. Row k is the command of planner step
k, held for ``substeps`` dynamics steps, so a log has exactly one row per planner step (a
lap trace written by ``lmrace race`` is one). The output has one row per dynamics step:
:data:`REPLAY_COLUMNS`, row 0 the start state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lmrace.core.collision import CollisionChecker
from lmrace.core.config import RunConfig
from lmrace.core.grid import OccupancyGrid
from lmrace.core.vehicle import S_X, S_Y, S_YAW, replay
from lmrace.errors import LmraceError

REPLAY_COLUMNS = ("step", "t", "x", "y", "delta", "v", "yaw", "yaw_rate", "beta", "collision")
"""Columns of a replay trace (SI units; ``collision`` 1 where the body touches a wall)."""


def read_commands(path: Path) -> np.ndarray:
    """Read a command log into a (K, 2) array [steer_cmd, speed_cmd].

    Raises:
        LmraceError: unreadable file, no ``steer_cmd``/``speed_cmd`` columns, a row of the
            wrong width, a non-numeric or non-finite value, no rows.
    """
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise LmraceError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise LmraceError(f"{path}: not a UTF-8 text file") from None
    if not lines:
        raise LmraceError(f"{path}: empty file")
    header = [h.strip() for h in lines[0].split(",")]
    try:
        i_steer, i_speed = header.index("steer_cmd"), header.index("speed_cmd")
    except ValueError:
        raise LmraceError(f"{path}: header must name steer_cmd and speed_cmd columns") from None
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) != len(header):
            raise LmraceError(f"{path}: row {n} has {len(parts)} columns, expected {len(header)}")
        try:
            steer, speed = float(parts[i_steer]), float(parts[i_speed])
        except ValueError:
            raise LmraceError(f"{path}: row {n} is not numeric") from None
        if not (np.isfinite(steer) and np.isfinite(speed)):
            raise LmraceError(f"{path}: row {n} holds NaN or inf")
        rows.append((steer, speed))
    if not rows:
        raise LmraceError(f"{path}: no commands")
    return np.array(rows)


def replay_with_walls(
    commands: np.ndarray,
    start_pose: np.ndarray,
    config: RunConfig,
    grid: OccupancyGrid,
    stop_at_wall: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Replay ``commands`` from rest at ``start_pose`` and test every state for collision.

    Args:
        commands: (K, 2) [steer_cmd, speed_cmd] per planner step.
        start_pose: (3,) x, y (m), yaw (rad).
        config: vehicle and simulator sections (dt, substeps, integrator, body).
        grid: the occupancy grid.
        stop_at_wall: end the trace at the first colliding state.

    Returns:
        (states (n, 7), collision (n,) int 0/1), n = K * substeps + 1 or fewer.
    """
    sim = config.simulator
    states = replay(commands, start_pose, config.vehicle, sim.dt, sim.substeps, sim.integrator)
    checker = CollisionChecker(grid, config.vehicle.length, config.vehicle.width, sim.edge_points)
    collision = np.zeros(states.shape[0], dtype=int)
    for i in range(1, states.shape[0]):
        collision[i] = int(checker.check(states[i, [S_X, S_Y, S_YAW]]))
    if stop_at_wall and collision.any():
        n = int(np.argmax(collision)) + 1
        states, collision = states[:n], collision[:n]
    return states, collision


def replay_csv_text(states: np.ndarray, collision: np.ndarray, dt: float) -> str:
    """The replay trace as CSV text (:data:`REPLAY_COLUMNS`; floats by ``repr``)."""
    lines = [",".join(REPLAY_COLUMNS)]
    for i, (row, hit) in enumerate(zip(states, collision, strict=True)):
        x, y, delta, v, yaw, r, beta = row
        values = ",".join(repr(float(q)) for q in (x, y, delta, v, yaw, r, beta))
        lines.append(f"{i},{i * dt:.10g},{values},{int(hit)}")
    return "\n".join(lines) + "\n"
