"""Planners ``td3`` and ``sac``: race a policy trained by ``lmrace train`` (end-to-end).

The paper's end-to-end baselines: a network maps the scan and the speed straight to a
command, with no map and no pose (``needs_map = False``). Every step:

1. **Launch**: below ``launch_below`` (1 m/s) the car is driven straight at
   ``launch_speed`` (2 m/s) without asking the network (the rule it was trained under);
2. **observation**: the scan is down-sampled, scaled and stacked with the previous ones,
   the speed appended (:mod:`lmrace.core.rl.spaces`);
3. **policy**: the deterministic action of the saved network (TD3's actor, SAC's
   tanh(mean)), in [-1, 1]^2, mapped to a steering angle and a speed, and held for
   ``repeat`` planner periods if it was trained so (the scans in between are not used);
4. **speed factor**: the policy's speed command times ``speed_factor`` (1 by default: the
   policy as trained), the aggressiveness knob of ``lmrace frontier``. The launch command
   is not scaled.

The observation and action settings come from the policy file itself, so the planner
races a policy exactly as it was trained; ``planner.model`` names the file. Loading needs
the ``rl`` extra (PyTorch and Stable-Baselines3); this module imports them only then.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from lmrace.core.config import PlannerConfig
from lmrace.core.planners.base import Action, PlannerContext, PlannerSpec, ScanObservation
from lmrace.core.rl.spaces import ObservationBuilder, to_command
from lmrace.core.timing import NULL_TIMERS, Timers
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from lmrace.core.rl.policy import LoadedPolicy


@dataclass(frozen=True)
class LearnedConfig(PlannerConfig):
    """Parameters of ``td3`` and ``sac``."""

    model: str | None = None
    """The policy file (``policy.zip`` of ``lmrace train``); required."""
    speed_factor: float = 1.0
    """Multiplies the policy's speed command (-, in (0.1, 1]; 1: the policy as trained):
    a gentler setting of the same policy, e.g. on a road with less grip."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"speed_factor": (0.1, 1.0)}
    """Sensible ranges (checked by the configuration loader)."""

    def __post_init__(self) -> None:
        if not 0.1 < self.speed_factor <= 1.0:
            raise ValueError(f"speed_factor must be in (0.1, 1], got {self.speed_factor!r}")


class ModelRequiredError(LmraceError):
    """A learned planner was built without ``planner.model``."""


class LearnedPlanner:
    """Races a saved policy from the scan and the speed (module docstring).

    Args:
        policy: the loaded policy (its observation and action settings included).
        num_beams: beams of the scans it will receive.
        timers: its "planning" section is the observation plus the network.
        speed_factor: multiplies the policy's speed command (-).
    """

    needs_map: ClassVar[bool] = False

    def __init__(
        self,
        policy: LoadedPolicy,
        num_beams: int,
        timers: Timers = NULL_TIMERS,
        speed_factor: float = 1.0,
    ):
        self.policy = policy
        self.timers = timers
        self.speed_factor = speed_factor
        self._observe = ObservationBuilder(policy.observation, num_beams)
        self._launch = policy.action.launch
        self.reset()

    def reset(self) -> None:
        self._observe.reset()
        self._held: Action | None = None
        self._age = 0

    def plan(self, obs: ScanObservation) -> Action:
        with self.timers.section("planning"):
            cfg = self.policy.action
            if not obs.speed >= cfg.launch_below:  # NaN launches too
                self._held = None
                return self._launch
            if self._held is not None and self._age < cfg.repeat:
                self._age += 1
                return self._held
            x = self._observe(obs.scan, obs.speed)
            command = to_command(self.policy.act(x), cfg)
            command = Action(command.steer, command.speed * self.speed_factor)
            self._held, self._age = command, 1
            return self._held

    def stats(self) -> dict[str, int]:
        return {}


def _factory(ctx: PlannerContext) -> LearnedPlanner:
    from lmrace.core.rl.policy import load_policy

    cfg: LearnedConfig = ctx.config.planner  # type: ignore[assignment]
    if not cfg.model:
        raise ModelRequiredError(
            f"planner '{ctx.name}' races a trained policy: give it with "
            f"--set planner.model=PATH (lmrace train --algo {ctx.name} writes one)"
        )
    policy = load_policy(cfg.model, algo=ctx.name)
    return LearnedPlanner(policy, ctx.config.lidar.num_beams, ctx.timers, cfg.speed_factor)


TD3_SPEC = PlannerSpec(
    name="td3",
    planner_cls=LearnedPlanner,
    config_cls=LearnedConfig,
    factory=_factory,
    summary="End-to-end TD3 policy (lmrace train), scan and speed only; needs planner.model",
)
SAC_SPEC = PlannerSpec(
    name="sac",
    planner_cls=LearnedPlanner,
    config_cls=LearnedConfig,
    factory=_factory,
    summary="End-to-end SAC policy (lmrace train), scan and speed only; needs planner.model",
)
