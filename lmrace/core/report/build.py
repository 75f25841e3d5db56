"""``lmrace report``: every table and figure of the paper from run folders, in ``report.md``.

:func:`write_report` reads run folders only (it never races): Table II (lap times beside
the paper's for the same planner and friction, the % difference from the local two-stage
planner, the mean row, completion), the aggressiveness and compute of every planner, the
normalised lap-time chart, trajectories coloured by speed, speed against progress, the
computation-time chart, the local racing lines, Table I and the training curves when such
runs are present, and a list of what is absent.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.io import write_text_atomic
from lmrace.core.report import paper_figures as pf
from lmrace.core.report.collect import RunSet, find_runs, label, lap_frame
from lmrace.core.report.paper import DERIVED, LAP_TIMES, PAPER_MAPS
from lmrace.core.report.tables import REFERENCE, markdown, summarise, table_i, table_ii

if TYPE_CHECKING:
    import pandas as pd

    from lmrace.core.results import Run

REPORT_FILE = "report.md"
README_BEGIN = "<!-- lmrace report: begin -->"
README_END = "<!-- lmrace report: end -->"
"""The markers around the README's generated results table."""
PAPER_PLANNERS = tuple(dict.fromkeys(p for p, _ in LAP_TIMES))
"""The paper's planners (Table II and the normalised figure)."""
TRAJECTORY_FIGURES = (
    ("esp", ("ftg", "td3", "local-mpcc"), 0, "FTG, end-to-end and local MPCC on esp"),
    ("gbr", ("global-two-stage", "local-two-stage"), 3, "Global and local two-stage on gbr"),
)  # fmt: skip
"""(map, planners, lap, title) of the trajectory figures (the paper's)."""
SPEED_FIGURE = ("aut", ("global-two-stage", "local-two-stage"), 0)
"""(map, planners, lap) of the speed-against-progress figure."""
COMPUTE_MAP = "esp"
"""The paper measured computation on esp."""


@dataclass
class Report:
    """What :func:`write_report` wrote and what it could not."""

    folder: Path
    files: list[Path] = field(default_factory=list)
    absent: list[str] = field(default_factory=list)
    summary: pd.DataFrame | None = None
    sources: str = ""
    """What the report was made from: run folders, code versions, machines (one line)."""


def _pick(runs: Sequence[Run], map_name: str, planner: str, lap: int) -> Run | None:
    """The run of ``planner`` on ``map_name`` with lap ``lap`` on disk, at the paper's mu
    when there is one."""
    from lmrace.core.report.paper import paper_lap_time

    candidates = [r for r in runs if r.planner == planner and r.map_name == map_name
                  and lap in set(r.laps["lap"])]  # fmt: skip
    candidates.sort(
        key=lambda r: paper_lap_time(r.planner, r.param("planner.mu"), map_name) is None
    )
    return candidates[0] if candidates else None


def _table_ii_markdown(t2: pd.DataFrame, maps: Sequence[str]) -> str:
    columns = {"planner": "planner (mu)"}
    for m in maps:
        columns[f"{m}_s"] = f"{m} (s)"
        columns[f"{m}_paper_s"] = f"{m} paper"
        columns[f"{m}_vs_paper_pct"] = f"{m} vs paper %"
        columns[f"{m}_done"] = f"{m} done"
    return markdown(t2, columns)


def _relative_markdown(t2: pd.DataFrame, maps: Sequence[str]) -> str:
    from lmrace.core.report.paper import paper_lap_time

    rows = []
    for _, row in t2.iterrows():
        rows.append({"planner": row["planner"], **{m: row[f"{m}_vs_local_pct"] for m in maps},
                     "mean": row["mean_vs_local_pct"]})  # fmt: skip
    ref = {m: paper_lap_time(*REFERENCE, m) for m in maps}
    paper_rows = []
    for (planner, mu), times in LAP_TIMES.items():
        if (planner, mu) == REFERENCE or (planner, mu) in DERIVED:
            continue
        pct = {m: 100.0 * (times[m] - ref[m]) / ref[m] for m in maps if m in times and ref[m]}
        mean = float(np.mean(list(pct.values()))) if pct else math.nan
        paper_rows.append({"planner": f"paper: {label(planner, mu)}", **pct, "mean": mean})
    import pandas as pd

    frame = pd.DataFrame(rows + paper_rows)
    return markdown(frame, {"planner": "planner", **{m: f"{m} %" for m in maps}, "mean": "mean %"})


