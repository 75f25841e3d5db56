"""Choosing the policy to keep: deterministic evaluation laps on the training track.

An off-policy agent's last policy is a random draw from a noisy sequence: the author raced
the actor of the last completed training episode. ``lmrace train`` instead races, every
``every`` environment steps (default 2,500) and at the end, ``laps`` (10) deterministic
laps on the training track from fixed starts spread evenly along it, and keeps the best
policy: the most laps finished, then the shortest mean lap time, then the most distance
covered. The test tracks are never seen. The evaluation uses its own environment and
seeds, so it changes nothing in the training itself: with ``every = 0`` (the paper's
choice) the same run keeps its final policy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SelectionConfig:
    """When and how the kept policy is chosen (module docstring)."""

    every: int = 2500
    """Environment steps between evaluations; 0 keeps the final policy (the paper's)."""
    laps: int = 10
    """Deterministic evaluation laps per evaluation (-). A policy that is still learning
    finishes a lap or crashes on a detail (the scan noise, the start), so each evaluation
    estimates a probability; ten laps halve the variance of five, and the best of many
    five-lap scores is mostly luck."""
    seed: int = 0
    """Seed of the evaluation laps' scan noise (lap k uses seed + k)."""

    def __post_init__(self) -> None:
        if self.every < 0 or self.laps < 1:
            raise ValueError("every must be >= 0 and laps >= 1")


@dataclass(frozen=True)
class Evaluation:
    """The evaluation laps of the policy after ``step`` environment steps.

    Attributes:
        step: environment steps trained.
        statuses: per lap, ``complete``, ``crash`` or ``timeout``.
        lap_times: per lap, the lap time (s); NaN unless complete.
        covered: per lap, the centre-line distance covered (m).
    """

    step: int
    statuses: tuple[str, ...]
    lap_times: tuple[float, ...]
    covered: tuple[float, ...]

    @property
    def completed(self) -> int:
        """Laps finished."""
        return self.statuses.count("complete")

    @property
    def mean_lap_time(self) -> float:
        """Mean time of the finished laps (s); NaN when none finished."""
        done = [t for t, s in zip(self.lap_times, self.statuses, strict=True) if s == "complete"]
        return float(np.mean(done)) if done else math.nan

    def score(self) -> tuple[int, float, float]:
        """Sort key, larger is better: laps finished, minus the mean lap time, covered."""
        time = self.mean_lap_time
        return (self.completed, -time if self.completed else 0.0, float(np.mean(self.covered)))

    def record(self) -> dict[str, object]:
        """A plain dict for ``run.yaml``."""
        return {
            "step": self.step,
            "completed": self.completed,
            "mean_lap_time_s": None if math.isnan(self.mean_lap_time) else self.mean_lap_time,
            "statuses": list(self.statuses),
        }


def evaluation_starts(length: float, laps: int) -> np.ndarray:
    """(laps,) start arc lengths spread evenly along the lap: (k + 1/2) L / laps (m)."""
    return (np.arange(laps) + 0.5) * (length / laps)


def evaluate(env, act: Callable[[np.ndarray], np.ndarray], step: int, config: SelectionConfig):
    """Race ``config.laps`` episodes of ``env`` with the deterministic policy ``act``.

    Args:
        env: a :class:`~lmrace.core.rl.env.RaceEnv` on the training track.
        act: observation -> action in [-1, 1]^2.
        step: environment steps trained (recorded).
        config: laps and seed.

    Returns:
        The :class:`Evaluation`.
    """
    statuses, times, covered = [], [], []
    starts = evaluation_starts(env.circuit.track.length, config.laps)
    for k, start in enumerate(starts):
        obs, _ = env.reset(seed=config.seed + k, options={"start_s": float(start)})
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs))
            if terminated or truncated:
                break
        statuses.append(str(info["status"]))
        times.append(float(info.get("lap_time", math.nan)))
        covered.append(float(info["covered"]))
    return Evaluation(step, tuple(statuses), tuple(times), tuple(covered))
