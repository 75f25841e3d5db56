"""Rewards of the racing environment: trajectory-aided learning (TAL) and progress.

**TAL** (Evans et al., "Trajectory-aided deep reinforcement learning for high-speed
autonomous racing"; planners spec §4.5). An expert planner with privileged access to the
map and the true pose (by default ``global-two-stage``, pure pursuit on the optimal
raceline, built through the planner registry) says what it would command in the state
where the agent chose its command (delta, v); the agent is paid for agreeing::

    r_t = beta_c * max(1 - |delta_pp - delta| / s_delta - |v_pp - v| / s_v, 0)

with beta_c = 0.2 and (s_delta, s_v) = (0.8 rad, 2 m/s) [the article's code; the author's
later code uses 4 m/s]; +1 instead when the step finishes the lap, -1 when it crashes.
Copying the expert earns 0.2 a step, a command off by more than the scales earns 0.

**Progress** (the author's comparison reward): ``progress_scale`` times the lap fraction
covered in the step (100 per lap), with the same finish and crash terms.

Every reward is a callable ``reward(before, command, step) -> (r, terms)``: ``before`` is
the observation *with the true pose* of the state the command was chosen in, ``step`` the
simulator's :class:`~lmrace.core.simulator.Step`; ``terms`` names the parts (for ``info``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

from lmrace.core.config import RunConfig, load_run_config
from lmrace.core.planners.base import Action, MapObservation, Planner, build_planner

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit
    from lmrace.core.simulator import Step


@dataclass(frozen=True)
class RewardConfig:
    """Which reward, its scales and the TAL expert; defaults are the paper's."""

    kind: Literal["tal", "progress"] = "tal"
    """TAL against the expert, or progress along the centre line."""
    beta: float = 0.2
    """beta_c: the TAL reward for copying the expert (-)."""
    steer_scale: float = 0.8
    """s_delta: a steering difference that alone zeroes the TAL reward (rad)."""
    speed_scale: float = 2.0
    """s_v: a speed difference that alone zeroes the TAL reward (m/s; author's later code: 4)."""
    finish: float = 1.0
    """Reward of the step that finishes the lap (-)."""
    crash: float = -1.0
    """Reward of the step that crashes (-)."""
    progress_scale: float = 100.0
    """Progress reward per lap covered (-)."""
    expert: str = "global-two-stage"
    """Registry name of the TAL expert (it gets the track, the grid and the true pose)."""
    expert_set: tuple[str, ...] = ("offset_gain=1.5", "steer_cap_accel=0")
    """Parameters of the expert as ``key=value`` (its planner section), e.g. ``mu=0.9``.
    The default lengthens the pursuit lookahead to 1.5 x the car's distance from the
    raceline, so the expert steers back to it from anywhere an exploring agent drives (the
    plain lookahead circle misses a raceline farther away than 0.6 + 0.0875 v m), and
    turns the global planner's steering speed cap off: steering back from far off the
    line, the capped expert would ask for a crawl, and the reward would teach it (the
    agents of ``lmrace reproduce`` were trained and selected with this expert)."""

    def __post_init__(self) -> None:
        if not (self.steer_scale > 0 and self.speed_scale > 0):
            raise ValueError("steer_scale and speed_scale must be > 0")
        if self.beta < 0 or self.progress_scale < 0:
            raise ValueError("beta and progress_scale must be >= 0")


def tal_reward(
    command: Action, expert: Action, beta: float, steer_scale: float, speed_scale: float
) -> float:
    """The TAL shaping term (module docstring) of ``command`` against ``expert``'s.

    Args:
        command: the agent's (steer rad, speed m/s).
        expert: the expert's command in the same state.
        beta: beta_c (-).
        steer_scale, speed_scale: s_delta (rad) and s_v (m/s).
    """
    miss = abs(expert.steer - command.steer) / steer_scale
    miss += abs(expert.speed - command.speed) / speed_scale
    return beta * max(1.0 - miss, 0.0)


def terminal_reward(status: str, config: RewardConfig) -> float | None:
    """The reward of a finishing or crashing step, ``None`` for any other step."""
    if status == "complete":
        return config.finish
    if status == "crash":
        return config.crash
    return None


class RewardFunction(Protocol):
    """``reward(before, command, step) -> (r, terms)`` (module docstring)."""

    def reset(self, covered: float = 0.0) -> None:
        """Called at every episode start, with the distance the car has covered (m)."""

    def __call__(
        self, before: MapObservation, command: Action, step: Step
    ) -> tuple[float, dict[str, float]]: ...


class TALReward:
    """TAL against ``expert`` (a planner that receives the true pose).

    Args:
        config: the scales.
        expert: the expert planner; it is called once per step, in order, so a stateful
            planner (pure pursuit's nearest-point window) works as in a race.
    """

    def __init__(self, config: RewardConfig, expert: Planner) -> None:
        self.config = config
        self.expert = expert

    def reset(self, covered: float = 0.0) -> None:
        self.expert.reset()

    def __call__(
        self, before: MapObservation, command: Action, step: Step
    ) -> tuple[float, dict[str, float]]:
        cfg = self.config
        ref = self.expert.plan(before)
        terms = {"expert_steer": float(ref.steer), "expert_speed": float(ref.speed)}
        end = terminal_reward(step.status, cfg)
        if end is not None:
            return end, terms
        return tal_reward(command, ref, cfg.beta, cfg.steer_scale, cfg.speed_scale), terms


class ProgressReward:
    """``progress_scale`` x the lap fraction covered in the step, plus the terminal terms.

    Args:
        config: the scales.
        length: the lap length (m).
    """

    def __init__(self, config: RewardConfig, length: float) -> None:
        self.config = config
        self.length = float(length)
        self._covered = 0.0

    def reset(self, covered: float = 0.0) -> None:
        self._covered = float(covered)

    def __call__(
        self, before: MapObservation, command: Action, step: Step
    ) -> tuple[float, dict[str, float]]:
        gain = step.info.covered - self._covered
        self._covered = step.info.covered
        terms = {"progress_m": float(gain)}
        end = terminal_reward(step.status, self.config)
        if end is not None:
            return end, terms
        return self.config.progress_scale * gain / self.length, terms


def expert_overrides(expert_set: Sequence[str]) -> list[str]:
    """``key=value`` expert parameters as ``planner.key=value`` overrides."""
    return [s if s.startswith("planner.") else f"planner.{s}" for s in expert_set]


def build_expert(config: RewardConfig, circuit: Circuit, run: RunConfig) -> Planner:
    """The TAL expert, built through the registry with the track and the grid.

    Its vehicle, simulator and lidar sections are the environment's (``run``); its planner
    section is its registry defaults with :attr:`RewardConfig.expert_set` on top.

    Raises:
        UnknownPlannerError, ConfigError: a bad expert name or parameter.
    """
    from lmrace.core.planners.registry import planner_spec

    spec = planner_spec(config.expert)
    own = load_run_config(
        spec.config_cls, None, expert_overrides(config.expert_set), planner_name=spec.name
    )
    cfg = dataclasses.replace(own, vehicle=run.vehicle, simulator=run.simulator, lidar=run.lidar)
    return build_planner(spec, cfg, track=circuit.track, grid=circuit.grid)


def make_reward(config: RewardConfig, circuit: Circuit, run: RunConfig) -> RewardFunction:
    """The reward ``config`` selects, for ``circuit``."""
    if config.kind == "tal":
        return TALReward(config, build_expert(config, circuit, run))
    return ProgressReward(config, circuit.track.length)
