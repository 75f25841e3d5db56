"""What the end-to-end agent sees and how its action drives the car (pure numpy).

Shared by the training environment (:mod:`lmrace.core.rl.env`) and the racing planners
(:mod:`lmrace.core.planners.learned`), so a policy races exactly as it was trained.

**Observation** (the paper's, planners spec §4.1), a (stack * beams + 1,) float32 vector
in [0, 1]:

* every ``beam_stride``-th beam of the scan from beam 0 (paper: 20 beams, indices 0, 54,
  ..., 1026, i.e. -2.35 to +2.12 rad: asymmetric, as the author's), each range divided by
  ``range_scale`` (10 m) and clipped to [0, 1]; a NaN range (no valid return) counts as 0;
* the ``stack`` newest such scans, newest first (paper: 2); at an episode start the stack
  holds copies of the first scan;
* then the speed divided by ``speed_scale`` (8 m/s), clipped to [0, 1].

**Action** a in [-1, 1]^2 (tanh outputs) to a command (§4.2):

    steer = max_steer * a_0                                            (rad)
    speed = min_speed + (a_1 + 1) / 2 * (max_speed - min_speed)       (m/s)

With the paper's 0.4 rad and [1, 8] m/s this is v = 3.5 (a_1 + 1) + 1.

**Decisions**: a command is held for ``repeat`` planner periods, the stacked scans are
then ``repeat`` periods apart. lmrace's default is 3 (a decision every 0.12 s, 8.3 Hz);
the paper's is 1 (every 0.04 s, 25 Hz: ``env.action.repeat=1``). The paper author's later
training code acts at 10 Hz as well (planners spec §4.6). At 25 Hz (and, for some
training seeds, at 12.5 Hz) the trained TD3 actor turns the wheel one way then the other
from one decision to the next (its steering command changes many times as much per
planner period as the expert's), which drives the lateral acceleration far beyond the
expert's and crashes the car, above all on tracks it was not trained on; held three
periods, its commands are smoother and its laps finish (``benchmarks/bench_rl.py --laps``
races a policy beside the expert and prints both).

**Launch** (§4.2): while the measured speed is below ``launch_below`` (1 m/s), the car is
driven straight at ``launch_speed`` (2 m/s) without asking the policy; a car at rest gives
the network nothing to learn from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lmrace.core.planners.base import Action

OBS_DTYPE = np.float32
"""Observation dtype (Gymnasium's Box convention for SB3)."""


@dataclass(frozen=True)
class ObservationConfig:
    """The agent's observation (module docstring); defaults are the paper's."""

    beams: int = 20
    """Beams kept per scan (-)."""
    beam_stride: int = 54
    """Keep every this-many-th beam from beam 0 (-)."""
    range_scale: float = 10.0
    """Ranges are divided by this and clipped to [0, 1] (m)."""
    stack: int = 2
    """Scans stacked, newest first (-)."""
    speed_scale: float = 8.0
    """The speed is divided by this and clipped to [0, 1] (m/s)."""

    def __post_init__(self) -> None:
        problems = []
        if self.beams < 1 or self.beam_stride < 1 or self.stack < 1:
            problems.append("beams, beam_stride and stack must be >= 1")
        if not (self.range_scale > 0 and self.speed_scale > 0):
            problems.append("range_scale and speed_scale must be > 0")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def size(self) -> int:
        """Length of the observation vector (-)."""
        return self.stack * self.beams + 1

    def indices(self, num_beams: int) -> np.ndarray:
        """(beams,) indices of the kept beams in a scan of ``num_beams``.

        Raises:
            ValueError: the scan has too few beams for ``beams`` x ``beam_stride``.
        """
        last = (self.beams - 1) * self.beam_stride
        if last >= num_beams:
            raise ValueError(
                f"{self.beams} beams every {self.beam_stride} need at least {last + 1} beams "
                f"in the scan (the lidar has {num_beams})"
            )
        return np.arange(self.beams) * self.beam_stride


@dataclass(frozen=True)
class ActionConfig:
    """The action mapping and the launch rule (module docstring); defaults are the paper's."""

    max_steer: float = 0.4
    """Steering at a_0 = +-1 (rad)."""
    min_speed: float = 1.0
    """Speed command at a_1 = -1 (m/s)."""
    max_speed: float = 8.0
    """Speed command at a_1 = +1 (m/s)."""
    launch_below: float = 1.0
    """Below this measured speed the launch command replaces the policy (m/s)."""
    launch_speed: float = 2.0
    """Speed of the launch command, steering straight (m/s)."""
    repeat: int = 3
    """Planner periods a command is held (-): 3 decides every third period (8.3 Hz,
    lmrace's default, module docstring), 1 every period (the paper's 25 Hz)."""

    def __post_init__(self) -> None:
        if not (self.max_steer > 0 and 0 <= self.min_speed < self.max_speed):
            raise ValueError("max_steer > 0 and 0 <= min_speed < max_speed are required")
        if self.repeat < 1:
            raise ValueError("repeat must be >= 1")
        if self.launch_below < 0 or self.launch_speed < 0:
            raise ValueError("launch_below and launch_speed must be >= 0")

    @property
    def launch(self) -> Action:
        """The launch command."""
        return Action(0.0, float(self.launch_speed))


def scan_features(scan: np.ndarray, indices: np.ndarray, range_scale: float) -> np.ndarray:
    """Down-sampled, scaled ranges of one scan.

    Args:
        scan: (num_beams,) ranges (m); NaN counts as 0, +inf as the far end.
        indices: (beams,) kept beams (:meth:`ObservationConfig.indices`).
        range_scale: divisor of the ranges (m).

    Returns:
        (beams,) float64 in [0, 1].
    """
    picked = np.asarray(scan, dtype=np.float64)[indices] / range_scale
    return np.minimum(np.fmax(picked, 0.0), 1.0)  # fmax drops NaN: NaN -> 0


def scaled_speed(speed: float, speed_scale: float) -> float:
    """The speed entry of the observation: speed / speed_scale in [0, 1] (NaN -> 0)."""
    v = float(speed) / speed_scale
    return min(max(v, 0.0), 1.0) if v == v else 0.0


def to_command(action: np.ndarray, config: ActionConfig) -> Action:
    """The command of a normalised action (module docstring); a is clipped to [-1, 1]^2.

    Args:
        action: (2,) [a_steer, a_speed]; a non-finite entry counts as 0.
        config: the mapping.
    """
    a = np.asarray(action).reshape(2)
    a0, a1 = _unit(float(a[0])), _unit(float(a[1]))
    steer = config.max_steer * a0
    speed = config.min_speed + 0.5 * (a1 + 1.0) * (config.max_speed - config.min_speed)
    return Action(steer, speed)


def _unit(x: float) -> float:
    """``x`` clipped to [-1, 1]; NaN -> 0."""
    return min(max(x, -1.0), 1.0) if x == x else 0.0


def to_action(command: Action, config: ActionConfig) -> np.ndarray:
    """The normalised action of a command (the inverse of :func:`to_command`), clipped to
    [-1, 1]^2: (2,) float32."""
    a0 = command.steer / config.max_steer
    a1 = 2.0 * (command.speed - config.min_speed) / (config.max_speed - config.min_speed) - 1.0
    return np.clip(np.array([a0, a1]), -1.0, 1.0).astype(OBS_DTYPE)


class ObservationBuilder:
    """Keeps the scan stack of one episode and builds observations from raw scans.

    The observation is laid out as in the module docstring: ``stack`` blocks of ``beams``
    scan features, newest first, then the scaled speed.

    Args:
        config: the observation settings.
        num_beams: beams of the scans it will receive.
    """

    def __init__(self, config: ObservationConfig, num_beams: int) -> None:
        self.config = config
        self.indices = config.indices(num_beams)
        self._obs = np.zeros(config.size, dtype=OBS_DTYPE)
        self._fresh = True

    def reset(self) -> None:
        """Forget the stack (the next scan fills it)."""
        self._fresh = True

    def __call__(self, scan: np.ndarray, speed: float) -> np.ndarray:
        """Push ``scan`` and return the observation with ``speed``: (size,) float32, a new
        array."""
        cfg = self.config
        obs, n = self._obs, cfg.beams
        features = scan_features(scan, self.indices, cfg.range_scale)
        if self._fresh:
            obs[: cfg.stack * n] = np.tile(features, cfg.stack)
            self._fresh = False
        else:
            obs[n : cfg.stack * n] = obs[: (cfg.stack - 1) * n]  # age the stack (memmove)
            obs[:n] = features
        obs[-1] = scaled_speed(speed, cfg.speed_scale)
        return obs.copy()
