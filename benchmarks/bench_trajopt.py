"""Benchmark the trajectory optimisation: closed and open QP solves, speed profile, lap times.

Sections:

1. **Closed solves** on aut/esp/gbr: one raceline QP (the author's global corridor, κ_b 1,
   consistent cost) on the smoothed 0.2 m reference: Clarabel on the sparse formulation
   (direct API, the runtime backend) and the cvxpy oracle (the same problem through cvxpy,
   what the tests compare against; skipped without cvxpy). Median of ``--repeat`` solves,
   matrix builds included, and the largest difference in α.
2. **Open solves** (~28 points, the local planner's problem): the centre line cut into
   11 m pieces every 0.25 m of progress (25 Hz at ~6 m/s), in the car's frame, widths
   0.9 m - 0.5 m, κ_b 0.8, start pinned; solved in sequence by the fast path
   (:class:`MinCurvSolver`: cached OSQP + exact active-set step) with the author's
   centre-line pin (±0.05 m) and with the car-anchored start (exact pin at the car).
   Median / p95 per solve, set-up excluded, build + update + solve included, and the
   median / max ADMM iterations per solve.
3. **DAQP against OSQP** on the local planner's own QP (car-anchored, heading pinned,
   ridge 0.01): median / p99 / max per solve and the largest difference in α.
4. **Dense against sparse per N** (what ``MinCurvParams.dense_max_points`` rests on):
   consecutive local maps of gbr (or the first map) with N points (longer pieces at the
   same spacing), solved by the reduced dense OSQP form (warm: one cached solver for the
   sequence; cold: a fresh solver per problem, set-up included) and by Clarabel on the
   sparse formulation. Median per solve.
5. **Linearisation error** of the raceline QP on aut/esp/gbr with and without the
   centre-line smoothing pass, on the nominal corridor and on the file widths
   (what the smoothing step of :mod:`lmrace.core.trajopt` rests on).
6. **Speed profile**: closed ~1200 points and open 28 points, numba against a pure-Python
   loop of the same passes.
7. **Planned lap times** at μ 0.6 and 0.7: the project's default pipeline (consistent
   cost, periodic profile) and the author's settings (TPH cost, open estimate), against
   the reference method's published numbers; and the lap-time cost of feeding the speed
   profile the raceline spline's exact curvature instead of the numerical one
   (``RacelineParams.curvature``).

Usage::

    .venv/bin/python benchmarks/bench_trajopt.py [--maps-dir DIR] [--repeat 5] [--quick]

Maps come from ``--maps-dir``, else ``$LMRACE_MAPS`` (first folder), else
``/work/shared/maps``. Targets: closed esp < 1 s, open ~30 points median < 1 ms.
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.common import track_folders
from lmrace.core.mincurv import MinCurvParams, MinCurvSolver, TrajoptError, min_curvature
from lmrace.core.speed import SpeedParams, speed_profile
from lmrace.core.track import Track
from lmrace.core.trajopt import RacelineParams, anchor_reference, compute_raceline

MAPS = ("aut", "esp", "gbr")
REFERENCE_LAPS = {  # the reference method's estimate (TPH cost), mu 0.6 / 0.7
    "aut": (18.84, 17.50),
    "esp": (39.94, 37.55),
    "gbr": (34.47, 32.39),
}
REFERENCE_CONSISTENT = {"aut": 18.78, "esp": 39.85, "gbr": 34.30}  # consistent cost, mu 0.6
HAVE_CVXPY = importlib.util.find_spec("cvxpy") is not None
CLOSED_BACKENDS = ("clarabel", "cvxpy-clarabel") if HAVE_CVXPY else ("clarabel",)
DENSE_SIZES = (28, 41, 61, 81, 101, 151)  # local map points (11 m ... 60 m at 0.4 m)
DENSE_SEQUENCE = 200  # consecutive maps per size (50 m of progress)
DENSE_COLD = 40  # of those, solved cold
LOCAL_LENGTH = 11.0
LOCAL_SPACING = 0.4
LOCAL_BEHIND = 0.9
LOCAL_STEP = 0.25
LOCAL_HALF_WIDTH = 0.9
LOCAL = MinCurvParams(vehicle_width=1.0, kappa_bound=0.8)


def maps_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    return track_folders()[0]


def load(folder: Path, name: str) -> Track:
    data = np.loadtxt(folder / f"{name}_centerline.csv", delimiter=",")
    return Track(data[:, :2], data[:, 2:4], name=name)


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def closed_solves(tracks: dict[str, Track], repeat: int) -> None:
    print("\n== closed raceline QP (smoothed 0.2 m reference, kappa_b 1, consistent cost) ==")
    print(f"{'map':5s} {'N':>5s} " + " ".join(f"{b:>15s}" for b in CLOSED_BACKENDS))
    prm = RacelineParams()
    for name, track in tracks.items():
        ref = compute_raceline(track, prm).reference
        widths = ref.widths
        qp = replace(prm.mincurv, vehicle_width=prm.vehicle_width, kappa_bound=prm.kappa_bound)
        cells, alphas = [], {}
        for backend in CLOSED_BACKENDS:
            med, res = timed(
                lambda b=backend, r=ref, w=widths, q=qp: min_curvature(
                    r.points, w, closed=True, normals=r.normals, params=q, backend=b
                ),
                repeat,
            )
            alphas[backend] = res.alpha
            cells.append(f"{med * 1e3:12.0f} ms")
        print(f"{name:5s} {ref.points.shape[0]:5d} " + " ".join(f"{c:>15s}" for c in cells))
        base = alphas["clarabel"]
        diffs = ", ".join(
            f"{b} {np.abs(alphas[b] - base).max():.1e} m" for b in CLOSED_BACKENDS[1:]
        )
        if diffs:
            print(f"      max |alpha - clarabel|: {diffs}")
    if not HAVE_CVXPY:
        print("(cvxpy not installed: no oracle column; it is in the dev extra)")


def local_sequence(
    track: Track, n: int | None = None, count: int | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Consecutive local maps in the car's frame: ``n`` points (default 11 m) every
    ``LOCAL_STEP`` of progress, the whole lap or the first ``count``."""
    n = int(LOCAL_LENGTH / LOCAL_SPACING) + 1 if n is None else n
    out = []
    starts = np.arange(0.0, track.length, LOCAL_STEP)
    for s0 in starts if count is None else starts[:count]:
        pts = track.at(s0 - LOCAL_BEHIND + np.arange(n) * LOCAL_SPACING)
        x, y, yaw = track.pose_at(s0)
        c, s = np.cos(yaw), np.sin(yaw)
        rel = pts - np.array([x, y])
        loc = np.c_[c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]]
        out.append((loc, np.full((n, 2), LOCAL_HALF_WIDTH)))
    return out


