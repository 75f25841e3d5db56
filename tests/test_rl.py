"""The learning stack: the Gymnasium environment, the TAL reward, training and racing a policy."""

from __future__ import annotations

import dataclasses

import gymnasium as gym  # the rl extra: `make test` installs it; without it this module fails
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

from lmrace.cli import app
from lmrace.core.config import RunConfig, SimConfig
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
from lmrace.core.planners.base import Action, MapObservation, ScanObservation
from lmrace.core.planners.learned import LearnedConfig, LearnedPlanner
from lmrace.core.planners.registry import planner_spec
from lmrace.core.rl.env import ENV_ID, RaceEnv, RaceEnvConfig
from lmrace.core.rl.policy import PolicyFileError, load_policy
from lmrace.core.rl.rewards import RewardConfig, build_expert, tal_reward
from lmrace.core.rl.spaces import (
    ActionConfig,
    ObservationConfig,
    to_action,
    to_command,
)
from lmrace.core.rl.train import load_settings, train, write_training
from lmrace.core.vehicle import S_V

TRACK = "lmr1"
runner = CliRunner()


@pytest.fixture(scope="module")
def circuit():
    return load_circuit(find_track(TRACK, [BUNDLED_MAPS_DIR]))


@pytest.fixture(scope="module")
def env_config(tmp_path_factory):
    cache = tmp_path_factory.mktemp("racelines")
    reward = RewardConfig(expert_set=("offset_gain=1.5", f"cache_dir={cache}"))
    return RaceEnvConfig(action=ActionConfig(repeat=1), reward=reward)  # the paper's 25 Hz


@pytest.fixture(scope="module")
def env(circuit, env_config):
    return RaceEnv(circuit, env_config)


def drive(env, choose, seed=0, start_s=None, limit=10_000):
    """Run one episode, at most ``limit`` steps; ``choose(env) -> Action``; return the list
    of step tuples."""
    options = None if start_s is None else {"start_s": start_s}
    env.reset(seed=seed, options=options)
    steps = []
    for _ in range(limit):
        action = to_action(choose(env), env.config.action)
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return steps


class Copycat:
    """Commands what a twin of the env's expert commands in the current state."""

    def __init__(self, circuit, env):
        self.twin = build_expert(env.config.reward, circuit, env.run_config)
        self.fresh = True

    def __call__(self, env) -> Action:
        if self.fresh:
            self.twin.reset()
            self.fresh = False
        scan = np.zeros(env.run_config.lidar.num_beams)  # the expert ignores the scan
        speed = float(env.sim.state[S_V])
        return self.twin.plan(MapObservation(scan=scan, speed=speed, pose=env.sim.pose))


# ------------------------------------------------------------------ Gymnasium contract


def test_check_env_passes(env):
    check_env(env, skip_render_check=True)
    frame = RaceEnv(env.circuit, env.config, render_mode="rgb_array")
    frame.reset(seed=1)
    frame.step(np.zeros(2, dtype=np.float32))
    image = frame.render()
    assert image.dtype == np.uint8 and image.shape == (*env.circuit.grid.shape, 3)


def test_registered_and_made_by_id(circuit, env_config):
    made = gym.make(ENV_ID, track=circuit, config=env_config)
    obs, _ = made.reset(seed=3)
    assert made.observation_space.contains(obs) and obs.shape == (41,)


def test_same_seed_same_rollout(circuit, env_config):
    a, b = RaceEnv(circuit, env_config), RaceEnv(circuit, env_config)
    actions = np.random.default_rng(5).uniform(-1, 1, (60, 2)).astype(np.float32)
    actions[:, 0] *= 0.2  # mostly straight, so the episodes last
    runs = []
    for env in (a, b):
        obs, info = env.reset(seed=11)
        rollout = [(obs, info)]
        for act in actions:
            out = env.step(act)
            rollout.append(out)
            if out[2] or out[3]:
                obs, info = env.reset()
                rollout.append((obs, info))
        runs.append(rollout)
    assert len(runs[0]) == len(runs[1]) > 60
    for x, y in zip(*runs, strict=True):
        assert len(x) == len(y)
        for u, v in zip(x, y, strict=True):
            if isinstance(u, np.ndarray):
                assert np.array_equal(u, v)
            else:
                assert u == v
    other = RaceEnv(circuit, env_config).reset(seed=12)[0]
    assert not np.array_equal(other, runs[0][0][0])  # another seed, another start


