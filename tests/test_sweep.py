"""Sweeps: grid parsing, spawned seeds, and the same summary with every executor."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lmrace.core.sweep import SweepError, parse_grid, sweep_requests, sweep_seeds


def test_parse_grid_ranges_and_lists():
    assert parse_grid("planner.mu=0.5:0.8:0.1") == ("planner.mu", ["0.5", "0.6", "0.7", "0.8"])
    assert parse_grid("lidar.noise_std=0,0.01") == ("lidar.noise_std", ["0", "0.01"])
    assert parse_grid("planner.mu=0.6:0.6:0.05")[1] == ["0.6"]
    for bad in ("mu=0.5:0.8:0.1", "planner.mu", "planner.mu=1:0:0.1", "planner.mu=0:1:0",
                "planner.mu=a:b:c", "planner.mu=0:1e9:1e-9"):  # fmt: skip
        with pytest.raises(SweepError):
            parse_grid(bad)


def test_seeds_are_spawned_and_reproducible():
    a, b = sweep_seeds(7, 4), sweep_seeds(7, 4)
    assert a == b and len(set(a)) == 4 and sweep_seeds(7, 2) == a[:2]
    requests = sweep_requests("ftg", ["m1", "m2"], [("planner.x", ["1", "2"])], a[:3], 2)
    assert len(requests) == 2 * 2 * 3
    assert len({r.folder_name() for r in requests}) == len(requests)


GRID = ["--grid", "planner.mu=0.5:0.7:0.1"]
SWEEP = ["sweep", "-p", "global-two-stage", "--maps", "lmr1,lmr2,lmr3", *GRID, "--seeds", "3",
         "--laps", "1", "--set", "simulator.time_limit=3"]  # fmt: skip
"""3 mu x 3 tracks x 3 seeds, one short lap each (every lap ends as a timeout)."""


def lmrace(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lmrace", *args], capture_output=True,
                          text=True, timeout=600)  # fmt: skip


@pytest.mark.slow
def test_the_same_summary_with_one_worker_two_workers_and_a_dask_cluster(tmp_path):
    from dask.distributed import LocalCluster

    cache = ["--set", f"planner.cache_dir={tmp_path / 'cache'}"]
    outputs = {}
    for name, extra in (("one", ["--jobs", "1"]), ("two", ["--jobs", "2"])):
        proc = lmrace(*SWEEP, *cache, "--out", str(tmp_path / name), *extra)
        assert proc.returncode == 1, proc.stderr  # the laps time out: exit 1, results written
        outputs[name] = (tmp_path / name / "summary.csv").read_text()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:  # fmt: skip
        proc = lmrace(*SWEEP, *cache, "--out", str(tmp_path / "dask"),
                      "--dask", cluster.scheduler_address)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    outputs["dask"] = (tmp_path / "dask" / "summary.csv").read_text()
    lines = outputs["one"].splitlines()
    assert len(lines) == 1 + 27 and lines[0].startswith("planner.mu,planner,map,seed")
    assert outputs["one"] == outputs["two"] == outputs["dask"]
    assert (tmp_path / "one" / "sweep_planner_mu.png").is_file()
    assert len(list((tmp_path / "one" / "runs").iterdir())) == 27


def test_a_sweep_refuses_a_bad_grid_in_one_line(tmp_path):
    proc = lmrace("sweep", "-p", "ftg", "--maps", "lmr1", "--grid", "planner.mu=1:0:1",
                  "--out", str(tmp_path / "x"))  # fmt: skip
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    proc = lmrace("sweep", "-p", "nope", "--maps", "lmr1", "--out", str(tmp_path / "y"))
    assert proc.returncode == 2 and "unknown planner" in proc.stderr


def test_a_dask_address_nobody_serves_is_one_line(tmp_path):
    proc = lmrace("sweep", "-p", "ftg", "--maps", "lmr1", "--laps", "1",
                  "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path / "z"))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "cannot reach the scheduler" in proc.stderr
    assert not (Path(tmp_path) / "z" / "summary.csv").exists()
