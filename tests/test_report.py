"""`lmrace report` and `lmrace reproduce`: tables and figures from run folders only."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from lmrace import __version__
from lmrace.core.report.build import README_BEGIN, README_END
from lmrace.core.report.collect import label


def lmrace(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lmrace", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)  # fmt: skip


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """Two planners raced on lmr1 (the local one twice: two mu), a local-map study."""
    root = tmp_path_factory.mktemp("results")
    for name, args in {
        "ftg": ["race", "-p", "ftg", "-m", "lmr1", "-n", "2"],
        "local60": ["race", "-p", "local-two-stage", "-m", "lmr1", "-n", "2"],
        "local70": ["race", "-p", "local-two-stage", "-m", "lmr1", "-n", "2", "--no-plots",
                    "--set", "planner.mu=0.7"],
        "extract": ["extract", "--maps", "lmr1"],
    }.items():  # fmt: skip
        proc = lmrace(*args, "--out", str(root / name))
        assert proc.returncode == 0, proc.stderr
    return root


def test_report_tables_figures_and_what_is_absent(results, tmp_path):
    out = tmp_path / "report"
    proc = lmrace("report", str(results), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    text = (out / "report.md").read_text()
    assert "## Table II" in text and "## Table I" in text
    for name in (label("local-two-stage", 0.6), label("local-two-stage", 0.7), "ftg"):
        assert f"| {name} |" in text, name
    for png in ("normalised_lap_times.png", "aggressiveness.png", "local_racing_lines.png",
                "length_vs_curvature_lmr1.png"):  # fmt: skip
        assert (out / png).read_bytes()[:4] == b"\x89PNG", png
        assert f"]({png})" in text
    # the paper's tracks and planners that were not raced are named, not silently dropped
    assert "planner global-two-stage: no run" in text and "track esp: no run" in text
    assert "absent:" in proc.stderr


def test_report_refuses_a_folder_without_runs(tmp_path):
    proc = lmrace("report", str(tmp_path), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "holds no lmrace run" in proc.stderr


def test_report_rewrites_the_readme_table(results, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{README_BEGIN}\nold\n{README_END}\n\ntail\n")
    proc = lmrace("report", str(results), "--out", str(tmp_path / "r"), "--readme", str(readme))
    assert proc.returncode == 0, proc.stderr
    text = readme.read_text()
    assert "\nold\n" not in text and text.endswith("tail\n")
    assert "| local-two-stage (mu 0.6) |" in text and "a_y p99" in text
    assert "run folders" in text and f"lmrace {__version__}" in text  # what the table was made from


EXPERIMENT = """\
description: a small evaluation
maps: [lmr1]
laps: 1
runs:
  - planner: ftg
  - planner: local-two-stage
  - planner: no-such-planner
extract: {maps: [lmr1], laps: 1}
profile: {map: lmr1}
"""


@pytest.mark.slow
def test_reproduce_runs_everything_once_and_reuses_it(tmp_path):
    definition = tmp_path / "small.yaml"
    definition.write_text(EXPERIMENT)
    out = tmp_path / "repro"
    args = ["reproduce", "--experiment", str(definition), "--out", str(out), "--skip-train"]
    first = lmrace(*args)
    assert first.returncode == 0, first.stderr
    assert "no-such-planner: not a registered planner" in first.stderr
    report = (out / "report" / "report.md").read_text()
    assert "## Table II" in report and "## Table I" in report
    assert "no race on esp: no computation figure" in report  # the paper timed on esp
    assert len(list((out / "races").iterdir())) == 2
    assert len(list((out / "profile").iterdir())) == 2
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("laps.csv")}
    t0 = time.perf_counter()
    again = lmrace(*args)
    assert again.returncode == 0, again.stderr
    assert time.perf_counter() - t0 < 60
    assert {p: p.stat().st_mtime_ns for p in out.rglob("laps.csv")} == stamps  # nothing re-raced