def open_solves(tracks: dict[str, Track]) -> None:
    print("\n== open local QP, fast path, consecutive 11 m segments (25 Hz at ~6 m/s) ==")
    print(
        f"{'map':5s} {'start':12s} {'N':>4s} {'solves':>6s} {'median':>9s} {'p95':>9s} "
        f"{'max':>9s} {'exact':>6s} {'fails':>5s} {'ADMM it. med/max':>16s}"
    )
    for name, track in tracks.items():
        seq = local_sequence(track)
        for mode in ("centreline", "car"):
            params = LOCAL if mode == "centreline" else replace(LOCAL, pin_tolerance=0.0)
            solver = MinCurvSolver(params)
            times, exact, fails, sizes, admm = [], 0, 0, set(), []
            problems = []
            for pts, w in seq:
                if mode == "car":
                    pts, w = anchor_reference(pts, w)
                    problems.append((pts, w, {"start_heading": 0.0}))
                else:
                    problems.append((pts, w, {}))
            for pts, w, kw in problems[:3]:  # set-up of the OSQP instance per size
                try:
                    solver.solve(pts, w, pin_start=True, **kw)
                except TrajoptError:
                    pass
            for pts, w, kw in problems:
                sizes.add(pts.shape[0])
                t = time.perf_counter()
                try:
                    res = solver.solve(pts, w, pin_start=True, **kw)
                except TrajoptError:
                    fails += 1
                    continue
                times.append(time.perf_counter() - t)
                exact += "exact" in res.status
                admm.append(solver._qp(pts.shape[0], False).admm_iterations)
            ms = np.asarray(times) * 1e3
            nstr = "/".join(str(s) for s in sorted(sizes))
            its = f"{np.median(admm):.0f}/{max(admm)}"
            print(
                f"{name:5s} {mode:12s} {nstr:>4s} {len(problems):6d} {np.median(ms):6.3f} ms "
                f"{np.percentile(ms, 95):6.3f} ms {ms.max():6.2f} ms {exact:6d} {fails:5d}"
                f" {its:>16s}"
            )


