r"""Trajectory optimisation: minimum-curvature raceline + minimum-time speed profile.

The two stages of the paper's two-stage planner (Heilmeier et al. 2020):

* :mod:`lmrace.core.mincurv` — the minimum-curvature QP over lateral offsets (cubic-spline
  curvature linearisation, corridor and curvature bounds, closed tracks and open segments,
  direct Clarabel for whole tracks and a cached-OSQP fast path for repeated small solves;
  a cvxpy reference formulation for the tests), and the typed errors.
* :mod:`lmrace.core.speed` — the forward-backward speed profile.

This module re-exports both and adds the offline **raceline pipeline** of the global
planner (:func:`compute_raceline`), in the project's terms:

1. **Reference.** The track's centre line, resampled at ``spacing`` (0.2 m) along its
   arc-length spline (:meth:`Track.resample`); left normals from that spline.
2. **Smoothing** (``smoothing="mincurv"``). The raw centre lines have kinks. A spline
   through a kink has a curvature spike there, and the QP's linearisation (frozen first
   derivatives, accurate for small changes of shape only) is poor where the raceline has
   to straighten such spikes out: without smoothing its linearisation error is large, and
   with the file widths the corridor segments of neighbouring nodes at a kink can cross
   (:class:`CrossedNormalsError`). One minimum-curvature pass inside a narrow band of
   ±``smoothing_band`` (0.2 m, no curvature bound) around the raw line removes the kinks
   while keeping the raw line's shape — the author's first smoothing pass.
   ``benchmarks/bench_trajopt.py`` prints the raceline QP's linearisation error with and
   without it on aut/esp/gbr. The widths move with the line (w_r + α, w_l − α, α along the
   left normals), and the smoothed line is resampled at ``spacing`` again, with fresh
   spline normals.
3. **Corridor.** ``half_width`` (default 1.0 m, the author's *nominal* corridor around the
   raw line; the files say 0.90–0.95 m) or, with ``half_width=None``, the file widths;
   shrunk by ``vehicle_width``/2 (1.1/2 m, the author's safety exclusion; the car itself is
   0.31 m wide). Given the map's grid, each half-width is first cut to the free space
   measured along the raw line's normals less ``wall_margin`` (0.35 m) plus that
   exclusion, so the raceline keeps ``wall_margin`` from the walls the car can hit even
   where the nominal or file widths claim more room than the map has (Montreal).
4. **Raceline.** One closed minimum-curvature QP (``kappa_bound`` 1.0, consistent cost by
   default; ``iterations`` > 1 re-linearises), solved by Clarabel on the sparse
   formulation.
5. **Resampling and curvature.** The path nodes get their own arc-length spline (a
   :class:`Track`), resampled at ``spacing``; curvature for the speed profile from the
   author's numerical method with 1 m / 2 m chord windows (``curvature="numerical"``,
   default, :func:`numerical_heading_curvature`) or from that spline (``"spline"``).
6. **Speed profile.** Closed, periodic (default) or the author's open estimate
   (``profile="open"``: v_start = v_max, no end condition, closing element skipped).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Literal

import numpy as np
from numba import njit

from lmrace.core.grid import OccupancyGrid
from lmrace.core.lidar import free_widths
from lmrace.core.localmap_geometry import chord_lengths
from lmrace.core.mincurv import (
    CrossedNormalsError,
    InfeasibleError,
    MinCurvParams,
    MinCurvResult,
    MinCurvSolver,
    SolverError,
    TooNarrowError,
    TrajoptError,
    anchor_reference,
    check_normals_crossing,
    corridor_bounds,
    linearise,
    min_curvature,
    spline_curvature,
    spline_derivatives,
)
from lmrace.core.speed import SpeedParams, SpeedProfile, lateral_limit, speed_profile
from lmrace.core.track import Track

__all__ = [
    "CrossedNormalsError",
    "InfeasibleError",
    "MinCurvParams",
    "MinCurvResult",
    "MinCurvSolver",
    "Raceline",
    "RacelineParams",
    "SolverError",
    "SpeedParams",
    "SpeedProfile",
    "TooNarrowError",
    "TrajoptError",
    "anchor_reference",
    "check_normals_crossing",
    "compute_raceline",
    "corridor_bounds",
    "lateral_limit",
    "linearise",
    "min_curvature",
    "numerical_heading_curvature",
    "speed_profile",
    "spline_curvature",
    "spline_derivatives",
]


@dataclass(frozen=True)
class RacelineParams:
    """Parameters of the offline raceline pipeline (author's global settings by default)."""

    spacing: float = 0.2
    """Point spacing of the reference and of the output raceline (m)."""
    smoothing: Literal["mincurv", "none"] = "mincurv"
    """Centre-line smoothing before the raceline QP (see the module docstring)."""
    smoothing_band: float = 0.2
    """Half-width of the band the smoothing pass may move the raw centre line in (m)."""
    half_width: float | None = 1.0
    """Nominal half-width around the raw centre line (author: 1.0 m); None: file widths (m)."""
    vehicle_width: float = 1.1
    """Corridor exclusion, half on each side (author's vehicle_width 1.1 m)."""
    wall_margin: float | None = 0.35
    """With the map's grid, the raceline keeps at least this distance from its walls (m):
    the half-widths are cut to the free space measured along the normals
    (:func:`lmrace.core.lidar.free_widths`) less ``wall_margin`` plus the exclusion
    ``vehicle_width`` / 2. A track file or the nominal ``half_width`` can claim more room
    than the map has (Montreal: 1.1 m in the file, 0.66 m free on each side of the centre
    line; the nominal 1.0 m put the raceline 0.21 m from a wall, and the car crashed
    there). None: the nominal or file widths alone (the author's)."""
    kappa_bound: float | None = 1.0
    """Curvature bound of the raceline QP (author: 1.0, hard-coded) (1/m)."""
    mincurv: MinCurvParams = field(default_factory=MinCurvParams)
    """Remaining QP options (cost form, iterations, solver); its vehicle_width and
    kappa_bound are replaced by the two fields above."""
    curvature: Literal["numerical", "spline"] = "numerical"
    """Curvature fed to the speed profile: the author's numerical method (chord windows
    ``psi_window`` / ``kappa_window``, ~4 m of smoothing, what pure pursuit with its
    lookahead can follow) or the raceline spline's exact curvature (its apex peaks are
    higher, so the planned laps are slower; ``benchmarks/bench_trajopt.py`` prints the
    lap times of both)."""
    psi_window: float = 1.0
    """Numerical method: heading from the chord between the points this far before and
    after (m)."""
    kappa_window: float = 2.0
    """Numerical method: curvature from headings ±kappa_window apart (m)."""
    profile: Literal["closed", "open"] = "closed"
    """``closed``: periodic profile over the loop; ``open``: the author's estimate (v_start =
    v_max, no end condition, closing element skipped)."""
    speed: SpeedParams = field(default_factory=SpeedParams)
    """Friction and acceleration limits of the speed profile."""


@dataclass(frozen=True)
class Raceline:
    """A raceline with its speed profile, as points every ``spacing`` metres around the loop.

    Attributes:
        s: (N,) arc length of each point from the first (m).
        points: (N, 2) positions (m); the loop is closed implicitly.
        psi: (N,) heading from +x (rad).
        kappa: (N,) curvature used by the speed profile (1/m).
        v: (N,) planned speed (m/s).
        a_x: (N,) planned longitudinal acceleration (m/s²).
        length: loop length (m).
        lap_time: planned lap time of the chosen profile (s).
        lap_time_closed: periodic profile over the whole loop (s).
        lap_time_open: the author's estimate, open profile from v_max, closing element
            skipped (s).
        speed: the speed-profile parameters used.
        linearisation_error: the raceline QP's last linearisation error (1/m).
        path: the raceline's own arc-length spline as a Track (widths = corridor left);
            None when loaded from a file, like the three diagnostics below.
        result: the raceline QP's result (α along the smoothed reference's normals).
        smoothing: the smoothing pass's result, or None.
        reference: the (smoothed) reference the raceline QP ran on.
    """

    s: np.ndarray
    points: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    v: np.ndarray
    a_x: np.ndarray
    length: float
    lap_time: float
    lap_time_closed: float
    lap_time_open: float
    speed: SpeedParams = field(default_factory=SpeedParams)
    linearisation_error: float = float("nan")
    path: Track | None = None
    result: MinCurvResult | None = None
    smoothing: MinCurvResult | None = None
    reference: Track | None = None

    def rows(self) -> np.ndarray:
        """(N, 7) columns s, x, y, psi, kappa, vx, ax of the racetracks-collection format.

        psi in that format is the TUMFTM heading (0 = +y, counter-clockwise), i.e. the
        mathematical heading minus π/2, wrapped to (-π, π].
        """
        psi_tum = np.angle(np.exp(1j * (self.psi - np.pi / 2.0)))
        return np.column_stack(
            [self.s, self.points[:, 0], self.points[:, 1], psi_tum, self.kappa, self.v, self.a_x]
        )

    def element_lengths(self) -> np.ndarray:
        """(N,) distances from each point to the next, the closing one last (m)."""
        seg = np.diff(np.vstack([self.points, self.points[:1]]), axis=0)
        return np.hypot(seg[:, 0], seg[:, 1])

    def lap_time_from(self, position: np.ndarray, v_start: float = 0.0) -> float:
        """Planned time of one lap from ``position`` starting at ``v_start`` (s).

        The loop is rotated to the raceline point nearest ``position`` and closed there;
        the open profile starts at ``v_start`` and must arrive at the periodic profile's
        speed at that point (the lap is followed by more laps). A standing start
        (v_start = 0) is what a simulated lap from rest is compared against.
        """
        d = self.points - np.asarray(position, dtype=float)[None, :2]
        k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
        n = self.points.shape[0]
        order = np.concatenate([np.arange(k, n), np.arange(k + 1)])
        ds = np.roll(self.element_lengths(), -k)
        prof = speed_profile(
            self.kappa[order], ds, self.speed, closed=False, v_start=v_start, v_end=self.v[k]
        )
        return prof.lap_time

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The raceline as named arrays (for ``np.savez``; see :meth:`from_arrays`)."""
        scalars = [self.length, self.lap_time, self.lap_time_closed, self.lap_time_open]
        speed = [getattr(self.speed, f.name) for f in fields(SpeedParams)]
        return {
            "s": self.s,
            "points": self.points,
            "psi": self.psi,
            "kappa": self.kappa,
            "v": self.v,
            "a_x": self.a_x,
            "scalars": np.array(scalars + [self.linearisation_error]),
            "speed": np.array(speed, dtype=float),
        }

    @classmethod
    def from_arrays(cls, data: Mapping[str, np.ndarray]) -> Raceline:
        """Rebuild a raceline written by :meth:`to_arrays` (without the diagnostics).

        Raises:
            KeyError, ValueError: the arrays are incomplete or inconsistent.
        """
        names = [f.name for f in fields(SpeedParams)]
        speed_vals = np.asarray(data["speed"], dtype=float)
        if speed_vals.size != len(names):
            raise ValueError("speed parameters do not match this version")
        speed = SpeedParams(**dict(zip(names, map(float, speed_vals), strict=True)))
        sc = np.asarray(data["scalars"], dtype=float)
        arrays = {k: np.asarray(data[k], dtype=float) for k in ("s", "psi", "kappa", "v", "a_x")}
        pts = np.asarray(data["points"], dtype=float)
        n = pts.shape[0]
        if pts.shape != (n, 2) or any(a.shape != (n,) for a in arrays.values()) or sc.size != 5:
            raise ValueError("raceline arrays have inconsistent shapes")
        return cls(
            points=pts,
            length=float(sc[0]),
            lap_time=float(sc[1]),
            lap_time_closed=float(sc[2]),
            lap_time_open=float(sc[3]),
            linearisation_error=float(sc[4]),
            speed=speed,
            **arrays,
        )


def numerical_heading_curvature(
    points: np.ndarray,
    closed: bool,
    psi_window: float = 1.0,
    kappa_window: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Heading and curvature by finite chords (TPH's numerical method.7).

    With Δ the mean spacing, k_ψ = round(psi_window/Δ) and k_κ = round(kappa_window/Δ)
    (at least 1): ψ_i = atan2 of the chord p_{i+k_ψ} - p_{i-k_ψ}, and
    κ_i = wrap(ψ_{i+k_κ} - ψ_{i-k_κ}) / (s_{i+k_κ} - s_{i-k_κ}); indices wrap when closed
    and are clipped to the ends (one-sided) when open.

    Returns:
        (psi, kappa), each (N,): heading from +x (rad) and curvature (1/m).
    """
    p = np.ascontiguousarray(points, dtype=float)
    seg_len = chord_lengths(p, closed)
    s = np.concatenate([[0.0], np.cumsum(seg_len)])
    spacing = float(np.mean(seg_len))
    k_psi = max(int(round(psi_window / spacing)), 1)
    k_kap = max(int(round(kappa_window / spacing)), 1)
    return _chord_heading_curvature(p, s, closed, k_psi, k_kap)


@njit(cache=True, error_model="numpy")
def _chord_heading_curvature(
    p: np.ndarray, s: np.ndarray, closed: bool, k_psi: int, k_kap: int
) -> tuple[np.ndarray, np.ndarray]:
    """The chords of :func:`numerical_heading_curvature` over ``k_psi`` and ``k_kap`` nodes,
    on (N, 2) points with arc lengths ``s`` ((N + 1,) closed, the last the loop's length;
    (N,) open)."""
    n = p.shape[0]
    total = s[-1]
    psi = np.empty(n)
    for i in range(n):
        if closed:
            hi, lo = (i + k_psi) % n, (i - k_psi) % n
        else:
            hi, lo = min(i + k_psi, n - 1), max(i - k_psi, 0)
        psi[i] = math.atan2(p[hi, 1] - p[lo, 1], p[hi, 0] - p[lo, 0])
    kappa = np.empty(n)
    for i in range(n):
        if closed:
            hi, lo = (i + k_kap) % n, (i - k_kap) % n
            s_hi = s[hi] + (total if i + k_kap >= n else 0.0)
            s_lo = s[lo] - (total if i - k_kap < 0 else 0.0)
        else:
            hi, lo = min(i + k_kap, n - 1), max(i - k_kap, 0)
            s_hi, s_lo = s[hi], s[lo]
        d = psi[hi] - psi[lo]
        kappa[i] = math.atan2(math.sin(d), math.cos(d)) / (s_hi - s_lo)
    return psi, kappa


def _shifted_widths(widths: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Widths after moving each point by α along its left normal: [w_r + α, w_l - α]."""
    return np.column_stack([widths[:, 0] + alpha, widths[:, 1] - alpha])


def compute_raceline(
    track: Track, params: RacelineParams | None = None, grid: OccupancyGrid | None = None
) -> Raceline:
    """The offline raceline of a closed track (see the module docstring for the steps).

    Args:
        track: the track (its centre line and widths).
        params: pipeline parameters; the defaults are the author's global settings with the
            project's consistent cost.
        grid: the track's map; with ``params.wall_margin`` the corridor is cut to the free
            space measured on it (None: the widths alone).

    Returns:
        The raceline with its speed profile and the QP diagnostics.

    Raises:
        TrajoptError: a QP failed (too narrow, crossed normals, infeasible, solver).
    """
    prm = params or RacelineParams()
    ref = track.resample(prm.spacing)
    widths = ref.widths if prm.half_width is None else np.full_like(ref.widths, prm.half_width)
    if grid is not None and prm.wall_margin is not None:
        room = free_widths(grid, ref.points, ref.normals) - prm.wall_margin
        widths = np.minimum(widths, np.maximum(room, 0.0) + 0.5 * prm.vehicle_width)
    smoothing = None
    if prm.smoothing == "mincurv":
        band = np.full_like(widths, prm.smoothing_band)
        smooth_params = replace(prm.mincurv, vehicle_width=0.0, kappa_bound=None, iterations=1)
        smoothing = min_curvature(
            ref.points, band, closed=True, normals=ref.normals, params=smooth_params
        )
        shifted = _shifted_widths(widths, smoothing.alpha)
        ref = Track(smoothing.points, shifted, name=track.name).resample(prm.spacing)
        widths = ref.widths
    qp_params = replace(prm.mincurv, vehicle_width=prm.vehicle_width, kappa_bound=prm.kappa_bound)
    result = min_curvature(ref.points, widths, closed=True, normals=ref.normals, params=qp_params)
    corridor = _shifted_widths(widths, result.alpha) - 0.5 * prm.vehicle_width
    path = Track(result.points, np.maximum(corridor, 0.0), name=track.name).resample(prm.spacing)
    pts = path.points
    if prm.curvature == "numerical":
        psi, kappa = numerical_heading_curvature(pts, True, prm.psi_window, prm.kappa_window)
    else:
        psi, kappa = path.heading, path.curvature
    seg = np.diff(np.vstack([pts, pts[:1]]), axis=0)
    ds = np.hypot(seg[:, 0], seg[:, 1])
    closed_profile = speed_profile(kappa, ds, prm.speed, closed=True)
    open_profile = speed_profile(
        kappa, ds[:-1], prm.speed, closed=False, v_start=prm.speed.v_max, v_end=None
    )
    chosen = closed_profile if prm.profile == "closed" else open_profile
    s = np.concatenate([[0.0], np.cumsum(ds)])[:-1]
    return Raceline(
        s=s,
        points=pts,
        psi=psi,
        kappa=kappa,
        v=chosen.v,
        a_x=chosen.a_x,
        length=float(np.sum(ds)),
        lap_time=chosen.lap_time,
        lap_time_closed=closed_profile.lap_time,
        lap_time_open=open_profile.lap_time,
        speed=prm.speed,
        linearisation_error=result.linearisation_error,
        path=path,
        result=result,
        smoothing=smoothing,
        reference=ref,
    )
