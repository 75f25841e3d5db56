"""From plans to commands: the MPCC planners' shared driver (command, fallbacks, counters).

:class:`MpccDriver` is what ``global-mpcc`` and ``local-mpcc`` (:mod:`lmrace.core.planners.mpcc`)
share around :class:`~lmrace.core.mpcc.solver.Mpcc`:

* **The command** (:meth:`MpccDriver.command`). The steering is the first planned δ_0
  plus a compensation m̂ of the model's error: the plan's model is the kinematic bicycle,
  whose yaw rate is v tan δ / L, while the simulated car (a dynamic single-track model
  with load transfer) turns ~15-20 % less than that in steady cornering and several
  times more when it brakes while steering. With r the measured yaw rate,
  m = δ_cmd,prev - atan(L r / v) is how much more steering the car took than the
  kinematic model says; m̂ is m low-passed (m̂ ← m̂ + β (m - m̂), bounded), so the car's
  kinematic steering follows the plan (δ_cmd = δ_0 + m̂: in a steady understeer of ratio
  c, δ_cmd → δ_0 / c). A proportional feedback on δ_0 - atan(L r / v) instead closes a
  loop around the delayed, rate-limited steering actuator and, at a useful gain, settles
  into a limit cycle of about 0.2 s. The speed is the set-point that makes the car's
  proportional speed loop (gains from the vehicle's parameters) reach the planned v_0
  within one period
  (:func:`~lmrace.core.mpcc.model.speed_command`; ``speed_loop="direct"`` sends v_0 itself,
  as the author did).
* **Failures** are results, counted per lap in :meth:`MpccDriver.stats`: a step whose QP
  fails
  (``qp_failures``; "solved inaccurate" passes and is counted as ``qp_inaccurate``) applies
  the last good plan's next input (``fallback_previous``, while it lasts), else a slow
  pure-pursuit command on the reference (``fallback_slow``; ``fallbacks`` is their sum),
  and the next step starts cold from the reference (``cold_starts`` counts every cold
  start, one per lap included). ``slack_steps`` counts the steps whose plan needed the
  track's slack (more than :data:`SLACK_REPORT` outside the margin somewhere on the
  horizon). :meth:`MpccDriver.metrics` reports the ADMM iterations per QP of the lap
  (``qp_iterations_mean``, ``_p99``, ``_max``).
* **Snapshots** (:class:`MpccPlan`): the plan of every step, for figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from lmrace.core.config import PlannerConfig, VehicleParams
from lmrace.core.control import pure_pursuit_steer
from lmrace.core.localmap import LocalMap, to_vehicle_frame
from lmrace.core.mpcc.model import SPEED, STEER, S
from lmrace.core.mpcc.model import speed_command as invert_speed_loop
from lmrace.core.mpcc.params import MpccParams
from lmrace.core.mpcc.reference import Reference
from lmrace.core.mpcc.solver import Mpcc, MpccSolution
from lmrace.core.planners.base import Action, ScanObservation
from lmrace.core.planners.pose import LocalisationSnapshot
from lmrace.core.timing import Timers
from lmrace.core.vehicle import KP_FACTOR_MOVING

SLACK_REPORT = 0.01
"""Track slack above which a step counts in ``slack_steps`` (m)."""
ITERATION_METRICS = ("qp_iterations_mean", "qp_iterations_p99", "qp_iterations_max")
"""The per-lap metrics of the ADMM iterations per QP."""
ITERATION_PERCENTILE = 99
"""Percentile of ``qp_iterations_p99``."""


@dataclass(frozen=True)
class MpccDriverConfig(MpccParams, PlannerConfig):
    """What both MPCC planners share: :class:`~lmrace.core.mpcc.MpccParams` and the driver's
    command and fallback settings (module docstring)."""

    speed_loop: Literal["invert", "direct"] = "invert"
    """``invert``: command the set-point that brings the car's speed loop to the planned
    speed in one period; ``direct``: command the planned speed itself (the author's)."""
    steer_compensation: float = 0.3
    """Gain β of the steering compensation's filter per planner step (0: off, the
    author's): the command is δ_0 + m̂, with m̂ ← m̂ + β (δ_cmd,prev - atan(L r / v) - m̂)
    the low-passed difference between the last command and the kinematic steering of the
    measured yaw rate r (module docstring) (-)."""
    steer_compensation_max: float = 0.2
    """Bound of |m̂| (rad)."""
    fallback_speed: float = 2.0
    """Speed of the slow fallback command (m/s)."""
    fallback_lookahead: float = 1.0
    """Lookahead of the slow fallback's pure pursuit on the reference (m)."""

    def __post_init__(self) -> None:
        problems = self.check()
        if not self.fallback_speed > 0 or not self.fallback_lookahead > 0:
            problems.append("fallback_speed and fallback_lookahead must be > 0")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True, eq=False)
