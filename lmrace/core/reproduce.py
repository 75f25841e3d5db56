"""``lmrace reproduce``: the paper's whole evaluation from one experiment definition.

:func:`reproduce` reads ``configs/experiments/paper.yaml`` (:func:`load_plan`) and, under one
output folder, runs in order:

1. ``train/<algo>_<map>/``: the end-to-end agents (when the learning extra is installed and
   training is not skipped);
2. ``races/<run>/``: every registered planner of the definition on every track, through
   :func:`lmrace.core.sweep.run_grid` (workers or a Dask cluster); the learned planners race
   the policies of step 1;
3. ``extract/``: the local-map study (Table I);
4. ``profile/<planner>_<map>/``: one timed lap per planner (the computation figure);
5. ``report/``: :func:`lmrace.core.report.build.write_report` over all of it.

Every step is resumable: a run whose folder holds an identical finished run (the same
fingerprint: parameters, track, seed, code version) is not run again, so a second call
only re-writes the report.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from lmrace.core.sweep import RunRecord, RunRequest, load_experiment, run_grid

RACES_DIR, EXTRACT_DIR, PROFILE_DIR, TRAIN_DIR, REPORT_DIR = (
    "races", "extract", "profile", "train", "report",
)  # fmt: skip
LEARNED = ("td3", "sac")
"""Planners that race a policy trained by the ``train`` section."""


@dataclass
class Plan:
    """What to run: the race requests and the extract, profile and train sections."""

    races: list[RunRequest]
    config_file: str | None
    extract: dict[str, Any] = field(default_factory=dict)
    profile: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)


def load_plan(path: Path, laps: int | None = None) -> Plan:
    """Read an experiment definition with its extract / profile / train sections."""
    experiment = load_experiment(path)
    config = experiment.doc.get("config")
    config_file = str((Path(path).parent / config).resolve()) if config else None
    races = experiment.requests
    if laps is not None:
        races = [RunRequest(r.planner, r.map, laps, r.seed, r.overrides, r.config_file)
                 for r in races]  # fmt: skip
    return Plan(
        races,
        config_file,
        dict(experiment.doc.get("extract") or {}),
        dict(experiment.doc.get("profile") or {}),
        dict(experiment.doc.get("train") or {}),
    )


@dataclass
class Outcome:
    """What :func:`reproduce` did."""

    records: list[RunRecord] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    report: Path | None = None


Notify = Callable[[str], None]


def _fingerprint(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _finished(folder: Path, fingerprint: str) -> bool:
    """Whether ``folder`` holds a complete run with ``fingerprint``."""
    from lmrace.core.results import NotARunError, read_run

    try:
        run = read_run(folder)
    except NotARunError:
        return False
    return run.status == "complete" and run.meta.get("fingerprint") == fingerprint


def reproduce(
    plan: Plan,
    out: Path,
    track_folders: Sequence[Path],
    jobs: int = 1,
    dask_address: str | None = None,
    skip_train: bool = False,
    notify: Notify = lambda message: None,
    on_race: Callable[[RunRecord], None] | None = None,
    command: Sequence[str] = (),
) -> Outcome:
    """Run the plan under ``out`` (module docstring) and write the report."""
    from lmrace.core.planners.registry import planner_registry
    from lmrace.core.report.build import write_report

    out = Path(out)
    outcome = Outcome()
    registry = planner_registry()
    policies = {} if skip_train else _train(plan, out, track_folders, notify, outcome, command)
    requests = []
    for request in plan.races:
        if request.planner not in registry:
            outcome.skipped.append(f"{request.planner}: not a registered planner")
            continue
        if request.planner in LEARNED:
            policy = policies.get(request.planner) or _existing_policy(out, plan, request.planner)
            if policy is None:
                outcome.skipped.append(f"{request.planner} on {request.map}: no trained policy")
                continue
            request = RunRequest(request.planner, request.map, request.laps, request.seed,
                                 (*request.overrides, f"planner.model={policy}"),
                                 request.config_file)  # fmt: skip
        requests.append(request)
    notify(f"racing {len(requests)} runs")
    outcome.records = run_grid(
        requests, track_folders, out / RACES_DIR, jobs, dask_address, on_race, command
    )
    if plan.extract:
        _extract(plan, out, track_folders, notify, outcome, command)
    if plan.profile:
        _profile(plan, out, track_folders, registry, requests, notify, outcome, command)
    notify("writing the report")
    parts = [out / d for d in (RACES_DIR, EXTRACT_DIR, PROFILE_DIR, TRAIN_DIR)]
    outcome.report = write_report([p for p in parts if p.is_dir()], out / REPORT_DIR).folder
    return outcome


def _existing_policy(out: Path, plan: Plan, algo: str) -> Path | None:
    from lmrace.core.rl.train import POLICY_FILE

    path = out / TRAIN_DIR / f"{algo}_{plan.train.get('map', 'gbr')}" / POLICY_FILE
    return path if path.is_file() else None


def _train(plan, out, track_folders, notify, outcome, command) -> dict[str, Path]:
    """Train every algorithm of the plan's train section; return algo -> policy file."""
    section = plan.train
    if not section:
        return {}
    try:
        from lmrace.core.rl import MissingExtraError, require_rl

        require_rl()
    except MissingExtraError as exc:  # the learning extra is optional: say so and carry on
        outcome.skipped.append(f"training: {exc}")
        return {}
    from lmrace.core.maps import load
    from lmrace.core.rl.train import POLICY_FILE, load_settings, train, write_training
    from lmrace.core.runs import circuit_digest, prepare_folder, source_version

    circuit = load(str(section.get("map", "gbr")), track_folders)
    policies = {}
    for algo in section.get("algos", LEARNED):
        settings = load_settings(algo, int(section.get("steps", 60000)),
                                 int(section.get("seed", 12345)),
                                 overrides=list(section.get("set") or []))  # fmt: skip
        folder = out / TRAIN_DIR / f"{algo}_{circuit.name}"
        fingerprint = _fingerprint(
            {"settings": asdict(settings), "track": circuit_digest(circuit),
             "version": source_version()}
        )  # fmt: skip
        if _finished(folder, fingerprint) and (folder / POLICY_FILE).is_file():
            outcome.reused.append(str(folder))
        else:
            notify(f"training {algo} on {circuit.name} ({settings.steps} steps)")
            prepare_folder(folder, "force" if folder.exists() else "new", "", 0)
            result = train(circuit, settings)
            write_training(result, folder, command=command, fingerprint=fingerprint)
        policies[algo] = folder / POLICY_FILE
    return policies


