"""Run folders: what race, profile and extract write is read back whole by read_run."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from lmrace.cli import app
from lmrace.core.results import (
    COMPUTE_COLUMNS,
    LAP_COLUMNS,
    METRIC_COLUMNS,
    NotARunError,
    lap_metrics,
    read_run,
)
from lmrace.core.simulator import TRACE_COLUMNS

runner = CliRunner()


def invoke(*args, code=0):
    result = runner.invoke(app, list(args))
    assert result.exit_code == code, result.output
    return result


@pytest.fixture(scope="module")
def race_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("race") / "run"
    invoke("race", "-p", "local-two-stage", "-m", "lmr1", "-n", "2", "--seed", "4",
           "--out", str(out), "--no-plots")  # fmt: skip
    return out


def test_read_run_round_trips_a_race(race_folder):
    run = read_run(race_folder)
    assert (run.kind, run.planner, run.map_name, run.seed) == ("race", "local-two-stage", "lmr1", 4)
    assert run.status == "complete" and run.meta["lmrace_version"]
    assert run.param("planner.mu") == 0.6 and run.param("lidar.num_beams") == 1080
    assert run.config().planner.mu == 0.6
    assert run.meta["machine"]["cores"] >= 1 and run.meta["command"]
    laps = run.laps
    assert list(laps.columns[: len(LAP_COLUMNS)]) == list(LAP_COLUMNS)
    assert set(METRIC_COLUMNS) | set(COMPUTE_COLUMNS) <= set(laps.columns)
    assert {"qp_failures", "fallbacks"} <= set(laps.columns)
    assert len(laps) == 2
    np.testing.assert_allclose(laps["start_s"], run.meta["start_s"], atol=1e-6)
    assert (laps["perception_median_ms"] > 0).all() and (laps["compute_p99_ms"] > 0).all()
    assert laps["localisation_median_ms"].isna().all()  # the local planner has no filter
    for lap in (0, 1):
        trace = run.trace(lap)
        assert list(trace.columns) == list(TRACE_COLUMNS)
        assert len(trace) == laps["steps"][lap]
        metrics = lap_metrics(trace.to_numpy(), 0.04)
        for key, value in metrics.items():
            assert laps[key][lap] == pytest.approx(value, abs=1e-6)
    with pytest.raises(NotARunError):
        run.trace(7)


def test_aggressiveness_columns_are_physical(race_folder):
    laps = read_run(race_folder).laps
    # the speed profile plans for mu * 8.5 = 5.1 m/s^2; the car is measured, not planned
    assert (laps["lat_acc_p50_mps2"] < laps["lat_acc_p99_mps2"]).all()
    assert (laps["lat_acc_p99_mps2"].between(2.0, 30.0)).all()
    assert (laps["brake_peak_mps2"].between(1.0, 25.0)).all()
    assert (laps["steer_change_mean_rad"] > 0).all()


def test_read_run_round_trips_a_profile(tmp_path):
    out = tmp_path / "prof"
    invoke("profile", "-p", "ftg", "-m", "lmr1", "--out", str(out),
           "--set", "simulator.time_limit=3", code=1)  # fmt: skip (the lap times out: exit 1)
    run = read_run(out)
    assert run.kind == "profile"
    assert {"planner_total", "planning", "scan", "physics"} <= set(run.timing["component"])
    assert run.laps["planning_median_ms"][0] > 0
    assert pd.isna(run.laps["perception_median_ms"][0])


def test_read_run_refuses_what_is_not_a_run(tmp_path):
    with pytest.raises(NotARunError):
        read_run(tmp_path)
    (tmp_path / "run.yaml").write_text("just: a mapping\n")
    with pytest.raises(NotARunError):
        read_run(tmp_path)


def test_lap_metrics_of_a_known_trace():
    n = 11
    trace = np.zeros((n, len(TRACE_COLUMNS)))
    trace[:, TRACE_COLUMNS.index("v")] = np.linspace(8.0, 4.0, n)  # 0.4 m/s per 0.04 s
    trace[:, TRACE_COLUMNS.index("yaw_rate")] = 0.5
    trace[:, TRACE_COLUMNS.index("steer_cmd")] = 0.05 + np.arange(n) * 0.01
    trace[:, TRACE_COLUMNS.index("speed_cmd")] = 8.0  # top speed at once, from rest
    m = lap_metrics(trace, 0.04)
    assert m["brake_peak_mps2"] == pytest.approx(10.0)
    assert m["lat_acc_p50_mps2"] == pytest.approx(3.0)
    # the first change is from the zero commands of the car at rest
    assert m["steer_change_mean_rad"] == pytest.approx((0.05 + 10 * 0.01) / n)
    assert m["speed_change_mean_mps"] == pytest.approx(8.0 / n)
    ramp = trace.copy()
    ramp[:, TRACE_COLUMNS.index("speed_cmd")] = np.minimum(np.arange(1, n + 1) * 2.0, 8.0)
    assert lap_metrics(ramp, 0.04)["speed_change_mean_mps"] == pytest.approx(8.0 / n)


@pytest.mark.parametrize("asked_to_stop", [False, True])
def test_an_exception_mid_race_closes_the_folder_with_its_cause(tmp_path, asked_to_stop):
    """A failure closes the run as ``failed``; the same exception after the caller's stop
    request (a signal inside a compiled module's import) as ``interrupted``."""
    import yaml

    from lmrace.core.experiment import RaceInterrupted, race_into, resolve_config
    from lmrace.core.maps.discovery import BUNDLED_MAPS_DIR, load
    from lmrace.core.planners.registry import planner_spec

    spec = planner_spec("centreline-pp")
    circuit = load("lmr1", [BUNDLED_MAPS_DIR])
    steps = {"n": 0}

    def on_step(lap: int, t: float) -> None:
        steps["n"] += 1
        if steps["n"] == 50:
            raise ImportError("initialization failed")

    folder = tmp_path / "run"
    expected = RaceInterrupted if asked_to_stop else ImportError
    def is_stop(exc: BaseException) -> bool:  # the CLI's rule, with the flag given
        return asked_to_stop or isinstance(exc, KeyboardInterrupt)

    with pytest.raises(expected):
        race_into(folder, circuit, spec, resolve_config(spec), 2, on_step=on_step,
                  is_stop=is_stop)  # fmt: skip
    meta = yaml.safe_load((folder / "run.yaml").read_text())
    assert meta["status"] == ("interrupted" if asked_to_stop else "failed")
    assert meta["laps_done"] == 0
    assert not any((folder / "traces").iterdir())