class MpccPlan:
    """One step's plan, for figures and tests (:meth:`MpccDriver.snapshot`).

    Attributes:
        states: (N + 1, 4) predicted [X, Y, ψ, s] in the planning frame (map frame for
            ``global-mpcc``, vehicle frame for ``local-mpcc``).
        inputs: (N, 3) planned [δ, v, p].
        pose: (3,) the car's pose in the planning frame.
        reference: the reference the plan followed.
        source: ``mpcc``, ``previous`` or ``slow`` (what was commanded).
        status: the solver's status.
        dt: stage length (s).
        map_view: the local map (``local-mpcc``); None for ``global-mpcc``.
        localisation: the particle filter after this step (``global-mpcc`` with
            ``localisation: pf``), else None.
    """

    states: np.ndarray
    inputs: np.ndarray
    pose: np.ndarray
    reference: Reference
    source: str
    status: str
    dt: float
    map_view: LocalMap | None = None
    localisation: LocalisationSnapshot | None = None

    @property
    def path(self) -> np.ndarray:
        """(N + 1, 2) planned positions in the vehicle frame (m)."""
        return to_vehicle_frame(self.states[:, :2], self.pose)

    @property
    def speeds(self) -> np.ndarray:
        """(N + 1,) planned speed at each planned position (m/s)."""
        v = self.inputs[:, SPEED]
        return np.append(v, v[-1])

    @property
    def planned_time(self) -> float:
        """Length of the horizon (s)."""
        return self.dt * self.inputs.shape[0]

    @property
    def local_map(self) -> LocalMap:
        """The local map, or the reference around the horizon as one (vehicle frame)."""
        if self.map_view is not None:
            return self.map_view
        s = np.linspace(self.states[0, S] - 1.0, self.states[-1, S] + 1.0, 40)
        smp = self.reference.sample(s)
        normal = smp.normal
        centre = to_vehicle_frame(smp.point, self.pose)
        yaw = self.pose[2]
        rot = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]])
        left = to_vehicle_frame(smp.point + normal * smp.widths[:, 1:], self.pose)
        right = to_vehicle_frame(smp.point - normal * smp.widths[:, :1], self.pose)
        return LocalMap(
            centre=centre,
            widths=smp.widths,
            normals=normal @ rot.T,
            s=s - s[0],
            long_boundary=left,
            short_boundary=right,
            long_side="left",
        )