def _extract(plan, out, track_folders, notify, outcome, command) -> None:
    from lmrace.core.extraction import resolve_study_config, run_study
    from lmrace.core.maps import load
    from lmrace.core.results import write_study
    from lmrace.core.runs import circuit_digest, prepare_folder, source_version

    section = plan.extract
    config_file = Path(plan.config_file) if plan.config_file else None
    cfg = resolve_study_config(config_file, (), laps=int(section.get("laps", 1)))
    circuits = [load(str(m), track_folders) for m in section.get("maps", ["aut", "esp", "gbr"])]
    fingerprint = _fingerprint({"config": cfg.to_dict(), "version": source_version(),
                                "tracks": [circuit_digest(c) for c in circuits]})  # fmt: skip
    folder = out / EXTRACT_DIR
    if _finished(folder, fingerprint):
        outcome.reused.append(str(folder))
        return
    notify("local-map study")
    prepare_folder(folder, "force" if folder.exists() else "new", "", 0)
    result = run_study(circuits, cfg)
    write_study(result, folder, command=command, fingerprint=fingerprint)


def _profile(plan, out, track_folders, registry, requests, notify, outcome, command) -> None:
    from lmrace.core.experiment import profile_into, resolve_config
    from lmrace.core.maps import load

    map_name = str(plan.profile.get("map", "esp"))
    circuit = load(map_name, track_folders)
    seen = set()
    for request in requests:
        if request.planner in seen:
            continue
        seen.add(request.planner)
        spec = registry[request.planner]
        config_file = Path(request.config_file) if request.config_file else None
        cfg = resolve_config(spec, config_file, request.overrides, request.seed)
        folder = out / PROFILE_DIR / f"{request.planner}_{map_name}"
        notify(f"profiling {request.planner} on {map_name}")
        profile_into(folder, circuit, spec, cfg, "reuse", command)
