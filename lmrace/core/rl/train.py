"""Training the end-to-end agents: TD3 and SAC from Stable-Baselines3, set as the paper.

One file, read top to bottom (in the spirit of cleanrl): the hyper-parameters
(:class:`TD3Args`, :class:`SACArgs`; defaults = the paper's, planners spec §4.3-4.4), the
environment (:func:`make_env`), the model (:func:`make_model`), the episode log
(``EpisodeLog``, an SB3 callback), the policy selection (``Selector``), the run
(:func:`train`) and its files
(:func:`write_training`).

The paper's settings, as SB3 takes them: two hidden layers of 100 ReLU units for the actor
and the critics; Adam at 1e-3; gamma 0.99; batches of 100 from a uniform 100,000-transition
replay buffer; one environment step between updates.

* TD3: 2 gradient steps per environment step, the actor and all targets updated on every
  second one (policy delay 2), tau 0.005; exploration N(0, 0.1) on the tanh action, clipped
  to [-1, 1]; target smoothing N(0, 0.2) clipped to +-0.5.
* SAC: 1 gradient step per environment step, tau 0.01, automatic entropy (alpha starts at
  1, target entropy -dim(A) = -2), log-std clamped to [-20, 2], tanh squashing.

Deviations Stable-Baselines3 forces, or that lmrace chooses:

* the first ``learning_starts`` (100) actions are uniform random; the author's actor acted
  (with noise) from the first step and trained once 100 transitions were stored;
* TD3 updates the actor and the targets on the second of each pair of critic updates, the
  author's code on the first (the same schedule, shifted by one critic step);
* SAC updates alpha, then the critics, then the actor; the author: actor, critics, alpha;
* SAC draws one reparameterisation noise sample per batch element and action dimension
  (the author's code shared one scalar across the batch, a bug), and races with the
  deterministic tanh(mean) (the author raced the stochastic policy);
* a time-limit truncation bootstraps (SB3's ``handle_timeout_termination``); crashes and
  finished laps do not, as the author's done flag;
* the agent decides every third planner period (``env.action.repeat = 3``, 8.3 Hz; the
  paper's 25 Hz is ``env.action.repeat=1``, :mod:`lmrace.core.rl.spaces` says why); the
  60,000 steps are then 7,200 s of driving instead of 2,400. gamma stays 0.99 per
  decision, a 12 s horizon instead of the paper's 4 s: the agent drives a little slower
  than its expert but finishes its laps; 0.99 per planner period (``algo.gamma=0.970299``
  per decision, the paper's horizon) drives faster and crashes more often on tracks it
  was not trained on;
* the saved policy is the best of 10 deterministic evaluation laps on the training track
  every 2,500 steps (:mod:`lmrace.core.rl.selection`; ``select.every=0`` keeps the final
  one); the author saved the actor at every episode end, so the last episode's actor was
  raced;
* one torch thread (:data:`TORCH_THREADS`): faster for these small networks on two cores,
  and the same seed then gives the same policy on the same machine.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lmrace.core.config import ConfigError, RunConfig, from_dict, load_layers
from lmrace.core.report.training import CURVE_COLUMNS
from lmrace.core.rl import require_rl
from lmrace.core.rl.policy import ALGORITHMS, algorithm_class, save_policy
from lmrace.core.rl.selection import Evaluation, SelectionConfig, evaluate

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from lmrace.core.maps import Circuit
    from lmrace.core.rl.env import RaceEnv, RaceEnvConfig

TORCH_THREADS = 1
"""Torch intra-op threads while training (see the module docstring)."""
POLICY_FILE = "policy.zip"
CURVE_CSV = "training.csv"
CURVE_PNG = "training.png"
ENV_SECTION = "env"
"""Config section of the environment (:class:`~lmrace.core.rl.env.RaceEnvConfig`)."""
ALGO_SECTION = "algo"
"""Config section of the algorithm's hyper-parameters (:class:`TD3Args` / :class:`SACArgs`)."""
SELECT_SECTION = "select"
"""Config section of the policy selection (:class:`~lmrace.core.rl.selection.SelectionConfig`)."""


# ============================================================================ hyper-parameters