class MpccDriver:
    """The command, fallback chain, counters and snapshot of an MPCC planner (module doc)."""

    COUNTERS: ClassVar[tuple[str, ...]] = (
        "qp_failures",
        "qp_inaccurate",
        "cold_starts",
        "fallbacks",
        "fallback_previous",
        "fallback_slow",
        "slack_steps",
    )

    def __init__(
        self, config: MpccDriverConfig, vehicle: VehicleParams, period: float, timers: Timers
    ) -> None:
        self.config = config
        self.period = float(period)
        self.timers = timers
        self.mpcc = Mpcc(config)
        self.gain_up = KP_FACTOR_MOVING * vehicle.a_max / vehicle.v_max
        self.gain_down = KP_FACTOR_MOVING * vehicle.a_max / -vehicle.v_min
        self.command_max = float(vehicle.v_max)
        self.steer_max = min(config.max_steer, vehicle.s_max)

    def reset(self) -> None:
        """Forget the lap: counters, the plans and the solver's warm start."""
        self.mpcc.reset()
        self.counts = dict.fromkeys(self.COUNTERS, 0)
        self._good: MpccSolution | None = None
        self._age = 0
        self._cold = True
        self._plan: MpccPlan | None = None
        self._mismatch = 0.0
        self._iterations: list[int] = []

    def stats(self) -> dict[str, int]:
        return dict(self.counts)

    def metrics(self) -> dict[str, float]:
        """Per-lap float metrics for ``laps.csv``: ADMM iterations per QP (mean, p99, max)."""
        its = np.asarray(self._iterations, dtype=float)
        if its.size == 0:
            return dict.fromkeys(ITERATION_METRICS, float("nan"))
        values = (its.mean(), np.percentile(its, ITERATION_PERCENTILE), its.max())
        return {name: float(v) for name, v in zip(ITERATION_METRICS, values, strict=True)}

    def snapshot(self) -> MpccPlan | None:
        """The plan of the last step (states, inputs, reference), for figures."""
        return self._plan

    def command(self, steer: float, speed_target: float, obs: ScanObservation) -> Action:
        """The action for a planned (δ_0, v_0) given the odometry of ``obs``."""
        speed = float(obs.speed)
        cfg = self.config
        if cfg.steer_compensation > 0 and speed > cfg.linearisation_speed:
            kinematic = math.atan(cfg.wheelbase * obs.yaw_rate / speed)
            self._mismatch += cfg.steer_compensation * (obs.steer_cmd - kinematic - self._mismatch)
            limit = cfg.steer_compensation_max
            self._mismatch = min(max(self._mismatch, -limit), limit)
        steer = float(np.clip(steer + self._mismatch, -self.steer_max, self.steer_max))
        target = float(np.clip(speed_target, 0.0, self.config.max_speed))
        if self.config.speed_loop == "invert":
            target = invert_speed_loop(
                max(speed, 0.0), target, self.period, self.gain_up, self.gain_down
            )
        return Action(steer, float(np.clip(target, 0.0, self.command_max)))

    def planned_steer(self, obs: ScanObservation) -> float:
        """δ_{-1} of the plan's steering-rate limit: the steering planned for the last step
        (the kinematic steering, before the compensation changed the command), or the last
        command less the compensation when there is no plan."""
        if self._good is not None:
            return float(self._good.inputs[self._age, STEER])
        return obs.steer_cmd - self._mismatch

    def _count(self, name: str) -> None:
        self.counts[name] += 1
        if name.startswith("fallback_"):
            self.counts["fallbacks"] += 1

    def _after_solve(self, sol: MpccSolution) -> bool:
        """Book-keeping of one solve; True when its plan is to be followed."""
        self._iterations.extend(sol.qp_iterations)
        if sol.cold:
            self._count("cold_starts")
        if not sol.ok:
            self._count("qp_failures")
            self._cold = True
            return False
        if sol.inaccurate:
            self._count("qp_inaccurate")
        if sol.track_slack.max(initial=0.0) > SLACK_REPORT:
            self._count("slack_steps")
        self._good, self._age, self._cold = sol, 0, False
        return True

    def _fallback(
        self, ref: Reference | None, pose: np.ndarray, s0: float, obs: ScanObservation
    ) -> tuple[Action, str]:
        """The last good plan's next input while it lasts, else a slow pursuit."""
        good = self._good
        if good is not None and self._age + 1 < good.inputs.shape[0]:
            self._age += 1
            self._count("fallback_previous")
            u = good.inputs[self._age]
            return self.command(u[STEER], u[SPEED], obs), "previous"
        self._count("fallback_slow")
        self._good = None
        steer = 0.0
        if ref is not None:
            point = ref.sample(np.array([s0 + self.config.fallback_lookahead])).point[0]
            steer = pure_pursuit_steer(pose, point, self.config.wheelbase)
        return self.command(steer, self.config.fallback_speed, obs), "slow"

    def _record(
        self, sol: MpccSolution, pose: np.ndarray, ref: Reference, source: str,
        local_map: LocalMap | None = None, localisation: LocalisationSnapshot | None = None,
    ) -> None:  # fmt: skip
        self._plan = MpccPlan(
            states=sol.states,
            inputs=sol.inputs,
            pose=pose,
            reference=ref,
            source=source,
            status=sol.status,
            dt=self.config.dt,
            map_view=local_map,
            localisation=localisation,
        )
