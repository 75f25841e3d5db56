"""``lmrace/Race-v0``: one F1TENTH car racing laps of a track, from its LiDAR and speed.

## Description

The car of :class:`lmrace.core.simulator.Simulator` (single-track dynamics at 100 Hz,
planner periods of 0.04 s, the policy deciding every third one, a 1080-beam LiDAR with
0.01 m noise) starts at rest on the centre line and must finish one lap without touching
a wall. The agent sees only what a mapless car
measures: the last scans, down-sampled, and its speed (the end-to-end baseline of Evans et
al., "High-performance Racing on Unmapped Tracks using Local Maps"). The reward, by
default, is trajectory-aided learning: agreement with an expert that knows the map and the
pose.

## Action Space

``Box(-1, 1, (2,), float32)``: a normalised [steering, speed] command
(:func:`lmrace.core.rl.spaces.to_command`).

| index | action | maps to (defaults) |
|-------|--------|--------------------|
| 0 | steering | 0.4 a_0 rad (positive left) |
| 1 | speed | 1 + 3.5 (a_1 + 1) m/s, in [1, 8] |

Actions outside the box are clipped.

## Observation Space

``Box(0, 1, (41,), float32)`` with the default :class:`~lmrace.core.rl.spaces.ObservationConfig`:

| index | observation | scale |
|-------|-------------|-------|
| 0-19 | newest scan, beams 0, 54, ..., 1026 (-2.35 to +2.12 rad) | range / 10 m, clipped |
| 20-39 | previous scan, same beams | range / 10 m, clipped |
| 40 | speed | speed / 8 m/s, clipped |

## Rewards

:mod:`lmrace.core.rl.rewards`: TAL (default) pays 0.2 per step for the command of the
expert (``global-two-stage``: pure pursuit on the minimum-curvature raceline, given the
true pose), falling linearly to 0 at a steering miss of 0.8 rad or a speed miss of 2 m/s;
or progress (100 per lap). Finishing the lap pays +1, crashing -1.

## Starting State

The car starts at rest on the centre line, heading along it, at an arc length drawn
uniformly from the lap (``self.np_random``), or at ``options={"start_s": s}``. Before the
first observation it is launched straight at 2 m/s until it drives faster than 1 m/s (the
paper's launch rule, which the racing planners apply too; the reward, and the expert, start
after it); the same launch takes over whenever the car is slower than that during an
episode, within the step that led there.

## Decisions

One ``step`` holds the command for ``action.repeat`` planner periods (default 3: a
decision every 0.12 s; the paper's 1, every 0.04 s, is ``action.repeat=1``, see
:mod:`lmrace.core.rl.spaces`); the observation is taken after the last one, and the
reward is the mean shaping reward of the held periods plus the finishing or crashing
reward. The racing planners hold their command for as many periods.

## Episode End

* ``terminated``: the car crashes (a footprint point on an occupied cell), or it finishes
  the lap (crosses its start line after covering half the lap).
* ``truncated``: the lap is still running at ``simulator.time_limit`` (250 s).

The terminal observation is a scan at the final pose (after a crash: the previous scans).

## Information

``info`` holds ``status`` (running, complete, crash, timeout), ``t`` (s), ``s``
(centre-line arc length, m), ``covered`` (centre-line distance since the start, m),
``start_s`` (m), ``steer`` and ``speed`` (the command applied), the reward's terms (TAL:
``expert_steer``, ``expert_speed``), and on a finished lap ``lap_time`` (s, interpolated).

## Arguments

| argument | default | meaning |
|----------|---------|---------|
| ``track`` | (required) | a track name (``maps_dirs``, then the bundled tracks) or a Circuit |
| ``config`` | ``RaceEnvConfig()`` | observation, action and reward settings |
| ``run_config`` | ``RunConfig()`` | the vehicle, simulator and lidar sections |
| ``maps_dirs`` | ``()`` | folders searched for a track name |
| ``render_mode`` | ``None`` | ``"rgb_array"``: the map with the path driven so far |

``gymnasium.make("lmrace/Race-v0", track="gbr")`` after ``import lmrace.core.rl.env``, or
``gymnasium.make("lmrace.core.rl.env:lmrace/Race-v0", track="gbr")`` in a fresh process.

## Version History

* v0: initial version.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from lmrace.core.config import RunConfig
from lmrace.core.planners.base import Action, MapObservation, ScanObservation
from lmrace.core.rl.rewards import RewardConfig, make_reward
from lmrace.core.rl.spaces import (
    OBS_DTYPE,
    ActionConfig,
    ObservationBuilder,
    ObservationConfig,
    to_command,
)
from lmrace.core.simulator import Simulator, Step
from lmrace.core.vehicle import S_V

if TYPE_CHECKING:
    from lmrace.core.maps import Circuit

ENV_ID = "lmrace/Race-v0"
"""The registered id."""
ENTRY_POINT = "lmrace.core.rl.env:RaceEnv"
"""Its entry point."""
RENDER_FPS = 25
"""Frames per second of a rendered episode: one frame per policy step at the default
25 Hz."""
PATH_RGB = (220, 40, 40)
"""Colour of the driven path in rendered frames."""
CAR_RGB = (30, 60, 220)
"""Colour of the car in rendered frames."""
WALL_GREY, FREE_GREY = 64, 255
"""Grey levels of occupied and free cells in rendered frames."""
CAR_HALF_PIXELS = 2
"""Half-size of the car's square in rendered frames (pixels)."""