@dataclass(frozen=True)
class OffPolicyArgs:
    """What TD3 and SAC share (the paper's values)."""

    net_arch: tuple[int, ...] = (100, 100)
    """Hidden layers of the actor and of each critic (ReLU units)."""
    learning_rate: float = 1e-3
    """Adam step size of every network (and of SAC's alpha)."""
    buffer_size: int = 100_000
    """Replay buffer capacity (transitions)."""
    batch_size: int = 100
    """Transitions per gradient step."""
    gamma: float = 0.99
    """Discount factor per decision (-)."""
    learning_starts: int = 100
    """Uniform random actions before the first update (steps)."""
    train_freq: int = 1
    """Environment steps between updates."""

    def __post_init__(self) -> None:
        if not self.net_arch or min(self.net_arch) < 1:
            raise ValueError("net_arch must list at least one positive layer width")
        if self.batch_size < 1 or self.buffer_size < self.batch_size or self.train_freq < 1:
            raise ValueError("batch_size >= 1, buffer_size >= batch_size and train_freq >= 1")
        if not (0 < self.gamma <= 1 and self.learning_rate > 0 and self.learning_starts >= 0):
            raise ValueError("0 < gamma <= 1, learning_rate > 0 and learning_starts >= 0")


@dataclass(frozen=True)
class TD3Args(OffPolicyArgs):
    """TD3 (Fujimoto et al. 2018) as the paper set it."""

    tau: float = 0.005
    """Soft-update rate of the target networks (-)."""
    gradient_steps: int = 2
    """Critic updates per environment step."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""
    exploration_noise: float = 0.1
    """Standard deviation of the Gaussian noise on the tanh action (-)."""
    target_policy_noise: float = 0.2
    """Standard deviation of the target-smoothing noise (-)."""
    target_noise_clip: float = 0.5
    """Clip of the target-smoothing noise (-)."""


@dataclass(frozen=True)
class SACArgs(OffPolicyArgs):
    """SAC (Haarnoja et al. 2018) as the paper set it."""

    tau: float = 0.01
    """Soft-update rate of the target critics (-)."""
    gradient_steps: int = 1
    """Updates per environment step."""
    ent_coef: str = "auto_1.0"
    """Entropy coefficient alpha: ``auto_<initial value>`` learns it, a number fixes it."""
    target_entropy: str = "auto"
    """Target entropy of the automatic alpha: ``auto`` is -dim(A) = -2, or a number."""


ARGS: dict[str, type[OffPolicyArgs]] = {"td3": TD3Args, "sac": SACArgs}
"""The hyper-parameter class of each algorithm."""


@dataclass(frozen=True)
class TrainSettings:
    """Everything one training run uses, resolved.

    Attributes:
        algo: ``td3`` or ``sac``.
        steps: environment steps (agent decisions) to train for.
        seed: seeds the environment (starts, scan noise), the networks and the noise.
        env: observation, action and reward of the environment.
        args: the algorithm's hyper-parameters.
        select: how the kept policy is chosen (:mod:`lmrace.core.rl.selection`).
        run: vehicle, simulator and lidar sections.
    """

    algo: str
    steps: int
    seed: int
    env: RaceEnvConfig
    args: OffPolicyArgs
    select: SelectionConfig = field(default_factory=SelectionConfig)
    run: RunConfig = field(default_factory=RunConfig)


def load_settings(
    algo: str,
    steps: int,
    seed: int,
    config_file: Path | None = None,
    overrides: Sequence[str] = (),
) -> TrainSettings:
    """Resolve a run: the defaults, then ``config_file``, then ``section.key=value``
    overrides, in the sections ``env``, ``algo``, ``select``, ``vehicle``, ``simulator`` and
    ``lidar``.

    Raises:
        ConfigError: an unknown algorithm, section, key or a bad value.
    """
    from lmrace.core.config import PlannerConfig, run_config_from_dict
    from lmrace.core.rl.env import RaceEnvConfig

    if algo not in ARGS:
        raise ConfigError(f"--algo {algo}: unknown (available: {', '.join(ALGORITHMS)})")
    if steps < 1:
        raise ConfigError(f"--steps must be >= 1 (got {steps})")
    sections = (ENV_SECTION, ALGO_SECTION, SELECT_SECTION)
    layers = load_layers(config_file, overrides, extra_sections=sections)
    if layers.pop("planner", None):
        raise ConfigError("training has no planner section (the expert is env.reward.expert)")
    run = run_config_from_dict(PlannerConfig, layers)
    return TrainSettings(
        algo=algo,
        steps=int(steps),
        seed=int(seed),
        env=from_dict(RaceEnvConfig, layers[ENV_SECTION], ENV_SECTION),
        args=from_dict(ARGS[algo], layers[ALGO_SECTION], ALGO_SECTION),
        select=from_dict(SelectionConfig, layers[SELECT_SECTION], SELECT_SECTION),
        run=run,
    )


# ============================================================================ env and model


def make_env(circuit: Circuit, settings: TrainSettings) -> RaceEnv:
    """The training environment: ``lmrace/Race-v0`` on ``circuit``."""
    from lmrace.core.rl.env import RaceEnv

    return RaceEnv(circuit, settings.env, settings.run)


def make_model(env: Any, settings: TrainSettings) -> BaseAlgorithm:
    """The SB3 model of ``settings.algo`` with the paper's hyper-parameters (module doc)."""
    require_rl()
    from stable_baselines3.common.noise import NormalActionNoise

    a = settings.args
    common: dict[str, Any] = {
        "policy_kwargs": {"net_arch": list(a.net_arch)},
        "learning_rate": a.learning_rate,
        "buffer_size": a.buffer_size,
        "batch_size": a.batch_size,
        "gamma": a.gamma,
        "learning_starts": a.learning_starts,
        "train_freq": a.train_freq,
        "seed": settings.seed,
        "device": "cpu",
        "verbose": 0,
    }
    cls = algorithm_class(settings.algo)
    if isinstance(a, TD3Args):
        dim = env.action_space.shape[0]
        noise = NormalActionNoise(np.zeros(dim), a.exploration_noise * np.ones(dim))
        return cls(
            "MlpPolicy",
            env,
            tau=a.tau,
            gradient_steps=a.gradient_steps,
            policy_delay=a.policy_delay,
            action_noise=noise,
            target_policy_noise=a.target_policy_noise,
            target_noise_clip=a.target_noise_clip,
            **common,
        )
    assert isinstance(a, SACArgs)
    target: str | float = (
        a.target_entropy if a.target_entropy == "auto" else float(a.target_entropy)
    )
    ent: str | float = a.ent_coef if a.ent_coef.startswith("auto") else float(a.ent_coef)
    return cls(
        "MlpPolicy",
        env,
        tau=a.tau,
        gradient_steps=a.gradient_steps,
        ent_coef=ent,
        target_entropy=target,
        **common,
    )


