"""Time :func:`lmrace.core.localmap.extract` per scan.

Scans: the 5 noise-free reference scans on esp (``ref_scans.npz``) plus perturbed copies
of them - Gaussian range noise as the simulator adds (sigma 0.01 m), a few beams knocked
out (NaN / 0 / max range), the scan rotated by a few beams, ranges scaled by +-5 % -
and, reported separately, adversarial scans (random ranges with NaN, inf, negatives).

Usage::

    .venv/bin/python benchmarks/bench_localmap.py [--copies 400] [--reference DIR]

Target (this 2-core machine): median < 0.5 ms and p99 < 3 ms per scan; the author's
extraction takes ~6.5 ms median. The last row times the local planner's own thresholds
(``PLANNER_LOCALMAP``: measured projection width, ``w_max`` 3 m).
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from pathlib import Path

import numpy as np

from lmrace.core.config import LidarConfig
from lmrace.core.localmap import DEFAULT_PARAMS, LocalMapParams, extract
from lmrace.core.planners.local_two_stage_config import PLANNER_LOCALMAP

NOISE_STD = LidarConfig().noise_std
WARMUP = 50


def perturbed(ranges: np.ndarray, copies: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``copies`` realistic variations of the (k, n) reference scans."""
    out = []
    k, n = ranges.shape
    max_range = LidarConfig().max_range
    for c in range(copies):
        r = ranges[c % k].copy()
        r = np.roll(r, int(rng.integers(-5, 6))) * rng.uniform(0.95, 1.05)
        r = np.where(r >= max_range * 0.95, max_range, r)
        r = r + rng.normal(0.0, NOISE_STD, n)
        drop = rng.integers(0, n, int(rng.integers(0, 6)))
        r[drop] = rng.choice([np.nan, 0.0, max_range], drop.shape[0])
        out.append(r)
    return out


def adversarial(copies: int, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Random scans with special values everywhere."""
    specials = np.array([0.0, -1.0, np.nan, np.inf, LidarConfig().max_range])
    out = []
    for _ in range(copies):
        r = rng.uniform(-1.0, 35.0, n)
        mask = rng.random(n) < 0.2
        r[mask] = rng.choice(specials, int(mask.sum()))
        out.append(r)
    return out


def time_scans(
    scans: list[np.ndarray], angles: np.ndarray, params: LocalMapParams = DEFAULT_PARAMS
) -> np.ndarray:
    """Per-call wall time of ``extract`` over ``scans`` (ms), after a warm-up."""
    for r in scans[:WARMUP]:
        extract(r, angles, params)
    times = np.empty(len(scans))
    for i, r in enumerate(scans):
        t0 = time.perf_counter_ns()
        extract(r, angles, params)
        times[i] = (time.perf_counter_ns() - t0) / 1e6
    return times


def report(name: str, times: np.ndarray) -> None:
    p50, p95, p99 = np.percentile(times, [50, 95, 99])
    print(
        f"{name:<28} n={times.shape[0]:5d}  median {p50:6.3f} ms  p95 {p95:6.3f} ms  "
        f"p99 {p99:6.3f} ms  max {times.max():6.3f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=400, help="perturbed copies")
    parser.add_argument("--reference", type=Path, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.reference is None and "LMRACE_REFERENCE" not in os.environ:
        parser.error("--reference or LMRACE_REFERENCE: the paper simulator's reference data")

    data = np.load((args.reference or Path(os.environ["LMRACE_REFERENCE"])) / "ref_scans.npz")
    ranges = np.asarray(data["ranges"], dtype=float)
    angles = LidarConfig().angles()
    rng = np.random.default_rng(args.seed)

    reference = [ranges[i % ranges.shape[0]] for i in range(max(args.copies // 4, 50))]
    realistic = perturbed(ranges, args.copies, rng)
    attack = adversarial(max(args.copies // 4, 50), angles.shape[0], rng)

    maps = [extract(r, angles) for r in realistic]
    lengths = np.array([m.total_m for m in maps])
    empty = sum(m.is_empty for m in maps)

    gc.collect()
    report("reference (noise-free)", time_scans(reference, angles))
    report("perturbed copies", time_scans(realistic, angles))
    report("reference + perturbed", time_scans(reference + realistic, angles))
    report("adversarial (random)", time_scans(attack, angles))
    report("perturbed, planner params", time_scans(realistic, angles, PLANNER_LOCALMAP))
    print(f"perturbed maps: {empty} empty, length {lengths.mean():.2f} +- {lengths.std():.2f} m")


if __name__ == "__main__":
    main()
