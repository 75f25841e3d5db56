"""``check_planner``: the planner contract, tested (in the spirit of Gymnasium's env checker).

:func:`check_planner` builds a planner from its registry entry and checks, in order:

1. **The entry.** ``config_cls`` is a frozen :class:`PlannerConfig` dataclass whose defaults
   construct; ``planner_cls`` declares ``needs_map`` as a bool; the factory builds an
   instance of ``planner_cls`` that satisfies the :class:`Planner` protocol.
2. **What it may see.** A mapless planner is built from a context without the track or the
   grid (asking for them raises :class:`MapAccessError`), so building it proves it does
   not need them; it then receives only :class:`ScanObservation` (no pose).
3. **Actions.** On ordinary, empty, cluttered, NaN- and inf-holding scans at several speeds,
   ``plan`` returns an :class:`Action` of finite floats with |steer| within the car's
   steering limit and a speed in [0, v_max of the car]; it does not change the (read-only)
   scan; ``stats`` returns a dict of integer counters.
4. **Determinism and laps.** Two planners built alike give the same actions on the same
   observation sequence (scans taken along the circuit's centre line), and ``reset`` makes
   a planner repeat its first lap's actions.

Every problem found is collected; :class:`PlannerCheckError` lists them all.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.config import PlannerConfig, RunConfig, load_run_config
from lmrace.core.planners.base import (
    Action,
    MapObservation,
    Planner,
    PlannerSpec,
    ScanObservation,
    build_planner,
)
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit

SPEEDS = (0.0, 3.0, 8.0)
"""Measured speeds the actions are checked at (m/s)."""
SEQUENCE_STEPS = 8
"""Length of the observation sequence of the determinism checks."""
SEQUENCE_SPEED = 3.0
"""Speed of the car along the centre line in that sequence (m/s)."""
CHECK_SEED = 20261216
"""Seed of the random scans."""


class PlannerCheckError(LmraceError):
    """A planner breaks its contract; the message lists every problem found."""

    def __init__(self, name: str, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__(f"planner '{name}': " + "; ".join(self.problems))


def _scans(n: int, max_range: float, rng: np.random.Generator) -> list[np.ndarray]:
    """Scans a planner must survive: random, open, close walls, NaN and inf holes."""
    scans = [
        rng.uniform(0.5, max_range, n),
        np.full(n, max_range),
        np.full(n, 0.2),
        np.where(rng.random(n) < 0.1, np.nan, rng.uniform(0.5, 5.0, n)),
        np.where(rng.random(n) < 0.1, np.inf, rng.uniform(0.5, 5.0, n)),
    ]
    for scan in scans:
        scan.flags.writeable = False
    return scans


def _observation(
    spec: PlannerSpec, scan: np.ndarray, speed: float, pose: np.ndarray | None
) -> ScanObservation:
    if spec.needs_map:
        return MapObservation(scan=scan, speed=speed, pose=pose)
    return ScanObservation(scan=scan, speed=speed)


def _drive_sequence(spec: PlannerSpec, circuit: Circuit, config: RunConfig) -> list:
    """Observations along the centre line from the start, one planner period apart at 3 m/s."""
    from lmrace.core.lidar import ScanSimulator

    scanner = ScanSimulator(circuit.grid, config.lidar)
    step = SEQUENCE_SPEED * config.simulator.dt * config.simulator.substeps
    out = []
    for k in range(SEQUENCE_STEPS):
        pose = circuit.track.pose_at(k * step)
        scan = scanner.scan(pose)
        scan.flags.writeable = False
        out.append(_observation(spec, scan, SEQUENCE_SPEED, pose))
    return out


def _action_problems(action: object, config: RunConfig) -> list[str]:
    if not isinstance(action, Action):
        return [f"plan returned {type(action).__name__}, not an Action"]
    problems = []
    if not (isinstance(action.steer, float) and isinstance(action.speed, float)):
        problems.append("Action fields must be Python floats")
    if not (math.isfinite(action.steer) and math.isfinite(action.speed)):
        problems.append(f"non-finite action {action}")
    elif abs(action.steer) > config.vehicle.s_max + 1e-9:
        problems.append(f"|steer| {abs(action.steer):.3f} above the steering limit")
    elif not -1e-9 <= action.speed <= config.vehicle.v_max:
        problems.append(f"speed {action.speed:.3f} outside [0, {config.vehicle.v_max:g}]")
    return problems


def check_planner(
    spec: PlannerSpec,
    circuit: Circuit,
    config: RunConfig | None = None,
) -> None:
    """Check ``spec`` against the planner contract (module docstring).

    Args:
        spec: the registry entry.
        circuit: a track for map-based planners (its start pose is the observation's pose).
        config: the run configuration (default: the planner's defaults).

    Raises:
        PlannerCheckError: listing every problem found.
    """
    problems: list[str] = []
    config_cls = spec.config_cls
    if not (dataclasses.is_dataclass(config_cls) and issubclass(config_cls, PlannerConfig)):
        raise PlannerCheckError(spec.name, ["config_cls must be a PlannerConfig dataclass"])
    if not spec.config_cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        problems.append("config_cls must be a frozen dataclass")
    if not isinstance(getattr(spec.planner_cls, "needs_map", None), bool):
        problems.append("planner_cls must declare needs_map: ClassVar[bool]")
    config = config or load_run_config(spec.config_cls, planner_name=spec.name)

    def build() -> Planner:
        return build_planner(spec, config, track=circuit.track, grid=circuit.grid)

    try:
        planner = build()
    except Exception as exc:
        raise PlannerCheckError(spec.name, [*problems, f"cannot be built: {exc}"]) from exc
    if not isinstance(planner, spec.planner_cls):
        problems.append(f"the factory built a {type(planner).__name__}, not a planner_cls")
    if not isinstance(planner, Planner):
        problems.append("does not implement reset, plan and stats")
        raise PlannerCheckError(spec.name, problems)

    pose = circuit.track.start_pose if spec.needs_map else None
    rng = np.random.default_rng(CHECK_SEED)
    scans = _scans(config.lidar.num_beams, config.lidar.max_range, rng)
    planner.reset()
    for scan in scans:
        for speed in SPEEDS:
            try:
                action = planner.plan(_observation(spec, scan, speed, pose))
            except Exception as exc:  # the contract: plan never raises on a valid observation
                problems.append(f"plan raised {type(exc).__name__}: {exc}")
                break
            problems += _action_problems(action, config)
    stats = planner.stats()
    if not (isinstance(stats, dict) and all(isinstance(v, int) for v in stats.values())):
        problems.append("stats() must return a dict of int counters")

    sequence = _drive_sequence(spec, circuit, config)
    try:
        first, second = build(), build()
        first.reset()
        second.reset()
        run_a = [first.plan(o) for o in sequence]
        run_b = [second.plan(o) for o in sequence]
        first.reset()
        run_c = [first.plan(o) for o in sequence]
    except Exception as exc:
        problems.append(f"determinism check raised {type(exc).__name__}: {exc}")
    else:
        if run_a != run_b:
            problems.append("two planners built alike disagree on the same observations")
        if run_a != run_c:
            problems.append("reset() does not make the next lap repeat the first")
    if problems:
        raise PlannerCheckError(spec.name, sorted(set(problems), key=problems.index))
