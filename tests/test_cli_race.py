"""`lmrace race`, `profile` and `replay` through the CLI: files, determinism, bad input."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from typer.testing import CliRunner

from lmrace.cli import app

runner = CliRunner()
BUNDLED = "lmr1"


def race(tmp_path, name, *extra):
    out = tmp_path / name
    result = runner.invoke(
        app, ["race", "--map", BUNDLED, "--laps", "2", "--out", str(out), "--no-plots", *extra]
    )
    assert result.exit_code == 0, result.output
    return out


def read_laps(folder):
    with open(folder / "laps.csv") as fh:
        return list(csv.DictReader(fh))


def test_race_writes_results_and_is_deterministic(tmp_path):
    a = race(tmp_path, "a", "--planner", "centreline-pp", "--seed", "3")
    b = race(tmp_path, "b", "--planner", "centreline-pp", "--seed", "3")
    rows = read_laps(a)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    same = [c for c in rows[0] if not c.endswith("_ms")]  # the compute times are wall clock
    assert [[r[c] for c in same] for r in rows] == [[r[c] for c in same] for r in read_laps(b)]
    traces = sorted((a / "traces").iterdir())
    assert [t.name for t in traces] == [f"centreline-pp_{BUNDLED}_lap{k}.csv" for k in (0, 1)]
    for t in traces:
        assert t.read_bytes() == (b / "traces" / t.name).read_bytes()
    header = traces[0].read_text().splitlines()[0]
    assert header == "t,x,y,yaw,v,delta,steer_cmd,speed_cmd,s,yaw_rate,beta"
    config = (a / "run.yaml").read_text()
    assert "seed: 3" in config and "start_s" in config


def test_two_planners_get_the_same_starts(tmp_path):
    a = race(tmp_path, "pp", "--planner", "centreline-pp")
    b = race(tmp_path, "ftg", "--planner", "ftg")
    assert [r["start_s"] for r in read_laps(a)] == [r["start_s"] for r in read_laps(b)]
    assert float(read_laps(a)[1]["start_s"]) > 0.0


def test_race_plots_each_lap(tmp_path):
    out = tmp_path / "plots"
    result = runner.invoke(
        app,
        [
            "race",
            "-p",
            "centreline-pp",
            "-m",
            BUNDLED,
            "-n",
            "1",
            "--out",
            str(out),
            "--set",
            "simulator.time_limit=3",
        ],
    )
    assert result.exit_code == 1, result.output  # the lap timed out: results, then exit 1
    assert (out / "lap0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert read_laps(out)[0]["status"] == "timeout"
    assert "incomplete: laps 0 (timeout)" in result.stderr


def test_profile_writes_timing(tmp_path):
    out = tmp_path / "prof"
    result = runner.invoke(
        app,
        [
            "profile",
            "-p",
            "centreline-pp",
            "-m",
            BUNDLED,
            "--out",
            str(out),
            "--set",
            "simulator.time_limit=2",
        ],
    )
    assert result.exit_code == 1, result.output  # the one lap timed out
    with open(out / "timing.csv") as fh:
        rows = {r["component"]: r for r in csv.DictReader(fh)}
    assert {"scan", "physics", "sim_step"} <= set(rows)
    assert int(rows["physics"]["calls"]) == int(rows["sim_step"]["calls"]) > 0
    assert 0 < float(rows["physics"]["median_us"]) < float(rows["sim_step"]["median_us"])


def test_profile_times_the_lap_after_its_warm_up_and_says_so(tmp_path):
    """The warm-up laps are raced, not timed: the timers hold one lap's steps, run.yaml
    records how many came first, and the lap is the one a race without warm-up drives."""
    import yaml

    laps = {}
    for warmup in (0, 2):
        out = tmp_path / f"prof{warmup}"
        result = runner.invoke(app, [
            "profile", "-p", "ftg", "-m", BUNDLED, "--out", str(out),
            "--warmup", str(warmup), "--set", "simulator.time_limit=2",
        ])  # fmt: skip
        assert result.exit_code == 1, result.output  # the lap timed out
        with open(out / "timing.csv") as fh:
            rows = {r["component"]: r for r in csv.DictReader(fh)}
        with open(out / "laps.csv") as fh:
            (lap,) = list(csv.DictReader(fh))
        assert int(rows["planner_total"]["calls"]) == int(lap["steps"])
        assert yaml.safe_load((out / "run.yaml").read_text())["warmup_laps"] == warmup
        laps[warmup] = {k: v for k, v in lap.items() if not k.endswith("_ms")}
    assert laps[0] == laps[2]
    bad = runner.invoke(app, ["profile", "-p", "ftg", "-m", BUNDLED, "--warmup", "-1"])
    assert bad.exit_code == 2
    assert float(rows["scan"]["median_us"]) > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["race", "-p", "nope", "-m", BUNDLED], "unknown planner 'nope'"),
        (["race", "-p", "centreline-pp", "-m", "nosuchtrack"], "nosuchtrack"),
        (["race", "-p", "centreline-pp", "-m", BUNDLED, "--set", "planner.sped=3"], "planner.sped"),
        (
            ["race", "-p", "centreline-pp", "-m", BUNDLED, "--set", "planner.speed=fast"],
            "planner.speed",
        ),
        (["race", "-p", "centreline-pp", "-m", BUNDLED, "--set", "simulator.dt=-1"], "simulator"),
        (["race", "-p", "centreline-pp", "-m", BUNDLED, "--set", "nonsense"], "nonsense"),
        (
            [
                "race",
                "-p",
                "local-two-stage",
                "-m",
                BUNDLED,
                "--set",
                "planner.start_speed=measured",
            ],
            "preview_const",
        ),
        (["race", "-p", "centreline-pp", "-m", BUNDLED, "--config", "/no/such.yaml"], "such.yaml"),
        (
            ["replay", "/no/cmds.csv", "-m", BUNDLED, "--start", "0,0,0", "--out", "x.csv"],
            "cmds.csv",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    assert needle in lines[0]
    assert "Traceback" not in result.output


def test_bad_config_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner: [unclosed\n")
    result = runner.invoke(
        app, ["race", "-p", "centreline-pp", "-m", BUNDLED, "--config", str(bad)]
    )
    assert result.exit_code == 2 and "bad.yaml" in result.output


def test_replay_matches_reference(reference_dir, real_maps_dir, tmp_path):
    import json

    meta = json.loads((reference_dir / "ref_open_loop_meta.json").read_text())
    start = meta["start_pose"]
    out = tmp_path / "trace.csv"
    result = runner.invoke(
        app,
        [
            "replay",
            str(reference_dir / "ref_open_loop_B_commands.csv"),
            "--map",
            "esp",
            "--maps-dir",
            str(real_maps_dir("esp")),
            "--start",
            f"{start['x']!r},{start['y']!r},{start['yaw']!r}",
            "--no-walls",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    ours = np.genfromtxt(out, delimiter=",", names=True)
    ref = np.genfromtxt(reference_dir / "ref_open_loop_B.csv", delimiter=",", names=True)
    assert ours.shape == ref.shape
    for col in ("x", "y", "delta", "v", "yaw_rate", "beta"):
        np.testing.assert_allclose(ours[col], ref[col], atol=1e-6, rtol=0)
    dyaw = np.angle(np.exp(1j * (ours["yaw"] - ref["yaw"])))
    assert np.abs(dyaw).max() < 1e-6
    # the replay's collision column uses the full body outline, the reference only corners:
    # ours must flag at least where the reference's corners did
    first_ref = int(np.argmax(ref["footprint_collision"] > 0))
    assert ours["collision"][: first_ref + 1].any()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["race", "-p", "ftg", "-m", BUNDLED, "--laps", "0"], "--laps"),
        (["race", "-p", "ftg", "-m", BUNDLED, "--bogus"], "--bogus"),
        (["race", "-p", "ftg", "-m", BUNDLED, "--set", "vehicle.mu=.nan"], "vehicle.mu"),
        (["race", "-p", "ftg", "-m", BUNDLED, "--out", __file__], "not a folder"),
    ],
)
def test_console_script_usage_errors_are_one_line(args, needle):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "lmrace", *args], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], lines