def test_actions_map_to_the_papers_commands():
    cfg = ActionConfig()
    assert to_command(np.array([1.0, -1.0]), cfg) == Action(0.4, 1.0)
    assert to_command(np.array([-0.5, 1.0]), cfg) == Action(-0.2, 8.0)
    assert to_command(np.array([0.0, 0.0]), cfg).speed == pytest.approx(4.5)  # 3.5 + 1
    assert to_command(np.array([5.0, np.nan]), cfg) == Action(0.4, 4.5)
    back = to_command(to_action(Action(0.1, 6.0), cfg), cfg)
    assert back.steer == pytest.approx(0.1, abs=1e-6) and back.speed == pytest.approx(6.0)


# ------------------------------------------------------------------ the TAL reward


def test_tal_reward_formula():
    a = Action(0.1, 5.0)
    assert tal_reward(a, a, 0.2, 0.8, 2.0) == pytest.approx(0.2)
    assert tal_reward(a, Action(0.3, 5.5), 0.2, 0.8, 2.0) == pytest.approx(0.2 * 0.5)
    assert tal_reward(a, Action(0.1, 7.5), 0.2, 0.8, 2.0) == 0.0
    assert tal_reward(a, Action(-0.4, 5.0), 0.2, 0.8, 4.0) == pytest.approx(0.2 * 0.375)


def test_copying_the_expert_earns_0_2_and_finishes(circuit, env):
    steps = drive(env, Copycat(circuit, env), seed=2, start_s=10.0)
    *running, last = steps
    assert last[2] and not last[3] and last[4]["status"] == "complete"
    assert last[1] == 1.0 and last[4]["lap_time"] > 5.0
    rewards = np.array([s[1] for s in running])
    assert rewards.size > 100
    assert np.allclose(rewards, 0.2, atol=1e-5)


def test_a_command_far_from_the_expert_earns_0(circuit, env):
    copy = Copycat(circuit, env)

    def contrary(env) -> Action:
        ref = copy(env)
        return Action(ref.steer, 1.0 if ref.speed > 4.5 else 8.0)  # >= 3.5 m/s off

    steps = drive(env, contrary, seed=4, start_s=30.0, limit=60)
    non_terminal = [s[1] for s in steps if not (s[2] or s[3])]
    assert len(non_terminal) > 20 and max(non_terminal) == 0.0


def test_the_expert_answers_far_from_its_raceline(circuit, env_config):
    cache = env_config.reward.expert_set[1:]  # the plain lookahead circle, no join path
    plain = dataclasses.replace(env_config.reward, expert_set=("join_distance=0", *cache))
    expert = build_expert(plain, circuit, RunConfig())
    pose = circuit.track.start_pose + np.array([0.0, 3.0, 0.0])  # 3 m off, beyond l_d
    action = expert.plan(MapObservation(scan=np.zeros(1080), speed=2.0, pose=pose))
    assert np.isfinite([action.steer, action.speed]).all()


# ------------------------------------------------------------------ episode ends


def test_a_crash_terminates_with_minus_1(env):
    steps = drive(env, lambda env: Action(0.4, 8.0), seed=1, start_s=0.0)
    obs, reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated and info["status"] == "crash" and reward == -1.0
    assert env.observation_space.contains(obs)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2, dtype=np.float32))


def test_the_time_limit_truncates(circuit, env_config):
    run = RunConfig(simulator=SimConfig(time_limit=2.0))
    short = RaceEnv(circuit, env_config, run)
    steps = drive(short, Copycat(circuit, short), seed=1, start_s=5.0)
    obs, reward, terminated, truncated, info = steps[-1]
    assert truncated and not terminated and info["status"] == "timeout"
    assert info["t"] == pytest.approx(2.0) and 0.0 < reward <= 0.2
    assert short.observation_space.contains(obs)


