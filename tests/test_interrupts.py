"""Ctrl-C and SIGTERM on a real `lmrace race`: at once, keeping exactly the finished laps,
and `--resume` then gives the uninterrupted run's laps.csv."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

RACE = [
    "race", "-p", "local-two-stage", "-m", "lmr1", "-n", "3",
    "--set", "simulator.time_limit=4",
]  # fmt: skip
"""A short race that solves QPs, steps the car and plots a PNG after every lap (the laps
end as timeouts after 4 s, so every lap is short and the run exits 1 when not stopped)."""
TRIALS = 20
"""Interrupts sent, one at a random moment in each of as many equal parts of the run
(stratified: every part of the run, before, between and after laps, is hit)."""
EXIT_WITHIN = 1.0
"""A stopped run must have exited this soon after the signal (s)."""
PNG_END = b"IEND\xaeB`\x82"
"""The last 8 bytes of every complete PNG file."""


def lmrace(*args: str) -> list[str]:
    return [sys.executable, "-m", "lmrace", *args]


def deterministic_text(folder: Path) -> list[list[str]]:
    """laps.csv without its wall-clock columns (``*_ms``), cell by cell as written."""
    with open(folder / "laps.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, name in enumerate(rows[0]) if not name.endswith("_ms")]
    return [[row[i] for i in keep] for row in rows]


def check_folder(folder: Path) -> int:
    """The folder holds exactly the finished laps, each with complete files; return how many."""
    import yaml

    if not (folder / "run.yaml").is_file():  # stopped before the folder was set up
        assert not folder.exists() or not any(folder.iterdir())
        return 0
    meta = yaml.safe_load((folder / "run.yaml").read_text())
    # "complete": the signal came after the last lap, while the summary was printed
    assert meta["status"] == "interrupted" or meta["laps_done"] == meta["laps"], meta
    done = int(meta["laps_done"])
    rows = []
    if (folder / "laps.csv").is_file():
        with open(folder / "laps.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    assert len(rows) == done
    traces = sorted((folder / "traces").glob("*.csv"))
    pngs = sorted(folder.glob("lap*.png"))
    assert len(traces) == len(pngs) == done, (traces, pngs)
    for k, row in enumerate(rows):
        assert row["lap"] == str(k)
        data = np.loadtxt(folder / "traces" / f"local-two-stage_lmr1_lap{k}.csv",
                          delimiter=",", skiprows=1, ndmin=2)  # fmt: skip
        assert data.shape[0] == int(row["steps"])
        assert (folder / f"lap{k}.png").read_bytes()[-8:] == PNG_END
    assert not list(folder.rglob(".*.tmp*"))  # no temporary file left behind
    return done


@pytest.mark.slow
def test_interrupts_keep_the_finished_laps_and_resume_reproduces(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    reference = tmp_path / "reference"
    # untimed first: after a change to a compiled module it fills numba's cache, and a
    # timed run that compiles would stretch the random moments past the laps of the others
    subprocess.run(lmrace(*RACE, "--out", str(tmp_path / "warm-up")), env=env,
                   capture_output=True)  # fmt: skip
    t0 = time.perf_counter()
    whole = subprocess.run(lmrace(*RACE, "--out", str(reference)), env=env, capture_output=True)
    duration = time.perf_counter() - t0
    assert whole.returncode == 1, whole.stderr  # every lap is a timeout
    expected = deterministic_text(reference)
    rng = np.random.default_rng(20261216)
    kept_counts = []
    for trial in range(TRIALS):
        folder = tmp_path / f"trial{trial}"
        sig = signal.SIGTERM if trial % 5 == 4 else signal.SIGINT
        proc = subprocess.Popen(
            lmrace(*RACE, "--out", str(folder)), env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        )  # fmt: skip
        part = (duration - 0.3) / TRIALS
        time.sleep(0.3 + part * (trial + rng.uniform()))
        if proc.poll() is not None:  # finished before the signal: a whole run
            assert proc.returncode == 1
            assert deterministic_text(folder) == expected
            continue
        proc.send_signal(sig)
        sent = time.perf_counter()
        proc.wait(timeout=30)
        waited = time.perf_counter() - sent
        stderr = proc.stderr.read().decode()
        if proc.returncode == 1 and "interrupted" not in stderr:  # the run was already exiting
            assert deterministic_text(folder) == expected
            continue
        assert proc.returncode == 130, (proc.returncode, stderr)
        assert waited < EXIT_WITHIN, waited
        assert "interrupted" in stderr and "Traceback" not in stderr
        kept_counts.append(check_folder(folder))
        resumed = subprocess.run(
            lmrace(*RACE, "--out", str(folder), "--resume"), env=env, capture_output=True
        )
        assert resumed.returncode == 1, resumed.stderr
        assert deterministic_text(folder) == expected, f"trial {trial}"
    # the random moments covered interrupts before, between and after laps
    assert {0, 1, 2} <= set(kept_counts), kept_counts


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


def test_an_interrupt_typer_swallows_still_says_interrupted():
    """Typer turns a KeyboardInterrupt outside a command's error boundary into exit 130
    without a word; the entry point still prints the one line."""
    proc = run_python(
        "import typer, lmrace.cli as cli\n"
        "app = typer.Typer()\n"
        "@app.command()\n"
        "def boom():\n"
        "    raise KeyboardInterrupt\n"
        "cli.app = app\n"
        "cli.main()\n"
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.count("interrupted") == 1 and "Traceback" not in proc.stderr


def test_an_interrupt_printed_by_c_code_is_a_stop_request_without_a_traceback():
    """C code that prints a KeyboardInterrupt and goes on (an import's module lock) calls
    sys.excepthook; after a stop, an object the interrupt left half-built does not report
    its __del__ failing."""
    proc = run_python(
        "import sys\n"
        "from lmrace import interrupts\n"
        "interrupts.install()\n"
        "print(interrupts.stop_requested())\n"
        "sys.excepthook(KeyboardInterrupt, KeyboardInterrupt(), None)\n"
        "print(interrupts.stop_requested())\n"
        "class HalfBuilt:\n"
        "    def __del__(self):\n"
        "        self.missing\n"
        "HalfBuilt()\n"
        "sys.excepthook(ValueError, ValueError('shown'), None)\n"
    )
    assert proc.stdout.split() == ["False", "True"]
    assert "KeyboardInterrupt" not in proc.stderr and "HalfBuilt" not in proc.stderr
    assert "ValueError: shown" in proc.stderr  # other errors are still reported


def test_before_a_stop_a_failing_del_is_still_reported():
    proc = run_python(
        "from lmrace import interrupts\n"
        "interrupts.install()\n"
        "class Broken:\n"
        "    def __del__(self):\n"
        "        self.missing\n"
        "Broken()\n"
    )
    assert "Broken" in proc.stderr and "AttributeError" in proc.stderr


def test_a_grid_command_keeps_its_runs_on_any_exception_a_stop_surfaced_as(monkeypatch):
    """sweep, frontier and reproduce: an ImportError after a stop request (a signal inside
    a compiled module's initialisation) is the stop; before one it is an error."""
    from lmrace import interrupts
    from lmrace.cli.common import Interrupted, keeps_on_stop

    with pytest.raises(ImportError):
        with keeps_on_stop("kept"):
            raise ImportError("initialization failed")
    with pytest.raises(Interrupted, match="kept"):
        with keeps_on_stop("kept"):
            raise KeyboardInterrupt
    monkeypatch.setitem(interrupts._STOP, "requested", True)
    with pytest.raises(Interrupted, match="kept"):
        with keeps_on_stop("kept"):
            raise ImportError("initialization failed")