def _behaviour_markdown(summary: pd.DataFrame) -> str:
    keys = zip(summary["planner"], summary["mu"], summary["localisation"], strict=True)
    frame = summary.assign(name=[label(p, m, loc) for p, m, loc in keys])
    return markdown(
        frame,
        {
            "name": "planner (mu)", "map": "map", "lap_time_s": "lap (s)",
            "completion": "completion", "lat_acc_p99_mps2": "a_y p99 (m/s^2)",
            "steer_change_mean_rad": "|d steer|/step (rad)",
            "speed_change_mean_mps": "|d speed|/step (m/s)",
            "compute_median_ms": "compute median (ms)", "compute_p99_ms": "compute p99 (ms)",
        },
        digits=3,
    )  # fmt: skip


def readme_table(
    summary: pd.DataFrame, maps: Sequence[str] = PAPER_MAPS, sources: str = ""
) -> str:
    """The README's results table: lap time, a_y p99 and compute per planner and track,
    beside the paper's time for the same planner and mu. Compute is the median over the
    tracks of each lap's median and p99 planner call (ms): the learned agents decide every
    ``action.repeat``-th period and hold their command between, so their median is a held
    call's and their p99 a decision's; ``sources`` (what it was made
    from, :attr:`Report.sources`) is the line above it."""
    from lmrace.core.report.paper import paper_lap_time

    lines = [f"{sources}", ""] if sources else []
    lines += [
        "| planner (mu) | "
        + " | ".join(f"{m} s (paper)" for m in maps)
        + " | a_y p99 (m/s^2) | ms/step median (p99) |",
        "|---|" + "---|" * (len(maps) + 2),
    ]  # fmt: skip
    for key, group in summary.groupby(["planner", "mu", "localisation"], dropna=False, sort=True):
        planner, mu, loc = key
        mu = None if mu is None or mu != mu else float(mu)
        cells = []
        for m in maps:
            hit = group[group["map"] == m]
            t = float(hit["lap_time_s"].iloc[0]) if len(hit) else math.nan
            done = (
                f" {int(hit['completed'].iloc[0])}/{int(hit['laps'].iloc[0])}"
                if len(hit) and hit["completed"].iloc[0] < hit["laps"].iloc[0]
                else ""
            )
            paper = paper_lap_time(planner, mu, m)
            cell = "-" if t != t else f"{t:.2f}{done}"
            cells.append(cell + ("" if paper is None else f" ({paper:.2f})"))
        a_y = (
            float(np.nanmedian(group["lat_acc_p99_mps2"]))
            if group["lat_acc_p99_mps2"].notna().any()
            else math.nan
        )
        ms, ms_p99 = (
            float(np.nanmedian(group[column])) if group[column].notna().any() else math.nan
            for column in ("compute_median_ms", "compute_p99_ms")
        )
        lines.append(
            f"| {label(planner, mu, loc)} | " + " | ".join(cells)
            + f" | {a_y:.1f} | {ms:.2f} ({ms_p99:.2f}) |"
        )  # fmt: skip
    return "\n".join(lines)


def update_readme(readme: Path, table: str) -> Path:
    """Replace the text between :data:`README_BEGIN` and :data:`README_END` by ``table``.

    Raises:
        ValueError: the README has no such markers.
    """
    text = readme.read_text(encoding="utf-8")
    if README_BEGIN not in text or README_END not in text:
        raise ValueError(f"{readme}: no '{README_BEGIN}' ... '{README_END}' block")
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    return write_text_atomic(readme, f"{head}{README_BEGIN}\n{table}\n{README_END}{tail}")