@dataclass(frozen=True)
class RaceEnvConfig:
    """Observation, action and reward of the environment (defaults: the paper's)."""

    observation: ObservationConfig = field(default_factory=ObservationConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)


def resolve_track(track: str | Circuit, maps_dirs: Sequence[str | Path] = ()) -> Circuit:
    """A loaded circuit: ``track`` itself, or the track of that name in ``maps_dirs`` then
    the bundled tracks."""
    from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit, search_path

    if not isinstance(track, str):
        return track
    return load_circuit(find_track(track, search_path(maps_dirs, None, None, BUNDLED_MAPS_DIR)))


class RaceEnv(gym.Env[np.ndarray, np.ndarray]):
    """The racing environment; the module docstring is its specification."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        track: str | Circuit,
        config: RaceEnvConfig | None = None,
        run_config: RunConfig | None = None,
        maps_dirs: Sequence[str | Path] = (),
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of ['rgb_array']")
        self.render_mode = render_mode
        self.circuit = resolve_track(track, maps_dirs)
        self.config = config or RaceEnvConfig()
        self.run_config = run_config or RunConfig()
        self.sim = Simulator(self.circuit.track, self.circuit.grid, self.run_config)
        self._observe = ObservationBuilder(self.config.observation, self.run_config.lidar.num_beams)
        self._reward = make_reward(self.config.reward, self.circuit, self.run_config)
        size = self.config.observation.size
        self.observation_space = gym.spaces.Box(0.0, 1.0, (size,), dtype=OBS_DTYPE)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=OBS_DTYPE)
        self._scan_obs: ScanObservation | None = None
        self._last_obs: np.ndarray | None = None
        self._start_s = 0.0
        self._path: list[np.ndarray] = []

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        length = self.circuit.track.length
        if options and "start_s" in options:
            start_s = float(options["start_s"]) % length
        else:
            start_s = float(self.np_random.uniform(0.0, length))
        self._start_s = start_s
        self._scan_obs = self.sim.reset(start_s, self.np_random)
        self._observe.reset()
        self._path = [self.sim.pose[:2].copy()] if self.render_mode else []
        step = None
        while self._scan_obs.speed < self.config.action.launch_below:
            step, _, _ = self._advance(self.config.action.launch, rewarded=False)
            if step.status != "running":
                raise RuntimeError(
                    f"the episode ended ({step.status}) while launching the car: is "
                    "simulator.time_limit shorter than the launch?"
                )
        self._reward.reset(self.sim.covered)
        obs = self._observe(self._scan_obs.scan, self._scan_obs.speed)
        self._last_obs = obs
        info = self._info(step, self.config.action.launch, {}) if step else self._reset_info()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._scan_obs is None:
            raise RuntimeError("step() before reset(), or after the episode ended")
        cfg = self.config.action
        command = to_command(action, cfg)
        shaping: list[float] = []
        end = 0.0
        for _ in range(cfg.repeat):
            step, r, terms = self._advance(command)
            if step.status != "running":
                end = r
                break
            shaping.append(r)
            if step.obs.speed < cfg.launch_below:  # launch, then a new decision
                while step.status == "running" and step.obs.speed < cfg.launch_below:
                    step, r, _ = self._advance(cfg.launch)
                    if step.status != "running":
                        end = r
                        break
                    shaping.append(r)
                break
        reward = (sum(shaping) / len(shaping) if shaping else 0.0) + end
        terminated = step.status in ("complete", "crash")
        truncated = step.status == "timeout"
        if step.status == "running":
            obs = self._observe(step.obs.scan, step.obs.speed)
        else:
            obs = self._terminal_observation(step)
            self._scan_obs = None
        self._last_obs = obs
        return obs, float(reward), terminated, truncated, self._info(step, command, terms)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: (H, W, 3) uint8, the map (north up) with the path driven so far."""
        if self.render_mode != "rgb_array":
            return None
        grid = self.circuit.grid
        grey = np.where(grid.occupied, WALL_GREY, FREE_GREY).astype(np.uint8)
        frame = np.repeat(grey[::-1, :, None], 3, axis=2)
        h, w = grid.shape
        rows, cols, inside = grid.world_to_cell(np.array(self._path).reshape(-1, 2))
        frame[h - 1 - rows[inside], cols[inside]] = PATH_RGB
        if inside.size and inside[-1]:
            r, c = h - 1 - rows[-1], cols[-1]
            k = CAR_HALF_PIXELS
            frame[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1] = CAR_RGB
        return frame

    # ------------------------------------------------------------------ internals
    def _advance(
        self, command: Action, rewarded: bool = True
    ) -> tuple[Step, float, dict[str, float]]:
        """One simulator step under ``command`` and (unless not ``rewarded``) its reward."""
        obs = self._scan_obs
        before = MapObservation(
            scan=obs.scan,
            speed=obs.speed,
            yaw_rate=obs.yaw_rate,
            steer_cmd=obs.steer_cmd,
            speed_cmd=obs.speed_cmd,
            pose=self.sim.pose,
        )
        step = self.sim.step(command)
        reward, terms = self._reward(before, command, step) if rewarded else (0.0, {})
        if step.obs is not None:
            self._scan_obs = step.obs
        pose = step.info.pose
        if self.render_mode and np.all(np.isfinite(pose)):
            self._path.append(pose[:2].copy())
        return step, reward, terms

    def _terminal_observation(self, step: Step) -> np.ndarray:
        """A scan at the final pose; after a crash (the car in a wall) the previous scans."""
        if step.status == "crash":
            return self._last_obs
        scan = self.sim.scanner.scan(step.info.pose, self.np_random)
        return self._observe(scan, float(step.info.state[S_V]))

    def _reset_info(self) -> dict[str, Any]:
        return {
            "status": "running",
            "t": 0.0,
            "s": self._start_s,
            "covered": 0.0,
            "start_s": self._start_s,
        }

    def _info(self, step: Step, command: Action, terms: dict[str, float]) -> dict[str, Any]:
        info: dict[str, Any] = {
            "status": step.status,
            "t": float(step.info.t),
            "s": float(step.info.s),
            "covered": float(step.info.covered),
            "start_s": self._start_s,
            "steer": command.steer,
            "speed": command.speed,
            **terms,
        }
        if step.status == "complete":
            info["lap_time"] = float(step.info.lap_time)
        return info


def register_env() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=ENTRY_POINT)


register_env()
