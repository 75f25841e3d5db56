"""The configuration files under configs/: every planner loads them, and author.yaml gives
the author-parity behaviour that the individual switches give."""

from __future__ import annotations

from pathlib import Path

import pytest

from lmrace.core.config import ConfigError, load_layers, read_yaml
from lmrace.core.experiment import resolve_config, run_race
from lmrace.core.maps import find_track, load_circuit
from lmrace.core.planners.registry import planner_registry, planner_spec
from lmrace.core.sweep import load_experiment

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
FILES = sorted(CONFIGS.glob("*.yaml"))


def test_the_configuration_files_exist():
    assert {p.name for p in FILES} >= {"paper.yaml", "author.yaml"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
@pytest.mark.parametrize("name", sorted(planner_registry()))
def test_every_planner_resolves_every_file(path, name):
    spec = planner_spec(name)
    cfg = resolve_config(spec, path)
    section = read_yaml(path).get("planners", {}).get(name, {})
    for key, value in section.items():
        if not isinstance(value, dict):
            assert getattr(cfg.planner, key) == pytest.approx(value), key


def test_paper_yaml_sets_the_papers_friction():
    paper = CONFIGS / "paper.yaml"
    assert resolve_config(planner_spec("local-two-stage"), paper).planner.mu == 0.6
    assert resolve_config(planner_spec("global-two-stage"), paper).planner.mu == 0.7


def test_planners_section_is_per_planner_and_overrides_win(tmp_path):
    user = tmp_path / "c.yaml"
    user.write_text("planners:\n  local-two-stage: {mu: 0.5}\nplanner: {v_max: 7.0}\n")
    local = resolve_config(planner_spec("local-two-stage"), user, ["planner.mu=0.55"]).planner
    assert (local.mu, local.v_max) == (0.55, 7.0)
    layers = load_layers(user, planner_name="ftg")
    assert layers["planner"] == {"v_max": 7.0}
    user.write_text("planners:\n  ftg: 3\n")
    with pytest.raises(ConfigError, match="planners.ftg"):
        load_layers(user, planner_name="ftg")
    user.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        load_layers(user)


def test_experiment_definitions_load():
    experiment = load_experiment(CONFIGS / "experiments" / "table2.yaml")
    planners = {(r.planner, r.overrides) for r in experiment.requests}
    assert ("local-two-stage", ("planner.mu=0.6",)) in planners
    assert ("global-two-stage", ("planner.mu=0.7",)) in planners
    assert {r.map for r in experiment.requests} == {"aut", "esp", "gbr"}
    for request in experiment.requests:
        resolve_config(planner_spec(request.planner), Path(request.config_file), request.overrides)


AUTHOR_SWITCHES = [
    "planner.end_speed=free",
    "planner.start_anchor=centreline",
    "planner.steer_cap_accel=0",
    "planner.steer_cap_share=null",
    "planner.lookahead_const=0.3",
    "planner.lookahead_speed=0.2",
    "planner.consistency_weight=0",
    "planner.map_memory=false",
    "planner.speed_headroom=0",
    "planner.speed_filter=0",
    "planner.hidden_corner=0",
    "planner.clearance_reach=0",
    "planner.qp_retries=0",
    "planner.localmap.wall_choice=first_last",
    "planner.localmap.arclength_window=1",
    "planner.localmap.clip_short_ends=false",
    "planner.localmap.w_max=2.5",
    "planner.localmap.width_source=nominal",
    "simulator.edge_points=0",
]


@pytest.mark.slow
def test_author_yaml_is_the_author_switches_on_esp(real_maps_dir):
    circuit = load_circuit(find_track("esp", [real_maps_dir("esp")]))
    spec = planner_spec("local-two-stage")
    by_file = resolve_config(spec, CONFIGS / "author.yaml")
    by_switches = resolve_config(spec, None, AUTHOR_SWITCHES)
    assert by_file == by_switches
    authors = run_race(circuit, spec, by_file, 1).laps[0]
    ours = run_race(circuit, spec, resolve_config(spec), 1).laps[0]
    assert ours.status == "complete"
    # without the steering speed cap (the author's local planner had none) it leaves the
    # track in the first corner: a result of author parity, recorded, not hidden
    assert authors.status == "crash" and authors.lap_time < 10.0


@pytest.mark.slow
def test_author_parity_ftg_crashes_on_aut_where_the_authors_did(real_maps_dir):
    """The paper's notebook: the author's FTG crashed on aut lap 0 at 33.2 % (6.92 s)."""
    circuit = load_circuit(find_track("aut", [real_maps_dir("aut")]))
    spec = planner_spec("ftg")
    log = run_race(circuit, spec, resolve_config(spec, CONFIGS / "author.yaml"), 1).laps[0]
    assert log.status == "crash"
    assert 0.28 < log.progress / circuit.track.length < 0.38
    assert 6.0 < log.lap_time < 7.5
    fixed = run_race(circuit, spec, resolve_config(spec), 1).laps[0]
    assert fixed.status == "complete"
