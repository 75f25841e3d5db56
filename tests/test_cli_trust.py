"""Runs a user can trust: output folders (--force, --resume), bounds on every input, honest
exit codes, readable help. Everything through the real console script."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lmrace.core.maps import BUNDLED_MAPS_DIR

SHORT = ["-m", "lmr1", "--no-plots", "--set", "simulator.time_limit=2"]
"""A short race: laps end as timeouts after 2 s, so a run takes about a second."""


def lmrace(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "100"}
    return subprocess.run(
        [sys.executable, "-m", "lmrace", *args], capture_output=True, text=True, timeout=300,
        cwd=cwd, env=env,
    )  # fmt: skip


def one_error_line(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """Exit 2 with exactly one line, no traceback; return the line."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def laps_csv(folder: Path) -> list[dict[str, str]]:
    with open(folder / "laps.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- folders


def test_an_existing_run_is_refused_without_force_or_resume(tmp_path):
    out = tmp_path / "run"
    assert lmrace("race", "-p", "ftg", *SHORT, "-n", "1", "--out", str(out)).returncode == 1
    one_error_line(
        lmrace("race", "-p", "ftg", *SHORT, "-n", "1", "--out", str(out)),
        "exists and is not empty", "--force", "--resume",
    )  # fmt: skip
    one_error_line(
        lmrace("race", "-p", "ftg", *SHORT, "--out", str(out), "--force", "--resume"),
        "exclude each other",
    )  # fmt: skip


def test_force_replaces_everything_an_earlier_run_wrote(tmp_path):
    out = tmp_path / "run"
    first = lmrace("race", "-p", "local-two-stage", "-m", "lmr1", "-n", "3", "--out", str(out),
                   "--set", "simulator.time_limit=2")  # fmt: skip
    assert first.returncode == 1
    assert len(list(out.glob("lap*.png"))) == 3
    again = lmrace("race", "-p", "ftg", *SHORT, "-n", "2", "--out", str(out), "--force")
    assert again.returncode == 1, again.stderr
    assert sorted(p.name for p in (out / "traces").iterdir()) == [
        "ftg_lmr1_lap0.csv", "ftg_lmr1_lap1.csv",
    ]  # fmt: skip
    assert not list(out.glob("*.png"))  # --no-plots: the earlier run's figures are gone
    assert [r["planner"] for r in laps_csv(out)] == ["ftg", "ftg"]


def test_force_refuses_a_folder_that_is_not_a_run(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    one_error_line(lmrace("race", "-p", "ftg", *SHORT, "--out", str(out), "--force"),
                   "not an lmrace run")  # fmt: skip
    assert (out / "notes.txt").read_text() == "keep me"


def test_resume_extends_an_identical_run_and_refuses_another(tmp_path):
    out, whole = tmp_path / "run", tmp_path / "whole"
    assert lmrace("race", "-p", "ftg", *SHORT, "-n", "2", "--out", str(out)).returncode == 1
    resumed = lmrace("race", "-p", "ftg", *SHORT, "-n", "3", "--out", str(out), "--resume")
    assert resumed.returncode == 1 and "laps 0-1 kept" in resumed.stdout.replace("\n", " ")
    assert lmrace("race", "-p", "ftg", *SHORT, "-n", "3", "--out", str(whole)).returncode == 1

    def same(rows):
        return [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in rows]

    assert same(laps_csv(out)) == same(laps_csv(whole))
    one_error_line(
        lmrace("race", "-p", "ftg", *SHORT, "-n", "3", "--out", str(out), "--resume",
               "--set", "planner.fast_speed=4"),
        "other parameters",
    )  # fmt: skip


def test_an_unwritable_folder_is_refused_before_any_lap(tmp_path):
    """By trying to write (mode bits say nothing when running as root)."""
    t0 = time.perf_counter()
    proc = lmrace("race", "-p", "local-two-stage", "-m", "lmr1", "--out", "/sys/lmrace-run")
    line = one_error_line(proc, "/sys/lmrace-run", "cannot write")
    assert "lap" not in line and time.perf_counter() - t0 < 20


# --------------------------------------------------------------------------- exit codes


def test_a_crashed_lap_exits_1_and_names_the_lap(tmp_path):
    out = tmp_path / "crash"
    proc = lmrace("race", "-p", "centreline-pp", "-m", "lmr1", "-n", "1", "--no-plots",
                  "--out", str(out), "--set", "planner.speed=15")  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "incomplete: laps 0 (crash)" in proc.stderr
    assert laps_csv(out)[0]["status"] == "crash"


def test_a_start_inside_a_wall_exits_2_before_racing(tmp_path):
    folder = tmp_path / "maps"
    folder.mkdir()
    for suffix in (".yaml", ".png"):
        src = BUNDLED_MAPS_DIR / "lmr1" / f"lmr1{suffix}"
        (folder / f"walled{suffix}").write_bytes(src.read_bytes())
    text = (folder / "walled.yaml").read_text().replace("lmr1.png", "walled.png")
    (folder / "walled.yaml").write_text(text)
    rows = np.loadtxt(BUNDLED_MAPS_DIR / "lmr1" / "lmr1_centerline.csv", delimiter=",")
    rows[:, 1] += 1.6  # the centre line moved into the wall
    np.savetxt(folder / "walled_centerline.csv", rows, delimiter=",")
    out = tmp_path / "run"
    one_error_line(
        lmrace("race", "-p", "ftg", "-m", "walled", "--maps-dir", str(folder), "--out", str(out)),
        "lap 0 would start inside a wall",
    )  # fmt: skip
    assert not out.exists()


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "args, needle",
    [
        (["maps", "fetch", "esp", "--timeout", "-1"], "--timeout"),
        (["maps", "generate", "x", "--seed", "7", "--resolution", "0.0001"], "--resolution"),
        (["maps", "show", "lmr1", "--dpi", "20000"], "--dpi"),
        (["race", "-p", "ftg", "-m", "lmr1", "--set", "lidar.num_beams=10000000"],
         "lidar.num_beams"),
        (["race", "-p", "ftg", "-m", "lmr1", "--set", "simulator.dt=1"], "simulator.dt"),
        (["race", "-p", "ftg", "-m", "lmr1", "--set", "planner.corner_speed=900"],
         "planner.corner_speed"),
        (["race", "-p", "ftg", "-m", "lmr1", "--set", "vehicle.mu=0"], "vehicle"),
        (["race", "-p", "ftg", "-m", "lmr1", "--maps-dir", "/no/such/folder"], "--maps-dir"),
        (["race", "-p", "ftg", "-m", "lmr1", "-n", "100000"], "--laps"),
        (["race", "-p", "ftg", "-m", "/no/such/track.yaml"], "no such file"),
        (["race", "-p", "ftg", "-m", "lmr1", "--seed", "-4"], "--seed"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    one_error_line(lmrace(*args, cwd=tmp_path), needle)


def test_an_empty_config_file_is_an_error(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    one_error_line(lmrace("race", "-p", "ftg", "-m", "lmr1", "--config", str(empty)), "empty")


def test_a_three_column_centre_line_is_an_error(tmp_path):
    folder = tmp_path / "maps"
    folder.mkdir()
    for suffix in (".yaml", ".png"):
        src = BUNDLED_MAPS_DIR / "lmr1" / f"lmr1{suffix}"
        (folder / f"lmr1{suffix}").write_bytes(src.read_bytes())
    rows = np.loadtxt(BUNDLED_MAPS_DIR / "lmr1" / "lmr1_centerline.csv", delimiter=",")[:, :3]
    np.savetxt(folder / "lmr1_centerline.csv", rows, delimiter=",")
    one_error_line(lmrace("race", "-p", "ftg", "-m", "lmr1", "--maps-dir", str(folder)),
                   "expected 4 comma-separated columns")  # fmt: skip


def test_map_may_be_the_path_of_a_track_yaml(tmp_path):
    out = tmp_path / "run"
    proc = lmrace("race", "-p", "ftg", "-m", str(BUNDLED_MAPS_DIR / "lmr1" / "lmr1.yaml"),
                  "-n", "1", "--no-plots", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert laps_csv(out)[0]["map"] == "lmr1"


# --------------------------------------------------------------------------- help


def test_help_shows_defaults_metavars_planners_and_the_out_default():
    text = lmrace("race", "--help").stdout
    for fragment in ("[default: 5;", "--laps N", "--set KEY=VALUE", "--config FILE",
                     "local-two-stage", "ftg", "results/<planner>_<map>_<time>", "Exit codes"):
        assert fragment in text, fragment  # fmt: skip
    assert "<list" not in text and "<bool>" not in text and "<str>" not in text
    replay = lmrace("replay", "--help").stdout.replace("\n", " ")
    assert "one row per planner step" in " ".join(replay.split())
    fetch = lmrace("maps", "fetch", "--help").stdout
    assert "(default 30)" in fetch and "<float>" not in fetch