# ============================================================================ the episode log


@dataclass(frozen=True)
class Episode:
    """One finished training episode: a row of ``training.csv`` (``step``: environment
    steps at its end; ``lap_time_s``: NaN unless complete; ``progress_m``: centre-line
    distance covered)."""

    episode: int
    step: int
    start_s: float
    status: str
    reward: float
    length: int
    lap_time_s: float
    progress_m: float
    wall_s: float

    def row(self) -> dict[str, object]:
        """The row, keyed by :data:`~lmrace.core.report.training.CURVE_COLUMNS`."""
        return dict(zip(CURVE_COLUMNS, dataclasses.astuple(self), strict=True))


def _episode_log_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeLog(BaseCallback):
        """Records every finished episode and reports steps and episodes to the caller."""

        def __init__(
            self,
            on_step: Callable[[int], None] | None,
            on_episode: Callable[[Episode], None] | None,
        ) -> None:
            super().__init__()
            self.episodes: list[Episode] = []
            self._on_step_cb = on_step
            self._on_episode_cb = on_episode
            self._return = 0.0
            self._length = 0
            self._t0 = time.perf_counter()

        def _on_step(self) -> bool:
            self._return += float(self.locals["rewards"][0])
            self._length += 1
            if self.locals["dones"][0]:
                info = self.locals["infos"][0]
                episode = Episode(
                    episode=len(self.episodes),
                    step=int(self.num_timesteps),
                    start_s=float(info["start_s"]),
                    status=str(info["status"]),
                    reward=self._return,
                    length=self._length,
                    lap_time_s=float(info.get("lap_time", math.nan)),
                    progress_m=float(info["covered"]),
                    wall_s=time.perf_counter() - self._t0,
                )
                self.episodes.append(episode)
                self._return, self._length = 0.0, 0
                if self._on_episode_cb is not None:
                    self._on_episode_cb(episode)
            if self._on_step_cb is not None:
                self._on_step_cb(int(self.num_timesteps))
            return True

    return EpisodeLog


def _selector_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class Selector(BaseCallback):
        """Evaluates the policy every ``config.every`` steps and at the end, and leaves the
        model holding the best one (:mod:`lmrace.core.rl.selection`)."""

        def __init__(self, eval_env: RaceEnv, config: SelectionConfig) -> None:
            super().__init__()
            self.eval_env = eval_env
            self.config = config
            self.evaluations: list[Evaluation] = []
            self.best: Evaluation | None = None
            self._best_state: dict[str, Any] | None = None

        def _act(self, obs: np.ndarray) -> np.ndarray:
            return self.model.predict(obs, deterministic=True)[0]

        def _evaluate(self) -> None:
            result = evaluate(self.eval_env, self._act, int(self.num_timesteps), self.config)
            self.evaluations.append(result)
            if self.best is None or result.score() > self.best.score():
                self.best = result
                self._best_state = copy.deepcopy(self.model.policy.state_dict())

        def _on_step(self) -> bool:
            if self.num_timesteps % self.config.every == 0:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if not self.evaluations or self.evaluations[-1].step != self.num_timesteps:
                self._evaluate()
            self.model.policy.load_state_dict(self._best_state)

    return Selector


# ============================================================================ the run


