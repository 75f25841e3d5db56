"""The frontier: best safe settings on saturating tyres, and the physical limit."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from lmrace.core.frontier import KNOBS, best_settings, frontier_requests, physical_limit
from lmrace.core.maps import BUNDLED_MAPS_DIR, load


def row(setting, seed, laps, completed, time, a_y=9.0, planner="p", map_name="m"):
    return {"planner.mu": setting, "planner": planner, "map": map_name, "seed": seed,
            "laps": laps, "completed": completed, "lap_time_s": time,
            "lat_acc_p99_mps2": a_y, "error": ""}  # fmt: skip


def test_the_best_safe_setting_is_the_fastest_that_completes_every_lap():
    rows = [
        row("0.5", 1, 5, 5, 20.0), row("0.5", 2, 5, 5, 20.2),
        row("0.7", 1, 5, 5, 18.0), row("0.7", 2, 5, 5, 18.4, a_y=11.0),
        row("0.9", 1, 5, 5, 16.0), row("0.9", 2, 5, 4, 16.5),  # one crash: not safe
    ]  # fmt: skip
    (best,) = best_settings(rows, "planner.mu")
    assert best["setting"] == "0.7"
    assert best["lap_time_s"] == pytest.approx(18.2) and best["laps"] == 10
    assert best["lat_acc_p99_mps2"] == pytest.approx(10.0)
    assert best["at_top"] is False  # 0.9 was tried
    (none,) = best_settings([row("0.9", 1, 5, 3, 16.0)], "planner.mu")
    assert none["setting"] is None and math.isnan(none["lap_time_s"])


def test_a_best_setting_at_the_top_of_the_grid_says_so():
    rows = [row("0.5", 1, 5, 5, 20.0), row("0.7", 1, 5, 5, 18.0), row("0.65", 1, 5, 5, 19.0)]
    (best,) = best_settings(rows, "planner.mu")
    assert best["setting"] == "0.7" and best["at_top"] is True
    from lmrace.core.report.frontier import frontier_markdown

    table = frontier_markdown([{**best, "road_mu": 0.7, "knob": "planner.mu", "limit_s": 15.0,
                                "gap_to_limit_pct": 20.0}])  # fmt: skip
    assert "planner.mu = 0.7, the largest tried" in table


def test_every_run_of_a_frontier_has_saturating_tyres_at_the_road_friction():
    keys, requests = frontier_requests("ftg", ["a", "b"], 0.7, seeds=5, laps=5)
    assert keys == (KNOBS["ftg"].key,)
    assert len(requests) == len(KNOBS["ftg"].values) * 2 * 5
    assert all({"vehicle.tyre=saturating", "vehicle.mu=0.7"} <= set(r.overrides)
               for r in requests)  # fmt: skip


def test_every_knob_and_fixed_setting_is_a_field_of_its_planner():
    import dataclasses

    from lmrace.core.planners.registry import planner_spec

    for name, knob in KNOBS.items():
        fields = {f.name for f in dataclasses.fields(planner_spec(name).config_cls)}
        for key in (*knob.keys, *(item.split("=")[0] for item in knob.fixed)):
            section, field = key.split(".")
            assert section == "planner" and field in fields, (name, key)


def test_fixed_settings_come_before_the_users_overrides():
    _, requests = frontier_requests("ftg", ["a"], 0.7, seeds=1, laps=1,
                                    overrides=("planner.fast_speed=4.0",))  # fmt: skip
    order = list(requests[0].overrides)
    assert order.index("planner.fast_speed=3.5") < order.index("planner.fast_speed=4.0")


def test_the_physical_limit_grows_as_the_road_gets_slippery():
    track = load("lmr1", [BUNDLED_MAPS_DIR]).track
    dry, wet = physical_limit(track, 1.0), physical_limit(track, 0.5)
    assert 5.0 < dry < wet < 60.0


def test_frontier_end_to_end_on_a_small_grid(tmp_path):
    out = tmp_path / "frontier"
    proc = subprocess.run(
        [sys.executable, "-m", "lmrace", "frontier", "-p", "ftg", "--maps", "lmr1",
         "--values", "6.5,11.53", "--seeds", "1", "--laps", "1", "--road-mu", "0.7",
         "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    text = (out / "frontier.md").read_text()
    assert "| 0.7 | ftg | lmr1 |" in text
    assert (out / "frontier_lmr1_mu0.7.png").read_bytes()[:4] == b"\x89PNG"
    assert len((out / "frontier.csv").read_text().splitlines()) == 1 + 2


def test_a_variant_is_swept_with_every_setting_and_the_best_is_taken_over_both():
    keys, requests = frontier_requests("global-two-stage", ["a"], 0.7, ["0.7", "0.8"], 2, 1)
    assert keys == ("planner.mu", "planner.ax_max")
    combos = {tuple(o for o in r.overrides if o.split("=")[0] in keys) for r in requests}
    assert len(requests) == 2 * len(KNOBS["global-two-stage"].variant[1]) * 2
    assert ("planner.mu=0.8", "planner.ax_max=4.0") in combos

    def run(mu, ax, seed, done, time):
        return {**row(mu, seed, 5, done, time), "planner.ax_max": ax}

    rows = [
        run("0.7", "5.0", 1, 5, 20.0), run("0.7", "4.0", 1, 5, 20.5),
        run("0.8", "5.0", 1, 4, 19.0),  # a crash: not safe
        run("0.8", "4.0", 1, 5, 19.6),
    ]  # fmt: skip
    (best,) = best_settings(rows, keys)
    assert (best["setting"], best["variant"]) == ("0.8", "planner.ax_max=4.0")
    assert best["lap_time_s"] == pytest.approx(19.6)