def daqp_vs_osqp(tracks: dict[str, Track]) -> None:
    """The local planner's QP (car-anchored, heading pinned, ridge 0.01) on consecutive
    local maps, by each reduced-form backend: time per solve and the largest difference."""
    print("\n== open local QP: DAQP (dual active set) against OSQP (ADMM + exact step) ==")
    print(
        f"{'map':5s} {'backend':8s} {'solves':>6s} {'median':>9s} {'p99':>9s} {'max':>9s}"
        f" {'fails':>5s} {'max |d alpha| vs osqp':>22s}"
    )
    for name, track in tracks.items():
        problems = [anchor_reference(pts, w) for pts, w in local_sequence(track)]
        alphas: dict[str, list[np.ndarray | None]] = {}
        for backend in ("osqp", "daqp"):
            solver = MinCurvSolver(replace(LOCAL, ridge=0.01, backend=backend))
            for pts, w in problems[:3]:  # set-up of the OSQP instances
                try:
                    solver.solve(pts, w, pin_start=True, start_heading=0.0)
                except TrajoptError:
                    pass
            times, out = [], []
            for pts, w in problems:
                t = time.perf_counter()
                try:
                    res = solver.solve(pts, w, pin_start=True, start_heading=0.0)
                except TrajoptError:
                    out.append(None)
                    continue
                times.append(time.perf_counter() - t)
                out.append(res.alpha)
            alphas[backend] = out
            ms = np.asarray(times) * 1e3
            diff = "-"
            if backend != "osqp":
                pairs = [
                    (a, b)
                    for a, b in zip(out, alphas["osqp"], strict=True)
                    if a is not None and b is not None
                ]
                diff = f"{max(np.abs(a - b).max() for a, b in pairs):.1e} m"
            print(
                f"{name:5s} {backend:8s} {len(problems):6d} {np.median(ms):6.3f} ms "
                f"{np.percentile(ms, 99):6.3f} ms {ms.max():6.2f} ms "
                f"{sum(a is None for a in out):5d} {diff:>22s}"
            )


def dense_vs_sparse(tracks: dict[str, Track]) -> None:
    name = "gbr" if "gbr" in tracks else next(iter(tracks))
    print(
        f"\n== dense (reduced OSQP) against sparse (Clarabel) per N: {DENSE_SEQUENCE} "
        f"consecutive {name} local maps, centre-line pin =="
    )
    print(f"dense_max_points (backend auto): {MinCurvParams().dense_max_points}")
    print(
        f"{'N':>4s} {'length':>7s} {'dense warm':>11s} {'dense cold':>11s} {'clarabel':>11s}"
        f" {'clarabel/warm':>13s} {'fails':>5s}"
    )
    track = tracks[name]
    for n in DENSE_SIZES:
        seq = local_sequence(track, n, DENSE_SEQUENCE)
        solver = MinCurvSolver(LOCAL)
        warm, cold, sparse, fails = [], [], [], 0
        for k, (pts, w) in enumerate(seq):
            try:
                t = time.perf_counter()
                solver.solve(pts, w, pin_start=True)
                t1 = time.perf_counter()
                min_curvature(
                    pts, w, closed=False, pin_start=True, params=LOCAL, backend="clarabel"
                )
                t2 = time.perf_counter()
                if k < DENSE_COLD:
                    MinCurvSolver(LOCAL).solve(pts, w, pin_start=True)
                    cold.append(time.perf_counter() - t2)
            except TrajoptError:
                fails += 1
                continue
            if k > 0:  # the first warm solve sets the OSQP instance up
                warm.append(t1 - t)
            sparse.append(t2 - t1)
        med_w, med_c, med_s = (float(np.median(x)) * 1e3 for x in (warm, cold, sparse))
        print(
            f"{n:4d} {(n - 1) * LOCAL_SPACING:5.1f} m {med_w:8.2f} ms {med_c:8.2f} ms "
            f"{med_s:8.2f} ms {med_s / med_w:13.1f} {fails:5d}"
        )


def linearisation_errors(tracks: dict[str, Track]) -> None:
    print("\n== raceline QP linearisation error max|kappa_exact - kappa_lin| (1/m) ==")
    corridors = {"nominal 1.0 m": 1.0, "file widths": None}
    print(
        f"{'map':5s} "
        + " ".join(f"{c + ', ' + s:>26s}" for c in corridors for s in ("smoothed", "raw"))
    )
    for name, track in tracks.items():
        cells = []
        for half in corridors.values():
            for smoothing in ("mincurv", "none"):
                prm = RacelineParams(half_width=half, smoothing=smoothing)
                try:
                    cells.append(f"{compute_raceline(track, prm).linearisation_error:.3f}")
                except TrajoptError as exc:
                    cells.append(type(exc).__name__)
        print(f"{name:5s} " + " ".join(f"{c:>26s}" for c in cells))


def _python_passes(v, kappa, ds, mu, ax, ay, p):
    def a_av(vi, k, m):
        r = vi * vi * abs(k) / (m * ay)
        return 0.0 if r >= 1.0 else m * ax * (1.0 - r**p) ** (1.0 / p)

    n = len(v)
    for i in range(n - 1):
        v[i + 1] = min(
            v[i + 1], (v[i] ** 2 + 2.0 * min(a_av(v[i], kappa[i], mu), ax) * ds[i]) ** 0.5
        )
    for i in range(n - 1, 0, -1):
        pred = (v[i] ** 2 + 2.0 * a_av(v[i], kappa[i], mu) * ds[i - 1]) ** 0.5
        corr = (v[i] ** 2 + 2.0 * a_av(pred, kappa[i - 1], mu) * ds[i - 1]) ** 0.5
        v[i - 1] = min(v[i - 1], pred, corr)