@dataclass
class TrainResult:
    """A finished training run.

    Attributes:
        settings: what it ran with.
        map_name: the training track.
        model: the trained SB3 model.
        episodes: every finished episode, in order.
        wall_s: wall time of the training (s), the evaluations included.
        evaluations: the selection's evaluations, in order (empty with ``every = 0``).
        selected: the evaluation of the policy the model holds (None: the final policy,
            not evaluated).
    """

    settings: TrainSettings
    map_name: str
    model: BaseAlgorithm
    episodes: list[Episode]
    wall_s: float
    evaluations: list[Evaluation] = field(default_factory=list)
    selected: Evaluation | None = None


def train(
    circuit: Circuit,
    settings: TrainSettings,
    on_step: Callable[[int], None] | None = None,
    on_episode: Callable[[Episode], None] | None = None,
) -> TrainResult:
    """Train ``settings.algo`` on ``circuit`` for ``settings.steps`` environment steps.

    Args:
        circuit: the training track.
        settings: the resolved run (:func:`load_settings`).
        on_step: called with the step count after every environment step.
        on_episode: called with every finished :class:`Episode`.
    """
    require_rl()
    import torch

    torch.set_num_threads(TORCH_THREADS)
    from stable_baselines3.common.callbacks import CallbackList

    from lmrace.core.rl.env import RaceEnv
    from lmrace.core.rl.rewards import RewardConfig

    env = make_env(circuit, settings)
    model = make_model(env, settings)
    log = _episode_log_class()(on_step, on_episode)
    callbacks = [log]
    selector = None
    if settings.select.every > 0:
        quiet = dataclasses.replace(settings.env, reward=RewardConfig(kind="progress"))
        selector = _selector_class()(RaceEnv(circuit, quiet, settings.run), settings.select)
        callbacks.append(selector)
    t0 = time.perf_counter()
    model.learn(total_timesteps=settings.steps, callback=CallbackList(callbacks))
    wall = time.perf_counter() - t0
    result = TrainResult(settings, circuit.name, model, log.episodes, wall)
    if selector is not None:
        result.evaluations, result.selected = selector.evaluations, selector.best
    return result


def _plain(value: Any) -> Any:
    """``value`` with tuples turned into lists, recursively (YAML-safe)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_training(
    result: TrainResult,
    out_dir: Path,
    command: Sequence[str] | None = None,
    figures: bool = True,
    fingerprint: str = "",
) -> list[Path]:
    """Write ``policy.zip``, ``training.csv``, ``training.png`` and ``run.yaml`` (kind
    ``train``) under ``out_dir``, each atomically; return the paths.

    ``fingerprint`` (optional) identifies the request, so ``lmrace reproduce`` can reuse a
    finished training.

    ``run.yaml`` names the planner that races the policy (``planner: td3``) with
    ``planner.model`` set, so :func:`lmrace.core.results.read_run` reads it like a race.
    """
    import stable_baselines3
    import torch

    from lmrace.core.io import write_text_atomic
    from lmrace.core.planners.learned import LearnedConfig
    from lmrace.core.report.training import plot_training, training_csv_text
    from lmrace.core.results import run_document, write_run_yaml
    from lmrace.core.runs import source_version

    s = result.settings
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    policy = save_policy(
        result.model, out_dir / POLICY_FILE, s.algo, s.env.observation, s.env.action
    )
    rows = [e.row() for e in result.episodes]
    written = [policy, write_text_atomic(out_dir / CURVE_CSV, training_csv_text(rows))]
    if figures:
        title = f"{s.algo} on {result.map_name}, seed {s.seed}"
        written.append(plot_training(rows, out_dir / CURVE_PNG, title))
    done = [e for e in result.episodes if e.status == "complete"]
    config = dataclasses.replace(s.run, planner=LearnedConfig(model=POLICY_FILE))
    doc = run_document(
        "train",
        config,
        command,
        planner=s.algo,
        map=result.map_name,
        algo=s.algo,
        steps=s.steps,
        seed=s.seed,
        episodes=len(result.episodes),
        laps_completed=len(done),
        crashes=sum(e.status == "crash" for e in result.episodes),
        wall_time_s=round(result.wall_s, 3),
        source_version=source_version(),
        selected=result.selected.record() if result.selected else "final policy",
        evaluations=[e.record() for e in result.evaluations],
        select=dataclasses.asdict(s.select),
        env=_plain(dataclasses.asdict(s.env)),
        algo_params=_plain(dataclasses.asdict(s.args)),
        libraries={
            "stable_baselines3": str(stable_baselines3.__version__),
            "torch": str(torch.__version__),
            "torch_threads": TORCH_THREADS,
        },
        fingerprint=fingerprint,
    )
    written.append(write_run_yaml(out_dir, doc))
    return written