def write_report(folders: Sequence[Path], out: Path) -> Report:
    """Read every run below ``folders`` and write ``report.md`` and its figures in ``out``.

    Raises:
        NotARunError: a folder holds no run.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = find_runs(folders)
    report = Report(out)
    lines = ["# lmrace report", ""]
    lines += _sources(runs)
    report.sources = lines[2]
    if runs.races:
        lines += _races(runs, report)
    else:
        report.absent.append("no race runs: no lap-time tables or figures")
    if runs.extracts:
        lines += _extracts(runs, report)
    else:
        report.absent.append("no `lmrace extract` run: no Table I")
    if runs.trainings:
        lines += _trainings(runs, report)
    lines += ["## Absent", ""] + [f"- {a}" for a in report.absent] + [""] if report.absent else []
    report.files.insert(0, write_text_atomic(out / REPORT_FILE, "\n".join(lines) + "\n"))
    return report


def _sources(runs: RunSet) -> list[str]:
    versions = sorted(
        {str(r.meta.get("source_version") or r.meta.get("lmrace_version")) for r in runs.all}
    )
    machines = sorted(
        {
            "{} ({} cores)".format(r.meta.get("machine", {}).get("cpu"),
                                  r.meta.get("machine", {}).get("cores"))
            for r in runs.all
        }
    )
    return [
        f"From {len(runs.all)} run folders ({len(runs.races)} races, {len(runs.profiles)} "
        f"profiles, {len(runs.extracts)} local-map studies, {len(runs.trainings)} trainings); "
        f"lmrace {', '.join(versions)}; "
        f"machine: {'; '.join(machines)}.",
        "",
        "Every lap time is the mean of the completed laps (lap 0 from the start pose, then "
        "random starts shared by every planner). Every comparison with the paper is for "
        "the same planner at the same friction mu; the paper's MPCC and SAC times are read "
        "from its normalised figure (±0.01 s).",
        "",
    ]


def _races(runs: RunSet, report: Report) -> list[str]:
    laps = lap_frame(runs.races)
    summary = summarise(laps)
    report.summary = summary
    maps = [m for m in PAPER_MAPS if m in set(summary["map"])] or sorted(set(summary["map"]))
    others = sorted(set(summary["map"]) - set(PAPER_MAPS))
    t2 = table_ii(summary, maps)
    lines = [
        "## Table II: lap times (s)", "",
        "Each planner at the friction mu its speed profile assumed; `paper` is the paper's "
        "time for the same planner at the same mu; `done` completed / raced laps.", "",
        _table_ii_markdown(t2, maps), "",
        f"### % difference from the local two-stage planner at mu {REFERENCE[1]:g}", "",
        "lmrace's rows against lmrace's local two-stage planner; the paper's rows against the "
        "paper's (its abstract: 8.8 % FTG, 3.22 % TD3, -3.28 % global).", "",
        _relative_markdown(t2, maps), "",
        "## How hard and at what cost", "",
        "Median over the laps: the lateral acceleration p99 the car really reached, how much "
        "the commands changed per step, and the planner's compute per step.", "",
        _behaviour_markdown(summary), "",
        "## Figures", "",
    ]  # fmt: skip
    figures = []
    path = pf.plot_normalised_lap_times(summary, maps, out_path(report, "normalised_lap_times.png"))
    figures.append(("Normalised lap times", path))
    path = pf.plot_aggressiveness(summary, out_path(report, "aggressiveness.png"))
    figures.append(("Lap time against lateral acceleration", path))
    timed = summarise(lap_frame(runs.profiles)) if runs.profiles else summary
    on_compute = timed[timed["map"] == COMPUTE_MAP]
    if len(on_compute):
        source = "profiled laps" if runs.profiles else "race laps"
        title = f"Computation per planner step on {COMPUTE_MAP} ({source}, median)"
        path = pf.plot_compute(on_compute, out_path(report, "computation.png"), title=title)
        figures.append((f"Computation on {COMPUTE_MAP}", path))
    else:
        report.absent.append(f"no race on {COMPUTE_MAP}: no computation figure")
    for map_name, planners, lap, title in TRAJECTORY_FIGURES:
        picked = (_pick(runs.races, map_name, p, lap) or _pick(runs.races, map_name, p, 0)
                  for p in planners)  # fmt: skip
        chosen = [r for r in picked if r is not None]
        missing = [p for p in planners if all(r.planner != p for r in chosen)]
        if missing:
            report.absent.append(f"trajectories on {map_name}: no {', '.join(missing)} run")
        if chosen:
            lap_used = lap if all(lap in set(r.laps["lap"]) for r in chosen) else 0
            path = pf.plot_trajectories(
                chosen, lap_used, out_path(report, f"trajectories_{map_name}.png"), title
            )
            figures.append((title, path))
    map_name, planners, lap = SPEED_FIGURE
    chosen = [r for p in planners if (r := _pick(runs.races, map_name, p, lap)) is not None]
    if chosen:
        title = f"Speed profiles on {map_name}, lap {lap}"
        target = out_path(report, f"speed_{map_name}.png")
        path = pf.plot_speed_vs_progress(chosen, lap, target, title)
        figures.append((f"Speed against progress on {map_name}", path))
    plans = [r for r in runs.races if (r.folder / "local_plans.npz").is_file()]
    if plans:
        from lmrace.core.report.figures import load_plan_panels, plot_local_plans

        run = next((r for r in plans if r.map_name == "aut"), plans[0])
        panels = load_plan_panels(run.folder / "local_plans.npz")
        title = f"Local racing lines of {run.planner} on {run.map_name}"
        path = plot_local_plans(panels, out_path(report, "local_racing_lines.png"), title)
        figures.append(("Local racing lines", path))
    present = set(summary["planner"])
    for planner in PAPER_PLANNERS:
        if planner not in present:
            report.absent.append(f"planner {planner}: no run")
    for m in PAPER_MAPS:
        if m not in set(summary["map"]):
            report.absent.append(f"track {m}: no run")
    unfinished = summary[summary["completed"] < summary["laps"]]
    for _, row in unfinished.iterrows():
        report.absent.append(
            f"{label(row['planner'], row['mu'], row['localisation'])} on {row['map']}: "
            f"{int(row['completed'])}/{int(row['laps'])} laps completed"
        )
    report.files += [p for _, p in figures]
    lines += [f"### {title}\n\n![{title}]({p.name})\n" for title, p in figures]
    if others:
        lines += [f"Other tracks in the runs: {', '.join(others)} (in the tables above where "
                  "raced; the figures follow the paper's tracks).", ""]  # fmt: skip
    write_text_atomic(out_path(report, "summary.csv"), summary.to_csv(index=False))
    report.files.append(out_path(report, "summary.csv"))
    return lines


def out_path(report: Report, name: str) -> Path:
    return report.folder / name


def _extracts(runs: RunSet, report: Report) -> list[str]:
    t1 = table_i(runs.extracts)
    lines = [
        "## Table I: local map lengths (m)", "",
        "From `lmrace extract` (the centre-line driver at 3 m/s); the paper's values beside.", "",
        markdown(t1, {"map": "map", "scans": "scans", "empty": "empty", "mean_m": "mean",
                      "std_m": "std", "min_m": "min", "max_m": "max", "paper_mean_m": "paper mean",
                      "paper_std_m": "paper std", "paper_min_m": "paper min",
                      "paper_max_m": "paper max", "centre_err_mean_m": "centre error (m)"}),
        "",
    ]  # fmt: skip
    for run in runs.extracts:
        for png in sorted(run.folder.glob("length_vs_curvature_*.png")):
            target = out_path(report, png.name)
            shutil.copyfile(png, target)
            report.files.append(target)
            lines.append(f"![{png.stem}]({target.name})\n")
    return lines


def _trainings(runs: RunSet, report: Report) -> list[str]:
    lines = ["## Training curves", ""]
    for run in runs.trainings:
        png = run.folder / "training.png"
        if png.is_file():
            target = out_path(report, f"training_{run.folder.name}.png")
            shutil.copyfile(png, target)
            report.files.append(target)
            algo = run.meta.get("algo", run.planner)
            lines.append(f"### {algo} on {run.map_name}\n\n![training]({target.name})\n")
    return lines
