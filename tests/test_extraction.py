"""The local-map extraction study (``lmrace.core.extraction``) and ``lmrace extract``.

Runs on the bundled generated track ``lmr1`` (90 m, so a full lap at 3 m/s is ~750
scans and a couple of seconds), plus one full lap on the paper's ``aut`` when
``$LMRACE_MAPS`` provides it (the issue's Done-when targets).
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from lmrace.cli import app
from lmrace.core.config import ConfigError, LidarConfig
from lmrace.core.extraction import (
    MIN_MAP_LENGTH,
    STATS_COLUMNS,
    STEP_COLUMNS,
    ExtractionProbe,
    accuracy,
    default_figure_step,
    resolve_study_config,
    run_map,
    run_study,
    stats_row,
)
from lmrace.core.localmap import LocalMap, extract, to_vehicle_frame
from lmrace.core.maps import BUNDLED_MAPS_DIR, load
from lmrace.core.planners.base import MapObservation
from lmrace.core.results import read_run, write_study
from lmrace.core.timing import TIMING_COLUMNS, Timers

BUNDLED = "lmr1"
"""A bundled generated track: 90 m long, 2 m wide (half-width 1.0 m)."""
SHORT_RUN = "simulator.time_limit=6"
"""Cuts the lap to 6 s (150 scans) for the quick tests."""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
VISIBLE_ERR_MAX = 0.10
"""The issue's target: mean centre error of the visible part per map (m)."""
LENGTH_RANGE = (8.0, 14.0)
"""The issue's target range of the mean local-map length on the paper's tracks (m)."""
OUTPUTS = (
    "localmap_steps.csv",
    "localmap_stats.csv",
    "localmap_stats.md",
    "timing.csv",
    "run.yaml",
)


@pytest.fixture(scope="module")
def circuit():
    return load(BUNDLED, [BUNDLED_MAPS_DIR])


@pytest.fixture(scope="module")
def short_study(circuit):
    config = resolve_study_config(overrides=[SHORT_RUN])
    return run_study([circuit], config)


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


