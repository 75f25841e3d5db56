r"""What the local planner assumes beyond the end of the visible map: the corner continues.

A local map ends where the LiDAR stops seeing the track, and in a corner that is where the
inner wall hides the rest of it. A minimum-curvature path on the visible part alone
straightens out of the corridor's open end: it cuts to the inside of the visible bend,
where the car then has to brake while turning into a corner it discovers a few metres at a
time (on saturating tyres, braking moves load off the rear axle and the car spins). The
end-speed condition (``end_kappa``) bounds the speed at the map's end but not the line.

:func:`hidden_corner` appends the corner the map's end points into: an arc of the assumed
sharpest curvature ``kappa`` turning the way the centre line turns over its last metres,
with the last half-widths. The QP then plans the line of a driver who knows a corner is
coming (wide on entry), and the speed profile brakes for the arc's curvature instead of
for a single end point. When the map ends straight, no side is more likely and nothing is
appended (the end-speed condition alone holds).

Arc from the end point p_e with heading psi_e and signed curvature k, at arc length u:
    p(u) = p_e + [sin(psi_e + k u) - sin(psi_e), cos(psi_e) - cos(psi_e + k u)] / k   (arc)

Turning direction: the heading change over the centre line's last ``window`` metres,
    turn = wrap(psi_{m-1} - psi_j),  s_{m-1} - s_j ≈ window;  k = sign(turn) kappa    (turn)
appended only when |turn| ≥ ``min_turn``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["hidden_corner"]


def hidden_corner(
    centre: np.ndarray,
    widths: np.ndarray,
    kappa: float,
    length: float,
    spacing: float,
    min_turn: float,
    window: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The reference extended by the hidden corner of the module docstring.

    Args:
        centre: (m, 2) centre line, m ≥ 2 (m), in any frame.
        widths: (m, 2) half-widths [right, left] (m).
        kappa: curvature of the assumed corner, > 0 (1/m).
        length: arc length appended (m); ≤ 0 appends nothing.
        spacing: distance between the appended points (m), > 0.
        min_turn: smallest heading change over ``window`` that says which way the corner
            turns (rad).
        window: length of the centre line's end that the turn is measured over (m).

    Returns:
        (centre, widths) with ``round(length / spacing)`` points appended, or the inputs
        unchanged when the end is straight (or too short to measure).
    """
    if length <= 0 or centre.shape[0] < 3:
        return centre, widths
    centre = np.ascontiguousarray(centre, dtype=float)
    psi_j, psi_e = _end_headings(centre, window)
    turn = (psi_e - psi_j + math.pi) % (2.0 * math.pi) - math.pi
    if abs(turn) < min_turn:
        return centre, widths
    k = math.copysign(kappa, turn)
    n = max(int(round(length / spacing)), 1)
    return _append_arc(centre, np.ascontiguousarray(widths, dtype=float), psi_e, k, spacing, n)


@njit(cache=True)
def _end_headings(centre: np.ndarray, window: float) -> tuple[float, float]:
    """(psi_j, psi_{m-1}) of (turn): the headings of the chord ``window`` (m) before the
    end of ``centre`` (m >= 3, 2) and of its last chord (rad)."""
    last = centre.shape[0] - 2  # the last chord's index
    from_end = 0.0
    back = 0  # chords summed from the end before reaching the window
    while back <= last:
        i = last - back
        from_end += np.hypot(centre[i + 1, 0] - centre[i, 0], centre[i + 1, 1] - centre[i, 1])
        if from_end >= window:
            break
        back += 1
    j = max(last - back, 0)
    psi_j = np.arctan2(centre[j + 1, 1] - centre[j, 1], centre[j + 1, 0] - centre[j, 0])
    psi_e = np.arctan2(centre[last + 1, 1] - centre[last, 1], centre[last + 1, 0] - centre[last, 0])
    return psi_j, psi_e


@njit(cache=True)
def _append_arc(
    centre: np.ndarray, widths: np.ndarray, psi_e: float, k: float, spacing: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """``centre`` (m, 2) and ``widths`` (m, 2) with n points of (arc) appended at
    u = spacing, 2 spacing, ... (m), each with the last half-widths."""
    m = centre.shape[0]
    out_c, out_w = np.empty((m + n, 2)), np.empty((m + n, 2))
    out_c[:m], out_w[:m] = centre, widths
    ex, ey = centre[m - 1, 0], centre[m - 1, 1]
    s_e, c_e = np.sin(psi_e), np.cos(psi_e)
    for i in range(n):
        u = spacing * (i + 1.0)
        out_c[m + i, 0] = ex + (np.sin(psi_e + k * u) - s_e) / k
        out_c[m + i, 1] = ey + (c_e - np.cos(psi_e + k * u)) / k
        out_w[m + i, 0], out_w[m + i, 1] = widths[m - 1, 0], widths[m - 1, 1]
    return out_c, out_w