def speed_timing(tracks: dict[str, Track]) -> None:
    print("\n== speed profile ==")
    rl = (
        compute_raceline(tracks["esp"])
        if "esp" in tracks
        else compute_raceline(next(iter(tracks.values())))
    )
    kappa = rl.kappa
    ds = np.hypot(*np.diff(np.vstack([rl.points, rl.points[:1]]), axis=0).T)
    prm = SpeedParams(mu=0.6)
    speed_profile(kappa, ds, prm, closed=True)  # compile / load the numba cache
    med, _ = timed(lambda: speed_profile(kappa, ds, prm, closed=True), 50)
    v0 = np.minimum(np.sqrt(0.6 * 8.5 / np.maximum(np.abs(kappa), 1e-12)), 8.0)
    med_py, _ = timed(lambda: _python_passes(v0.copy(), kappa, ds, 0.6, 8.5, 8.5, 1.0), 5)
    print(
        f"closed, {kappa.size} points: numba {med * 1e6:.0f} us (whole call), "
        f"pure-Python passes {med_py * 1e3:.1f} ms"
    )
    k28, d27 = kappa[:28], ds[:27]
    med, _ = timed(lambda: speed_profile(k28, d27, prm, closed=False, v_start=8, v_end=8), 500)
    print(f"open, 28 points: {med * 1e6:.0f} us")


def lap_times(tracks: dict[str, Track]) -> None:
    print("\n== planned lap times (s) ==")
    variants = {
        "project (consistent, periodic)": RacelineParams(),
        "author (tph, open estimate)": RacelineParams(
            profile="open", mincurv=MinCurvParams(cost_form="tph")
        ),
        "project, 5 re-linearisations": RacelineParams(mincurv=MinCurvParams(iterations=5)),
        "project, spline curvature": RacelineParams(curvature="spline"),
    }
    print(
        f"{'map':5s} {'variant':34s} {'mu 0.6':>7s} {'mu 0.7':>7s} {'ref 0.6':>8s} {'ref 0.7':>8s}"
        f" {'length':>8s} {'lin.err':>8s} {'time':>7s}"
    )
    laps_of: dict[tuple[str, str], list[float]] = {}
    nan2 = (float("nan"),) * 2
    for name, track in tracks.items():
        for label, prm in variants.items():
            laps = []
            for mu in (0.6, 0.7):
                t = time.perf_counter()
                rl = compute_raceline(track, replace(prm, speed=SpeedParams(mu=mu)))
                elapsed = time.perf_counter() - t
                laps.append(rl.lap_time)
            laps_of[name, label] = laps
            ref = REFERENCE_LAPS.get(name, nan2) if label.startswith("author") else nan2
            if label.startswith("project (consistent"):
                ref = (REFERENCE_CONSISTENT.get(name, float("nan")), float("nan"))
            print(
                f"{name:5s} {label:34s} {laps[0]:7.2f} {laps[1]:7.2f} {ref[0]:8.2f} {ref[1]:8.2f}"
                f" {rl.length:8.2f} {rl.result.linearisation_error:8.3f} {elapsed:6.2f}s"
            )
    print("\nspline against numerical curvature for the speed profile (planned lap, s):")
    print(f"{'map':5s} {'mu':>4s} {'numerical':>10s} {'spline':>8s} {'spline slower by':>17s}")
    for name in tracks:
        num = laps_of[name, "project (consistent, periodic)"]
        spl = laps_of[name, "project, spline curvature"]
        for mu, a, b in zip((0.6, 0.7), num, spl, strict=True):
            print(f"{name:5s} {mu:4.1f} {a:10.2f} {b:8.2f} {b - a:15.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps-dir", default=None)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="aut only, fewer repeats")
    args = parser.parse_args()
    folder = maps_dir(args.maps_dir)
    names = ("aut",) if args.quick else MAPS
    tracks = {n: load(folder, n) for n in names if (folder / f"{n}_centerline.csv").is_file()}
    if not tracks:
        raise SystemExit(f"no centre lines of {', '.join(names)} in {folder}")
    repeat = 2 if args.quick else args.repeat
    min_curvature(*local_sequence(tracks[next(iter(tracks))])[0], closed=False)  # numba cache
    closed_solves(tracks, repeat)
    open_solves(tracks)
    daqp_vs_osqp(tracks)
    dense_vs_sparse(tracks)
    linearisation_errors(tracks)
    speed_timing(tracks)
    lap_times(tracks)


if __name__ == "__main__":
    main()