def assert_user_error(result, *fragments: str) -> None:
    """Exit 2, one line on stderr starting with ``error:``, no traceback."""
    assert result.exit_code == 2, (result.stdout, result.stderr, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in result.output + result.stderr
    for fragment in fragments:
        assert fragment in lines[0]


# --------------------------------------------------------------------------- configuration


def test_config_routes_overrides_to_localmap_and_run(tmp_path: Path) -> None:
    user = tmp_path / "user.yaml"
    user.write_text("localmap:\n  w_max: 2.2\nplanner:\n  lookahead_const: 1.2\n")
    cfg = resolve_study_config(
        user, ["localmap.track_width=1.9", "simulator.time_limit=9"], seed=7, speed=2.5
    )
    assert cfg.localmap.w_max == 2.2
    assert cfg.localmap.track_width == 1.9
    assert cfg.run.planner.lookahead_const == 1.2
    assert cfg.run.simulator.time_limit == 9.0
    assert cfg.seed == 7
    assert cfg.speed == 2.5
    doc = cfg.to_dict()
    assert doc["localmap"]["w_max"] == 2.2 and doc["config"]["planner"]["speed"] == 2.5


def test_config_defaults_are_the_paper_study() -> None:
    cfg = resolve_study_config()
    assert cfg.speed == 3.0
    assert cfg.laps == 1
    assert cfg.driver == "centreline-pp"


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"overrides": ["localmap.nokey=1"]}, "localmap.nokey"),
        ({"overrides": ["localmap.w_max=-1"]}, "w_max"),
        ({"overrides": ["nosection.key=1"]}, "unknown section"),
        ({"overrides": ["localmap.max_range=40"]}, "lidar.max_range"),
        ({"speed": 0.0}, "speed"),
        ({"laps": 0}, "laps"),
    ],
)
def test_config_errors(kwargs: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        resolve_study_config(**kwargs)


def test_config_file_with_unknown_section(tmp_path: Path) -> None:
    user = tmp_path / "user.yaml"
    user.write_text("plannerz:\n  speed: 2\n")
    with pytest.raises(ConfigError, match="unknown section 'plannerz'"):
        resolve_study_config(user)


# --------------------------------------------------------------------------- accuracy


def _true_local_map(track, pose, s0: float, length: float, shift: float = 0.0) -> LocalMap:
    """A local map lying exactly on the true track (optionally shifted left by ``shift``)."""
    s = s0 + np.arange(0.0, length, 0.4)
    centre = track.at(s) + shift * track.normal_at(s)
    widths = track.widths_at(s)
    projected = s > s0 + length / 2
    return LocalMap(
        centre=to_vehicle_frame(centre, pose),
        widths=widths,
        normals=np.zeros_like(centre),
        s=s - s0,
        projected=projected,
    )


def test_accuracy_is_zero_on_the_truth_and_the_shift_otherwise(circuit) -> None:
    track = circuit.track
    poses = np.array([track.pose_at(s) for s in (5.0, 40.0)])
    exact = [_true_local_map(track, p, s, 8.0) for p, s in zip(poses, (5.0, 40.0), strict=True)]
    acc = accuracy(track, poses, exact)
    for key in ("centre_err_mean_m", "centre_err_visible_m", "centre_err_projected_m"):
        np.testing.assert_allclose(acc[key], 0.0, atol=1e-6)
    np.testing.assert_allclose(acc["width_err_mean_m"], 0.0, atol=1e-6)
    shift = 0.1
    moved = [_true_local_map(track, poses[0], 5.0, 8.0, shift), LocalMap.empty("nothing")]
    acc = accuracy(track, poses, moved)
    np.testing.assert_allclose(acc["centre_err_mean_m"][0], shift, atol=1e-6)
    np.testing.assert_allclose(acc["width_err_mean_m"][0], shift, atol=1e-6)
    assert np.isnan(acc["centre_err_mean_m"][1])
    assert acc["n_points"][1] == 0


# --------------------------------------------------------------------------- the probe


def test_probe_returns_the_drivers_action_and_records(circuit) -> None:
    from lmrace.core.lidar import ScanSimulator
    from lmrace.core.planners.base import build_planner
    from lmrace.core.planners.registry import planner_spec

    cfg = resolve_study_config()
    spec = planner_spec("centreline-pp")
    pose = circuit.track.pose_at(3.0)
    scan = ScanSimulator(circuit.grid, cfg.run.lidar).scan(pose, None)
    obs = MapObservation(scan=scan, speed=3.0, pose=pose)
    plain = build_planner(spec, cfg.run, track=circuit.track)
    timers = Timers()
    probe = ExtractionProbe(
        build_planner(spec, cfg.run, track=circuit.track),
        LidarConfig().angles(),
        cfg.localmap,
        timers,
    )
    plain.reset()
    probe.reset()
    assert probe.plan(obs) == plain.plan(obs)
    scans, poses, maps = probe.take()
    assert len(scans) == len(maps) == 1 and poses.shape == (1, 3)
    assert maps[0].total_m > MIN_MAP_LENGTH
    assert timers.samples_us("extraction").shape == (1,)
    assert probe.take()[2] == []


# --------------------------------------------------------------------------- the study


def test_short_study_columns_and_accuracy(short_study) -> None:
    study = short_study.maps[0]
    assert study.n_steps == len(study.laps[0].trace)
    assert study.n_steps >= 100
    assert set(STEP_COLUMNS) - {"map"} <= set(study.columns)
    np.testing.assert_array_equal(study.columns["step"], np.arange(study.n_steps))
    assert np.all(np.diff(study.columns["progress_m"]) > 0.0)
    row = stats_row(study)
    assert list(row) == list(STATS_COLUMNS)
    assert row["n_empty"] == 0
    assert row["min_m"] > MIN_MAP_LENGTH
    assert row["centre_err_visible_mean_m"] < VISIBLE_ERR_MAX
    assert row["centre_err_mean_m"] < 2 * VISIBLE_ERR_MAX
    assert row["width_err_mean_m"] < VISIBLE_ERR_MAX
    assert study.extraction_ns.shape == (study.n_steps,)
    lm = study.figure.local_map
    assert lm.visible_m > 0.0 and lm.projected_m > 0.0
    assert study.figure.step == default_figure_step(study.columns)


def test_write_study_files_and_columns(short_study, tmp_path: Path) -> None:
    written = write_study(short_study, tmp_path)
    assert all(p.exists() for p in written)
    for name in (*OUTPUTS, f"length_vs_curvature_{BUNDLED}.png", f"extraction_{BUNDLED}.png"):
        assert (tmp_path / name).is_file(), name
    for name in (f"length_vs_curvature_{BUNDLED}.png", f"extraction_{BUNDLED}.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC
    header, rows = read_csv(tmp_path / "localmap_steps.csv")
    assert header == list(STEP_COLUMNS)
    assert len(rows) == short_study.maps[0].n_steps
    assert all(r["map"] == BUNDLED and r["empty"] == "0" for r in rows)
    header, stats = read_csv(tmp_path / "localmap_stats.csv")
    assert header == list(STATS_COLUMNS)
    assert [r["map"] for r in stats] == [BUNDLED]
    assert int(stats[0]["n_scans"]) == len(rows)
    header, timing = read_csv(tmp_path / "timing.csv")
    assert header == list(TIMING_COLUMNS)
    assert [r["component"] for r in timing] == ["extraction", f"extraction/{BUNDLED}"]
    assert int(timing[0]["calls"]) == len(rows)
    assert "| map |" in (tmp_path / "localmap_stats.md").read_text()
    run = read_run(tmp_path)
    doc = run.meta
    assert run.kind == "extract" and run.planner == "centreline-pp"
    assert run.seed == short_study.config.seed
    assert doc["localmap"] == dataclasses.asdict(short_study.config.localmap)
    assert run.param("planner.speed") == 3.0
    assert doc["per_map"][BUNDLED]["figure_step"] == short_study.maps[0].figure.step
    steps = run.table("localmap_steps.csv")
    np.testing.assert_allclose(
        steps["total_m"].to_numpy(), short_study.maps[0].columns["total_m"], atol=1e-6
    )


def test_same_seed_same_numbers(circuit, short_study) -> None:
    again = run_map(circuit, short_study.config)
    first = short_study.maps[0].columns
    for key in ("s_m", "total_m", "visible_m", "centre_err_mean_m"):
        np.testing.assert_array_equal(again.columns[key], first[key])


def test_figure_step_choice_and_out_of_range(circuit, short_study) -> None:
    cfg = short_study.config
    chosen = run_map(circuit, cfg, figure_step=10)
    assert chosen.figure.step == 10 and chosen.note == ""
    again = extract(chosen.figure.scan, chosen.figure.angles, cfg.localmap)
    np.testing.assert_array_equal(again.centre, chosen.figure.local_map.centre)
    assert chosen.figure.local_map.total_m == chosen.columns["total_m"][10]
    far = run_map(circuit, cfg, figure_step=10**6)
    assert "outside" in far.note
    assert far.figure.step == default_figure_step(far.columns)


def test_two_laps_number_steps_across_laps(circuit) -> None:
    cfg = resolve_study_config(overrides=["simulator.time_limit=2"], laps=2)
    study = run_map(circuit, cfg)
    lap = study.columns["lap"]
    assert set(lap.tolist()) == {0, 1}
    np.testing.assert_array_equal(study.columns["step"], np.arange(study.n_steps))
    assert study.n_steps == sum(log.steps for log in study.laps)
    assert study.columns["progress_m"][lap == 1][0] == pytest.approx(0.0, abs=0.05)


# --------------------------------------------------------------------------- the CLI


def test_cli_full_lap_on_the_bundled_track(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["extract", "--maps", BUNDLED, "--out", str(out)], env={"LMRACE_MAPS": None}
    )
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    assert "Table I" in result.stdout
    for name in OUTPUTS:
        assert (out / name).is_file()
    _, stats = read_csv(out / "localmap_stats.csv")
    row = stats[0]
    assert int(row["n_empty"]) == 0
    assert int(row["n_scans"]) > 600  # the whole 90 m lap at 3 m/s, 0.04 s per scan
    assert float(row["centre_err_visible_mean_m"]) < VISIBLE_ERR_MAX


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--maps", f"{BUNDLED},nosuchtrack"], "unknown track 'nosuchtrack'"),
        (["--maps", BUNDLED, "--set", "localmap.nokey=1"], "localmap.nokey"),
        (["--maps", BUNDLED, "--set", "localmap.w_max=-1"], "w_max"),
        (["--maps", BUNDLED, "--speed", "0"], "speed"),
        (["--maps", " , "], "names no track"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path: Path, args, fragment) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["extract", *args, "--out", str(out)], env={"LMRACE_MAPS": None}
    )
    assert_user_error(result, fragment)
    assert not out.exists()


def test_real_track_aut_meets_the_targets(real_maps_dir, tmp_path: Path) -> None:
    """A whole lap of aut at 3 m/s (~800 scans, a few seconds): the issue's targets."""
    folder = real_maps_dir("aut")
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app,
        ["extract", "--maps", "aut", "--out", str(out), "--maps-dir", str(folder)],
    )
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    _, stats = read_csv(out / "localmap_stats.csv")
    row = stats[0]
    assert int(row["n_empty"]) == 0
    assert float(row["min_m"]) > MIN_MAP_LENGTH
    assert LENGTH_RANGE[0] <= float(row["mean_m"]) <= LENGTH_RANGE[1]
    assert float(row["centre_err_visible_mean_m"]) < VISIBLE_ERR_MAX
    assert (out / "extraction_aut.png").read_bytes()[:8] == PNG_MAGIC
    assert (out / "length_vs_curvature_aut.png").read_bytes()[:8] == PNG_MAGIC
