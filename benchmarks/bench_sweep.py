"""Sweep throughput: the same `lmrace sweep` with --jobs 1 and --jobs 2 (and the summary
CSVs compared).

    LMRACE_MAPS=<tracks folder> python benchmarks/bench_sweep.py [--repeat 2]

The sweep: local-two-stage, mu 0.5 / 0.6 / 0.7 x lmr1, lmr2, lmr3 x 3 seeds, one lap each
(27 runs). Prints each wall time, the speed-up of two workers over one (goal: >= 1.7 on 2
cores) and whether both wrote the same summary.csv. Each repeat runs into fresh folders.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SWEEP = ["sweep", "-p", "local-two-stage", "--maps", "lmr1,lmr2,lmr3",
         "--grid", "planner.mu=0.5:0.7:0.1", "--seeds", "3", "--laps", "1"]  # fmt: skip


def timed(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "lmrace", *args], check=False, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="lmrace-bench-sweep-"))
    ratios = []
    for k in range(args.repeat):
        one = timed([*SWEEP, "--jobs", "1", "--out", str(root / f"one{k}")])
        two = timed([*SWEEP, "--jobs", "2", "--out", str(root / f"two{k}")])
        same = (root / f"one{k}" / "summary.csv").read_text() == (
            root / f"two{k}" / "summary.csv"
        ).read_text()
        ratios.append(one / two)
        print(f"repeat {k}: --jobs 1 {one:6.1f} s, --jobs 2 {two:6.1f} s, "
              f"speed-up {one / two:.2f}x, same summary: {same}")  # fmt: skip
    ratios.sort()
    print(f"median speed-up of --jobs 2 over --jobs 1: {ratios[len(ratios) // 2]:.2f}x")


if __name__ == "__main__":
    main()
