r"""The MPCC's reference: a centre line with widths, entering the QP as numbers.

A :class:`Reference` is a dense table of the centre line c(s) sampled every
``spacing`` metres of arc length s: points, tangent angle Φ(s) (unwrapped, continuous),
curvature κ(s) and half-widths [w_r, w_l]. :meth:`Reference.sample` reads it at any s by
linear interpolation (one ``np.interp`` per quantity, no symbolic graph), so a new local map
costs one spline fit and one table, never a new optimisation problem.

* :meth:`Reference.from_track` (global): the track's periodic spline, once per track. s is
  unwrapped: s and s + L are the same place, and Φ(s + L) = Φ(s) + 2π·(turning number),
  so headings stay continuous across the start line lap after lap. The raw centre lines
  have corners tighter than the car can turn (aut: κ up to 2.2 1/m, a radius of 0.45 m,
  inside the usable half-width, where the arc-length parameterisation folds: the nearest
  centre point jumps for positions beyond the centre of curvature); :func:`smooth_track`
  first straightens them by a minimum-curvature pass inside a narrow band around the
  raw line (widths moved with it, so the boundaries stay where they are).
* :meth:`Reference.from_path` (local): an open centre line in the vehicle frame, e.g. a
  local map, through a cubic interpolating spline in its chord length. It is continued by
  straight lines along its end tangents (``extend_back`` behind, ``extend_front`` ahead,
  with the end widths), so that the car's projection and a horizon longer than the
  visible track stay defined; :attr:`Reference.s_end` marks where the seen part ends.

Projection (:meth:`Reference.project`): the nearest table segment to a point, searched in
a window around a guess (or everywhere), refined onto the segment.

Speed envelope (:func:`with_envelope`): the fastest speed v_env(s) from which the rest of
the reference can still be driven, by the forward-backward profile
(:func:`lmrace.core.speed.speed_profile`) on its curvature averaged over a short window,
with the friction diamond |a_x| + |a_y| ≤ μ g; an open reference ends at its end speed
and keeps it on the straight continuation. The MPCC bounds the speed of every stage by it
(or of the last one only: a terminal set, so that a plan never ends faster than the car
can still slow down for what comes after its horizon).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.interpolate import make_interp_spline

from lmrace.core.mincurv import MinCurvParams, min_curvature
from lmrace.core.speed import SpeedParams, speed_profile
from lmrace.core.track import Track

TABLE_SPACING = 0.05
"""Arc-length spacing of the global reference table (m): linear interpolation between
samples of a curve of curvature κ is then off by κ h² / 8 < 0.4 mm for κ ≤ 1 1/m."""
LOCAL_TABLE_SPACING = 0.1
"""Arc-length spacing of a local reference table (m)."""
SMOOTHING_SPACING = 0.2
"""Node spacing of the minimum-curvature smoothing of a track's centre line (m)."""
MIN_CHORD = 1e-6
"""Consecutive centre points closer than this are merged (m)."""


@dataclass(frozen=True)
class RefSample:
    """The reference read at n arc lengths.

    Attributes:
        point: (n, 2) centre-line points c(s) (m).
        phi: (n,) tangent angles Φ(s) (rad, continuous in s).
        kappa: (n,) curvatures κ(s) (1/m, > 0 turning left).
        widths: (n, 2) half-widths [right, left] (m).
    """

    point: np.ndarray
    phi: np.ndarray
    kappa: np.ndarray
    widths: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """(n, 2) unit left normals (-sin Φ, cos Φ)."""
        return np.stack([-np.sin(self.phi), np.cos(self.phi)], axis=-1)


