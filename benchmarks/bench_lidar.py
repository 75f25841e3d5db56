"""Time the LiDAR scan simulator (and the collision check) along a real track.

Usage::

    .venv/bin/python benchmarks/bench_lidar.py [--track esp] [--maps DIR] [--poses 300]

Poses are taken evenly along the track's centre line, heading along it; each is scanned
``--repeat`` times and every scan is timed on its own (``perf_counter_ns``). The first
scan (numba compile or cache load) is timed separately. Also timed: the noise draw alone
(``num_beams`` standard normals, part of "scan + noise"), and ``ScanSimulator.cast`` of a
particle filter's kind (500 poses near the centre line, every 24th beam) per pose. Track
folders are searched in ``--maps``, then ``$LMRACE_MAPS``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from benchmarks.common import track_folders  # noqa: E402
from lmrace.core.collision import CollisionChecker  # noqa: E402
from lmrace.core.config import LidarConfig, SimConfig, VehicleParams  # noqa: E402
from lmrace.core.grid import load_map_yaml  # noqa: E402
from lmrace.core.lidar import ScanSimulator  # noqa: E402

NS_PER_US = 1e3
P95 = 95
FILTER_POSES = 500
"""Poses of one particle-filter-like ``cast`` call."""
FILTER_BEAM_STRIDE = 24
"""Every this many beams in that call."""
FILTER_SPREAD = 0.3
"""Standard deviation of the particles around the centre line (m, and rad for the yaw)."""


def find_track(name: str, maps: str | None) -> Path:
    folders = ([Path(maps)] if maps else []) + track_folders()
    for folder in folders:
        if (folder / f"{name}.yaml").is_file():
            return folder
    raise SystemExit(f"track '{name}' not found in {', '.join(map(str, folders))}")


def centreline_poses(folder: Path, name: str, count: int) -> np.ndarray:
    """(count, 3) x, y, yaw evenly spaced along the centre line, heading along it."""
    xy = np.loadtxt(folder / f"{name}_centerline.csv", delimiter=",", comments="#")[:, :2]
    tangent = np.gradient(xy, axis=0)
    yaw = np.arctan2(tangent[:, 1], tangent[:, 0])
    idx = np.linspace(0, len(xy) - 1, count).round().astype(int)
    return np.column_stack([xy[idx], yaw[idx]])


def summary(label: str, ns: np.ndarray) -> None:
    us = ns / NS_PER_US
    print(
        f"{label:<22} n={us.size:<6d} median {np.median(us):8.1f} us   "
        f"p95 {np.percentile(us, P95):8.1f} us   mean {us.mean():8.1f} us"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="esp")
    parser.add_argument("--maps", default=None, help="folder holding TRACK.yaml")
    parser.add_argument("--poses", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    folder = find_track(args.track, args.maps)
    t0 = time.perf_counter()
    grid = load_map_yaml(folder / f"{args.track}.yaml")
    t1 = time.perf_counter()
    cfg = LidarConfig()
    sim = ScanSimulator(grid, cfg)
    t2 = time.perf_counter()
    poses = centreline_poses(folder, args.track, args.poses)
    sim.scan(poses[0])
    t3 = time.perf_counter()
    print(f"track {args.track} {grid.shape} from {folder}")
    print(
        f"load map {1e3 * (t1 - t0):.1f} ms, build scan simulator {1e3 * (t2 - t1):.1f} ms, "
        f"first scan (compile or cache load) {1e3 * (t3 - t2):.1f} ms"
    )

    rng = np.random.default_rng(0)
    clean, noisy = [], []
    for _ in range(args.repeat):
        for pose in poses:
            start = time.perf_counter_ns()
            sim.scan(pose)
            clean.append(time.perf_counter_ns() - start)
            start = time.perf_counter_ns()
            sim.scan(pose, rng)
            noisy.append(time.perf_counter_ns() - start)
    summary(f"scan {cfg.num_beams} beams", np.array(clean))
    summary("scan + noise", np.array(noisy))
    draws = []
    buffer = np.empty(cfg.num_beams)
    for _ in range(args.repeat * len(poses)):
        start = time.perf_counter_ns()
        rng.standard_normal(out=buffer)
        draws.append(time.perf_counter_ns() - start)
    summary("  of which noise draw", np.array(draws))

    beams = np.arange(0, cfg.num_beams, FILTER_BEAM_STRIDE)
    casts = []
    for pose in poses[:: max(1, len(poses) // 20)]:
        particles = pose + rng.normal(0.0, FILTER_SPREAD, (FILTER_POSES, 3))
        start = time.perf_counter_ns()
        sim.cast(particles, beams)
        casts.append((time.perf_counter_ns() - start) / FILTER_POSES)
    summary(f"cast, per pose ({beams.size} b.)", np.array(casts))

    vehicle, simcfg = VehicleParams(), SimConfig()
    checker = CollisionChecker(grid, vehicle.length, vehicle.width, simcfg.edge_points)
    checker.check(poses[0])
    times = []
    for _ in range(args.repeat):
        for pose in poses:
            start = time.perf_counter_ns()
            checker.check(pose)
            times.append(time.perf_counter_ns() - start)
    summary(f"collision ({len(checker.points)} pts)", np.array(times))


if __name__ == "__main__":
    main()