def test_progress_reward_pays_100_per_lap(circuit):
    progress = RaceEnvConfig(action=ActionConfig(repeat=1), reward=RewardConfig(kind="progress"))
    env = RaceEnv(circuit, progress)
    _, info = env.reset(seed=0, options={"start_s": 0.0})
    launched = info["covered"]  # the launch before the first observation is not rewarded
    steps = [env.step(np.array([0.0, -0.7], dtype=np.float32)) for _ in range(40)]
    assert not any(s[2] or s[3] for s in steps)
    total, covered = sum(s[1] for s in steps), steps[-1][4]["covered"]
    assert launched > 0.0 and total > 0.0
    assert total == pytest.approx(100.0 * (covered - launched) / circuit.track.length)


def test_a_held_command_spans_repeat_periods(circuit, env_config):
    cfg = dataclasses.replace(env_config, action=ActionConfig(repeat=2))
    env = RaceEnv(circuit, cfg)
    _, info = env.reset(seed=0, options={"start_s": 5.0})
    _, reward, *_, after = env.step(np.zeros(2, dtype=np.float32))
    assert after["t"] == pytest.approx(info["t"] + 0.08) and 0.0 <= reward <= 0.2

    class Fixed:  # a policy stand-in: a new action at every call
        observation, action, calls = ObservationConfig(), ActionConfig(repeat=2), 0

        def act(self, obs):
            self.calls += 1
            return np.array([0.1 * self.calls, 0.0])

    planner = LearnedPlanner(Fixed(), 1080)
    scan = np.full(1080, 5.0)
    steers = [planner.plan(ScanObservation(scan=scan, speed=v)).steer for v in (0, 2, 2, 2, 2)]
    assert steers == [0.0, *([pytest.approx(0.04)] * 2), *([pytest.approx(0.08)] * 2)]


def test_by_default_the_agent_decides_every_third_period(circuit, env_config):
    default = RaceEnv(circuit, dataclasses.replace(env_config, action=ActionConfig()))
    _, info = default.reset(seed=0, options={"start_s": 5.0})
    *_, after = default.step(np.zeros(2, dtype=np.float32))
    assert after["t"] == pytest.approx(info["t"] + 3 * 0.04)
    settings = load_settings("td3", 10, 0)
    assert settings.env.action.repeat == 3
    assert (settings.select.every, settings.select.laps) == (2500, 10)
    paper = load_settings("td3", 10, 0, overrides=["env.action.repeat=1", "select.every=0"])
    assert paper.env.action.repeat == 1 and paper.select.every == 0  # the paper's, one switch


def test_the_speed_factor_scales_the_policy_speed_command():
    class Constant:  # a policy stand-in: always the same action
        observation, action = ObservationConfig(), ActionConfig()

        def act(self, obs):
            return np.array([0.1, 0.5])

    scan = np.full(1080, 5.0)
    full = LearnedPlanner(Constant(), 1080)
    half = LearnedPlanner(Constant(), 1080, speed_factor=0.5)
    a, b = (p.plan(ScanObservation(scan=scan, speed=3.0)) for p in (full, half))
    assert a.speed > 0.0 and b.speed == pytest.approx(0.5 * a.speed) and b.steer == a.steer
    launch = half.plan(ScanObservation(scan=scan, speed=0.0))
    assert launch.speed == ActionConfig().launch_speed  # the launch rule is not scaled
    with pytest.raises(ValueError, match="speed_factor"):
        LearnedConfig(speed_factor=0.0)


# ------------------------------------------------------------------ training and racing


@pytest.fixture(scope="module")
def trained(circuit, env_config, tmp_path_factory):
    """A 300-step TD3 run on the bundled track, written to a folder."""
    reward = dataclasses.asdict(env_config.reward)
    overrides = [f"env.reward.expert_set=[{', '.join(reward['expert_set'])}]"]
    overrides += ["select.every=150", "select.laps=1"]
    settings = load_settings("td3", 300, 7, overrides=overrides)
    result = train(circuit, settings)
    out = tmp_path_factory.mktemp("td3")
    write_training(result, out, figures=True)
    return result, out


