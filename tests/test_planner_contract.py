"""The planner contract over every registered planner, and planners from other packages."""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from lmrace.core.config import PlannerConfig
from lmrace.core.experiment import resolve_config
from lmrace.core.maps import BUNDLED_MAPS_DIR, find_track, load_circuit
from lmrace.core.planners.base import (
    Action,
    MapAccessError,
    PlannerContext,
    PlannerSpec,
    ScanObservation,
    build_planner,
)
from lmrace.core.planners.checker import PlannerCheckError, check_planner
from lmrace.core.planners.registry import planner_registry

REGISTRY = planner_registry()
NAMES = sorted(REGISTRY)
CACHE = tempfile.mkdtemp(prefix="lmrace-contract-")


@pytest.fixture(scope="module")
def circuit():
    return load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))


def config_of(spec):
    names = {f.name for f in dataclasses.fields(spec.config_cls)}
    overrides = [f"planner.cache_dir={CACHE}"] if "cache_dir" in names else []
    if "model" in names:  # a learned planner races a policy file: an untrained one will do
        overrides.append(f"planner.model={untrained_policy(spec.name)}")
    return resolve_config(spec, None, overrides)


@functools.cache
def untrained_policy(algo):
    """The policy file of a 1-step ``lmrace train`` run (before any update) of ``algo``."""
    from lmrace.core.rl.train import load_settings, train, write_training

    circuit = load_circuit(find_track("lmr1", [BUNDLED_MAPS_DIR]))
    settings = load_settings(algo, 1, 0, overrides=["env.reward.kind=progress", "select.every=0"])
    folder = Path(CACHE) / algo
    write_training(train(circuit, settings), folder, figures=False)
    return folder / "policy.zip"


def test_the_paper_planners_are_registered():
    assert {"centreline-pp", "ftg", "global-two-stage", "local-two-stage"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_check_planner_passes(name, circuit):
    spec = REGISTRY[name]
    check_planner(spec, circuit, config_of(spec))


@pytest.mark.parametrize("name", [n for n in NAMES if not REGISTRY[n].needs_map])
def test_mapless_planners_cannot_reach_the_map(name, circuit):
    spec = REGISTRY[name]
    seen = {}

    def spy(ctx: PlannerContext):
        for attr in ("track", "grid"):
            try:
                getattr(ctx, attr)
            except MapAccessError:
                seen[attr] = "refused"
        return spec.factory(ctx)

    build_planner(
        dataclasses.replace(spec, factory=spy),
        config_of(spec),
        track=circuit.track,
        grid=circuit.grid,
    )
    assert seen == {"track": "refused", "grid": "refused"}


# ------------------------------------------------------------- the checker finds faults


@dataclass(frozen=True)
class _Cfg(PlannerConfig):
    pass


class _Restless:
    """Breaks the contract in two ways: it keeps state across reset, and steers too far."""

    needs_map: ClassVar[bool] = False

    def __init__(self) -> None:
        self.calls = 0

    def reset(self) -> None:
        pass

    def plan(self, obs: ScanObservation) -> Action:
        self.calls += 1
        return Action(0.05 * self.calls, 2.0)

    def stats(self) -> dict[str, int]:
        return {}


class _Scribbler(_Restless):
    def plan(self, obs: ScanObservation) -> Action:
        obs.scan[0] = 0.0  # the scan is read-only
        return Action(0.0, 1.0)


def test_the_checker_reports_every_fault(circuit):
    spec = PlannerSpec("restless", _Restless, _Cfg, lambda ctx: _Restless())
    with pytest.raises(PlannerCheckError) as err:
        check_planner(spec, circuit)
    text = str(err.value)
    assert "steering limit" in text and "reset()" in text
    spec = PlannerSpec("scribbler", _Scribbler, _Cfg, lambda ctx: _Scribbler())
    with pytest.raises(PlannerCheckError, match="plan raised ValueError"):
        check_planner(spec, circuit)


# ------------------------------------------------------------- a planner from elsewhere

PACKAGE = {
    "pyproject.toml": """
        [build-system]
        requires = ["setuptools"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "lmrace-test-planner"
        version = "0.0.1"

        [project.entry-points."lmrace.planners"]
        straight-line = "lmrace_test_planner:SPEC"
        """,
    "lmrace_test_planner/__init__.py": '''
        """A third-party planner: drive straight ahead at a configurable speed."""
        from dataclasses import dataclass
        from typing import ClassVar

        from lmrace.core.config import PlannerConfig
        from lmrace.core.planners.base import Action, PlannerSpec


        @dataclass(frozen=True)
        class StraightConfig(PlannerConfig):
            speed: float = 2.0


        class Straight:
            needs_map: ClassVar[bool] = False

            def __init__(self, speed):
                self.speed = speed

            def reset(self):
                pass

            def plan(self, obs):
                return Action(0.0, float(self.speed))

            def stats(self):
                return {}


        SPEC = PlannerSpec(
            name="straight-line",
            planner_cls=Straight,
            config_cls=StraightConfig,
            factory=lambda ctx: Straight(ctx.config.planner.speed),
            summary="test package: straight ahead",
        )
        ''',
}


@pytest.mark.slow
def test_a_planner_from_an_installed_package_is_listed_and_races(tmp_path):
    src = tmp_path / "src"
    for rel, text in PACKAGE.items():
        path = src / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
         "--target", str(target), str(src)],
        check=True, capture_output=True,
    )  # fmt: skip
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    lmrace = [sys.executable, "-m", "lmrace"]
    listed = subprocess.run([*lmrace, "planners"], capture_output=True, text=True, env=env)
    assert listed.returncode == 0, listed.stderr
    assert "straight-line" in listed.stdout and "test package" in listed.stdout
    out = tmp_path / "run"
    raced = subprocess.run(
        [*lmrace, "race", "-p", "straight-line", "-m", "lmr1", "-n", "1", "--no-plots",
         "--out", str(out), "--set", "planner.speed=1.5", "--set", "simulator.time_limit=4"],
        capture_output=True, text=True, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert raced.returncode == 1, raced.stderr  # it drives straight: the lap ends (exit 1)
    laps = (out / "laps.csv").read_text().splitlines()
    assert laps[1].startswith("straight-line,lmr1,0,")
    assert np.isclose(float(laps[1].split(",")[8]), 1.5, atol=0.6)  # mean speed near 1.5
