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
    seg = np.diff(centre, axis=0)
    ds = np.hypot(seg[:, 0], seg[:, 1])
    psi = np.arctan2(seg[:, 1], seg[:, 0])
    from_end = np.cumsum(ds[::-1])
    j = max(seg.shape[0] - 1 - int(np.searchsorted(from_end, window)), 0)
    turn = (psi[-1] - psi[j] + math.pi) % (2.0 * math.pi) - math.pi
    if abs(turn) < min_turn:
        return centre, widths
    k = math.copysign(kappa, turn)
    n = max(int(round(length / spacing)), 1)
    u = spacing * np.arange(1, n + 1)
    psi_e = psi[-1]
    arc = np.column_stack(
        [np.sin(psi_e + k * u) - math.sin(psi_e), math.cos(psi_e) - np.cos(psi_e + k * u)]
    )
    points = centre[-1] + arc / k
    return np.vstack([centre, points]), np.vstack([widths, np.repeat(widths[-1:], n, axis=0)])