def test_a_short_training_saves_a_policy_that_races(trained, circuit):
    result, out = trained
    assert {p.name for p in out.iterdir()} >= {"policy.zip", "training.csv", "training.png",
                                               "run.yaml"}  # fmt: skip
    assert [e.step for e in result.evaluations] == [150, 300]
    assert result.selected in result.evaluations
    rows = (out / "training.csv").read_text().splitlines()
    assert rows[0].startswith("episode,step,start_s,status,return")
    assert len(rows) - 1 == len(result.episodes) >= 1
    spec = planner_spec("td3")
    cfg = resolve_config(
        spec, None, [f"planner.model={out / 'policy.zip'}", "simulator.time_limit=5"]
    )
    race = run_race(circuit, spec, cfg, laps=1)
    lap = race.laps[0]
    assert lap.steps > 10 and lap.status in ("crash", "timeout", "complete")
    assert lap.trace[:, 7].max() > 1.0  # it drove off (speed commands above the launch)


def test_the_planner_acts_as_sb3_predicts(trained):
    result, out = trained
    policy = load_policy(out / "policy.zip", algo="td3")
    x = np.random.default_rng(0).random((5, 41)).astype(np.float32)
    expected, _ = result.model.predict(x, deterministic=True)
    assert np.allclose([policy.act(o) for o in x], expected, atol=1e-6)
    with pytest.raises(PolicyFileError, match="race it with --planner td3"):
        load_policy(out / "policy.zip", algo="sac")


def test_training_is_deterministic_and_sac_trains(circuit, env_config):
    reward = dataclasses.asdict(env_config.reward)
    overrides = [f"env.reward.expert_set=[{', '.join(reward['expert_set'])}]", "select.every=0"]
    params = []
    for _ in range(2):
        result = train(circuit, load_settings("sac", 150, 3, overrides=overrides))
        params.append(np.concatenate([p.detach().numpy().ravel()
                                      for p in result.model.policy.parameters()]))  # fmt: skip
    assert np.array_equal(params[0], params[1])
    assert result.episodes and result.model.num_timesteps == 150 and result.selected is None


# ------------------------------------------------------------------ the command line


def test_cli_train_and_user_errors(tmp_path):
    out = tmp_path / "run"
    ok = runner.invoke(app, ["train", "--algo", "td3", "--map", TRACK, "--steps", "120",
                             "--out", str(out), "--no-plots", "--set", "select.every=0",
                             "--set", "env.reward.kind=progress"])  # fmt: skip
    assert ok.exit_code == 0, ok.output
    assert "kind: train" in (out / "run.yaml").read_text()
    bad = runner.invoke(app, ["train", "--algo", "ppo", "--map", TRACK, "--steps", "10"])
    assert bad.exit_code == 2 and "unknown" in bad.output
    bad = runner.invoke(app, ["train", "--map", TRACK, "--set", "algo.batch_size=0"])
    assert bad.exit_code == 2
    no_model = runner.invoke(app, ["race", "--planner", "td3", "--map", TRACK, "--laps", "1",
                                   "--out", str(tmp_path / "r1")])  # fmt: skip
    assert no_model.exit_code == 2 and "planner.model=PATH" in no_model.output
    assert len(no_model.output.strip().splitlines()) == 1
    missing = runner.invoke(app, ["race", "--planner", "sac", "--map", TRACK,
                                  "--out", str(tmp_path / "r2"),
                                  "--set", f"planner.model={tmp_path / 'none.zip'}"])  # fmt: skip
    assert missing.exit_code == 2 and "no such policy file" in missing.output


REPRODUCE_TRAINING = f"""\
description: training inside reproduce
maps: [{TRACK}]
laps: 1
runs:
  - planner: sac
    set: [simulator.time_limit=5]
train:
  map: {TRACK}
  steps: 150
  seed: 3
  algos: [sac]
  set: [select.every=0, env.reward.kind=progress]
"""


def test_reproduce_trains_races_the_policy_and_reuses_it(tmp_path):
    definition = tmp_path / "train.yaml"
    definition.write_text(REPRODUCE_TRAINING)
    out = tmp_path / "repro"
    args = ["reproduce", "--experiment", str(definition), "--out", str(out)]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    policy = out / "train" / f"sac_{TRACK}" / "policy.zip"
    race = next((out / "races").iterdir())
    assert policy.is_file() and str(policy) in (race / "run.yaml").read_text()
    stamp = policy.stat().st_mtime_ns
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert policy.stat().st_mtime_ns == stamp  # the finished training was reused