@dataclass(frozen=True, eq=False)
class Reference:
    """A centre line sampled densely in arc length (see the module docstring).

    Attributes:
        s: (m,) increasing arc lengths of the table (m).
        points: (m, 2) centre-line points (m).
        phi: (m,) unwrapped tangent angles (rad).
        kappa: (m,) curvatures (1/m).
        widths: (m, 2) half-widths [right, left] (m).
        closed: a loop (s is periodic with :attr:`length`) or an open path.
        length: loop length (closed) or the table's s range (open) (m).
        s_end: end of the seen part (open; ``inf`` for a loop) (m).
        turn: Φ(s + L) - Φ(s) of a loop (rad; 0 when open).
        envelope: (m,) speed envelope v_env(s) (m/s), or None (:func:`with_envelope`).
    """

    s: np.ndarray
    points: np.ndarray
    phi: np.ndarray
    kappa: np.ndarray
    widths: np.ndarray
    closed: bool
    length: float
    s_end: float = float("inf")
    turn: float = 0.0
    envelope: np.ndarray | None = None

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_track(cls, track: Track, spacing: float = TABLE_SPACING) -> Reference:
        """The closed reference of a :class:`~lmrace.core.track.Track` (its spline)."""
        n = max(int(np.ceil(track.length / spacing)), 8)
        s = np.linspace(0.0, track.length, n + 1)
        phi = np.unwrap(track.heading_at(s))
        return cls(
            s=s,
            points=track.at(s),
            phi=phi,
            kappa=track.curvature_at(s),
            widths=track.widths_at(s),
            closed=True,
            length=float(track.length),
            turn=float(phi[-1] - phi[0]),
        )

    @classmethod
    def from_path(
        cls,
        points: np.ndarray,
        widths: np.ndarray,
        extend_back: float,
        extend_front: float,
        spacing: float = LOCAL_TABLE_SPACING,
        kappa_window: float = 0.0,
    ) -> Reference:
        """An open reference through ``points`` (m, 2) with ``widths`` (m, 2) [right, left].

        The path is parameterised by its chord length from the first point (s = 0) and
        continued straight for ``extend_back`` metres before it and ``extend_front`` after
        it; :attr:`s_end` is its own length; the curvature is averaged over
        ``kappa_window`` metres (a scan's centre line has a noisy second derivative). At
        least 2 distinct points are needed.
        """
        pts = np.asarray(points, dtype=float)
        wid = np.asarray(widths, dtype=float)
        chord = np.hypot(*np.diff(pts, axis=0).T)
        keep = np.concatenate([[True], chord > MIN_CHORD])
        pts, wid = pts[keep], wid[keep]
        if pts.shape[0] < 2:
            raise ValueError("a path reference needs at least 2 distinct points")
        knots = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        total = float(knots[-1])
        spline = make_interp_spline(knots, pts, k=min(3, pts.shape[0] - 1), axis=0)
        n_in = max(int(np.ceil(total / spacing)), 1) + 1
        s_in = np.linspace(0.0, total, n_in)
        d1 = spline(s_in, 1)
        d2 = spline(s_in, 2)
        phi = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
        speed = np.maximum(np.hypot(d1[:, 0], d1[:, 1]), MIN_CHORD)
        kappa = moving_average(
            (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3,
            int(round(kappa_window / spacing)),
        )
        w_in = np.column_stack([np.interp(s_in, knots, wid[:, j]) for j in range(2)])
        p_in = spline(s_in)
        n_back = int(np.ceil(extend_back / spacing)) if extend_back > 0 else 0
        n_front = int(np.ceil(extend_front / spacing)) if extend_front > 0 else 0
        s_back = -spacing * np.arange(n_back, 0, -1)
        s_front = total + spacing * np.arange(1, n_front + 1)
        t0 = np.array([np.cos(phi[0]), np.sin(phi[0])])
        t1 = np.array([np.cos(phi[-1]), np.sin(phi[-1])])
        s_all = np.concatenate([s_back, s_in, s_front])
        p_all = np.vstack(
            [p_in[0] + s_back[:, None] * t0, p_in, p_in[-1] + (s_front - total)[:, None] * t1]
        )
        phi_all = np.concatenate([np.full(n_back, phi[0]), phi, np.full(n_front, phi[-1])])
        kappa_all = np.concatenate([np.zeros(n_back), kappa, np.zeros(n_front)])
        w_all = np.vstack([np.repeat(w_in[:1], n_back, 0), w_in, np.repeat(w_in[-1:], n_front, 0)])
        return cls(
            s=s_all,
            points=p_all,
            phi=phi_all,
            kappa=kappa_all,
            widths=w_all,
            closed=False,
            length=float(s_all[-1] - s_all[0]),
            s_end=total,
        )

    # ------------------------------------------------------------------ reading
    @property
    def s_min(self) -> float:
        """Smallest arc length of the table (m; ``-inf`` for a loop)."""
        return float("-inf") if self.closed else float(self.s[0])

    @property
    def s_max(self) -> float:
        """Largest arc length of the table (m; ``inf`` for a loop)."""
        return float("inf") if self.closed else float(self.s[-1])

    def _table_s(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s inside the table, lap count) for arc lengths ``s``."""
        if not self.closed:
            return s, np.zeros_like(s)
        laps = np.floor((s - self.s[0]) / self.length)
        return s - laps * self.length, laps

    def sample(self, s: np.ndarray) -> RefSample:
        """The reference at arc lengths ``s`` (n,) (m); an open one is clamped at its ends."""
        s = np.asarray(s, dtype=float)
        t, laps = self._table_s(s)
        tab = self.s
        return RefSample(
            point=np.stack(
                [np.interp(t, tab, self.points[:, 0]), np.interp(t, tab, self.points[:, 1])],
                axis=-1,
            ),
            phi=np.interp(t, tab, self.phi) + laps * self.turn,
            kappa=np.interp(t, tab, self.kappa),
            widths=np.stack(
                [np.interp(t, tab, self.widths[:, 0]), np.interp(t, tab, self.widths[:, 1])],
                axis=-1,
            ),
        )

    def envelope_at(self, s: np.ndarray) -> np.ndarray:
        """v_env at arc lengths ``s`` (n,) (m/s; ``inf`` without an envelope)."""
        s = np.asarray(s, dtype=float)
        if self.envelope is None:
            return np.full(s.shape, np.inf)
        t, _ = self._table_s(s)
        return np.interp(t, self.s, self.envelope)

    def project_many(self, points: np.ndarray, s_guess: np.ndarray, window: float) -> np.ndarray:
        """Arc lengths (n,) of the reference points nearest to ``points`` (n, 2), each
        searched within ``s_guess ± window`` (unwrapped next to its guess on a loop)."""
        m = self.s.size
        spacing = self.length / (m - 1)
        half = int(np.ceil(window / spacing))
        t, _ = self._table_s(np.asarray(s_guess, dtype=float))
        i0 = np.searchsorted(self.s, t)
        idx = i0[:, None] + np.arange(-half, half + 1)[None, :]  # (n, w)
        idx = np.mod(idx, m - 1) if self.closed else np.clip(idx, 0, m - 2)
        start = self.points[idx]  # (n, w, 2)
        seg = self.points[idx + 1] - start
        rel = points[:, None, :] - start
        len2 = np.maximum(np.einsum("nwi,nwi->nw", seg, seg), MIN_CHORD**2)
        frac = np.clip(np.einsum("nwi,nwi->nw", rel, seg) / len2, 0.0, 1.0)
        off = rel - frac[..., None] * seg
        k = np.argmin(np.einsum("nwi,nwi->nw", off, off), axis=1)
        rows = np.arange(points.shape[0])
        best = idx[rows, k]
        s = self.s[best] + frac[rows, k] * (self.s[best + 1] - self.s[best])
        if self.closed:
            s = s + self.length * np.round((s_guess - s) / self.length)
        return s

    def project(
        self, point: np.ndarray, s_guess: float | None = None, window: float = 3.0
    ) -> float:
        """Arc length of the reference point nearest to ``point`` (2,) (m).

        With ``s_guess`` the search covers ``s_guess ± window`` and, on a loop, the
        result is unwrapped next to the guess; without it the whole table is searched.
        """
        p = np.asarray(point, dtype=float)
        m = self.s.size
        if s_guess is None:
            idx = np.arange(m - 1)
        else:
            t, _ = self._table_s(np.array([s_guess]))
            i0 = int(np.searchsorted(self.s, t[0]))
            half = int(np.ceil(window / max(self.length / (m - 1), MIN_CHORD)))
            idx = np.arange(i0 - half, i0 + half + 1)
            idx = np.mod(idx, m - 1) if self.closed else idx[(idx >= 0) & (idx < m - 1)]
        start = self.points[idx]
        seg = self.points[idx + 1] - start
        len2 = np.maximum(np.einsum("ij,ij->i", seg, seg), MIN_CHORD**2)
        frac = np.clip(np.einsum("ij,ij->i", p - start, seg) / len2, 0.0, 1.0)
        off = p - start - frac[:, None] * seg
        k = int(np.argmin(np.einsum("ij,ij->i", off, off)))
        i = int(idx[k])
        s = float(self.s[i] + frac[k] * (self.s[i + 1] - self.s[i]))
        if self.closed and s_guess is not None:
            s += self.length * round((s_guess - s) / self.length)
        return s


def moving_average(values: np.ndarray, width: int, periodic: bool = False) -> np.ndarray:
    """``values`` (n,) averaged over ``width`` samples, the ends padded with the end values
    (or wrapped around, ``periodic``); ``width`` ≤ 1 returns them unchanged."""
    if width <= 1:
        return values
    padded = np.pad(values, width, mode="wrap" if periodic else "edge")
    return np.convolve(padded, np.ones(width) / width, mode="same")[width:-width]


def with_envelope(
    ref: Reference, limits: SpeedParams, window: float, v_end: float | None = None
) -> Reference:
    """``ref`` with its speed envelope (module docstring).

    Args:
        ref: the reference.
        limits: friction, motor and speed limits of the profile.
        window: arc length the curvature is averaged over (m); 0 for none.
        v_end: open references: the speed bound at the end of the seen part and beyond
            (m/s; None: free).
    """
    width = int(round(window / float(ref.s[1] - ref.s[0])))
    if ref.closed:  # the table repeats its first sample at s = L
        kappa = moving_average(ref.kappa[:-1], width, periodic=True)
        prof = speed_profile(kappa, np.diff(ref.s), limits, closed=True)
        env = np.append(prof.v, prof.v[0])
    else:
        kappa = moving_average(ref.kappa, width)
        seen = ref.s <= ref.s_end + 1e-9
        prof = speed_profile(kappa[seen], np.diff(ref.s[seen]), limits, closed=False, v_end=v_end)
        env = np.full(ref.s.size, limits.v_max if v_end is None else float(v_end))
        env[seen] = prof.v
    return replace(ref, envelope=env)


def smooth_track(track: Track, band: float, kappa_bound: float | None, iterations: int) -> Track:
    """The centre line of ``track`` smoothed by a minimum-curvature QP (Clarabel) whose
    offsets stay within ±``band`` of the raw line, with |κ| ≤ ``kappa_bound`` and
    ``iterations`` re-linearisations; the widths move with the line (w_r + α, w_l - α).

    Raises:
        lmrace.core.mincurv.TrajoptError: the QP failed.
    """
    ref = track.resample(SMOOTHING_SPACING)
    params = MinCurvParams(vehicle_width=0.0, kappa_bound=kappa_bound, iterations=iterations)
    result = min_curvature(
        ref.points, np.full_like(ref.widths, band), closed=True, normals=ref.normals,
        params=params,
    )  # fmt: skip
    alpha = result.alpha
    widths = np.column_stack([ref.widths[:, 0] + alpha, ref.widths[:, 1] - alpha])
    return Track(result.points, widths, name=track.name)
