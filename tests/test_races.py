"""Whole laps on the paper's tracks: every planner completes, and the paper's planners beat
the paper's lap time for the same planner at the same friction (Table II: local two-stage
at mu 0.6, global two-stage at mu 0.7, Follow-The-Gap), with the seed-1 laps of wave 1
unchanged.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.maps import find_track, load_circuit
from lmrace.core.planners.registry import planner_spec
from lmrace.core.report.paper import paper_lap_time

FIXTURES = Path(__file__).parent / "fixtures" / "wave1_aut_seed1"
PLANNERS = ("local-two-stage", "global-two-stage", "ftg", "centreline-pp")
PAPER_MU = {"local-two-stage": 0.6, "global-two-stage": 0.7, "ftg": None}
"""The friction of the paper's runs (None: the planner assumes none)."""
FTG_MARGIN = 1.01
"""FTG's lap may be this much slower than the paper's: FTG is the paper's baseline, not
lmrace's method, lmrace's laps are full laps (the paper's simulator stopped ~1 m before the
line) and lmrace's FTG uses a continuous speed rule (see the README)."""


@pytest.fixture(scope="module")
def circuits(real_maps_dir):
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = load_circuit(find_track(name, [real_maps_dir(name)]))
        return cache[name]

    return get


def race(circuit, planner, laps, *overrides, seed=None, tmp=None):
    spec = planner_spec(planner)
    extra = list(overrides)
    if tmp is not None and planner == "global-two-stage":
        extra.append(f"planner.cache_dir={tmp}")
    return run_race(circuit, spec, resolve_config(spec, None, extra, seed), laps=laps)


PINNED_NUMERICS = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL "
    "AVX512_ICL AVX512_SPR",
}
"""The fixture's laps are raced with the BLAS kernels and numpy's SIMD dispatch pinned at
the AVX2 level, the same on every x86-64 machine that has it: a closed-loop lap amplifies
the last-bit differences between kernels (OpenBLAS picks its kernels by processor: seed 1
on aut took 18.479 s with its Haswell kernels, 18.517 s with its Sandybridge ones), and
a fixture recorded on one processor would not hold on another."""


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNERS)
def test_seed_1_laps_on_aut_are_those_of_wave_1(real_maps_dir, planner, tmp_path):
    """The seed-1 laps on aut, laps.csv's wave-1 columns, bit for bit: a change of behaviour
    shows here, and a deliberate one updates the fixture (the local planner's hidden
    corner, scan clearance, one-sided cut of crossed corridors, speed command, curvature
    window, width memory and the repair of a QP on which DAQP cycled; the global
    planner's steering cap). The laps are raced by
    ``lmrace race`` in a process of its own under :data:`PINNED_NUMERICS`."""
    out = tmp_path / "run"
    command = [
        sys.executable, "-m", "lmrace", "race", "--planner", planner, "--map", "aut",
        "--maps-dir", str(real_maps_dir("aut")), "--laps", "3", "--seed", "1",
        "--set", f"planner.cache_dir={tmp_path}", "--out", str(out),
    ]  # fmt: skip
    if planner != "global-two-stage":
        command = command[: command.index("--set")] + command[command.index("--out") :]
    done = subprocess.run(
        command, env={**os.environ, **PINNED_NUMERICS}, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    old = pd.read_csv(FIXTURES / f"{planner}.laps.csv", dtype=str, keep_default_na=False)
    new = pd.read_csv(out / "laps.csv", dtype=str, keep_default_na=False)
    for column in old.columns:
        assert list(new[column]) == list(old[column]), column


@pytest.mark.slow
@pytest.mark.parametrize("map_name", ["aut", "esp", "gbr"])
@pytest.mark.parametrize("planner", sorted(PAPER_MU))
def test_paper_planners_beat_the_paper_at_the_papers_mu(circuits, planner, map_name, tmp_path):
    mu = PAPER_MU[planner]
    overrides = [] if mu is None else [f"planner.mu={mu}"]
    log = race(circuits(map_name), planner, 1, *overrides, tmp=tmp_path).laps[0]
    assert log.status == "complete"
    paper = paper_lap_time(planner, mu, map_name)
    margin = FTG_MARGIN if planner == "ftg" else 1.0
    assert log.lap_time < paper * margin, (log.lap_time, paper)
    assert log.stats.get("fallbacks", 0) <= 0.01 * log.steps


@pytest.mark.slow
@pytest.mark.parametrize("map_name", ["esp", "gbr"])
def test_the_reference_driver_completes(circuits, map_name):
    log = race(circuits(map_name), "centreline-pp", 1).laps[0]
    assert log.status == "complete" and 2.9 < log.max_speed < 3.1
