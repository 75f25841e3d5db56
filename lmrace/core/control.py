r"""Pure pursuit: steer towards the point where a lookahead circle meets the path.

Geometry (Coulter 1992). The car at position c with heading θ tracks a polyline path
p_0..p_{N-1} (closed: the last point joins the first). With speed v:

    l_d = max(l_c + l_s v, g e)                                            (lookahead)

(e: the car's distance to the path, g = ``offset_gain``, 0 by default: the plain law.)

1. **Nearest point.** The car is projected on every segment [p_i, p_{i+1}]
   (t = clip(((c - p_i)·d_i)/|d_i|², 0, 1)) and the closest projection (i*, t*) is kept.
   At 25 Hz on a ~1200-point raceline the search runs over a window of
   ``search_window`` metres of path around the previous result (the :class:`PurePursuit`
   tracker keeps it); the full scan is used for the first call, after a reset, or when the
   windowed result is farther than ``rescan_distance`` from the car.
2. **Lookahead point.** Walking forward from (i*, t*), the first point where the path
   leaves the circle |p - c| = l_d: on segment i, p(t) = p_i + t d_i, the exit root of
   |p_i + t d_i - c|² = l_d² is t = (-b + √(b² - a e))/a with a = |d_i|², b = d_i·(p_i - c),
   e = |p_i - c|² - l_d², taken if it lies in [t_start, 1]. The walk wraps around a closed
   path and stops at the last point of an open one (the lookahead point is then clamped to
   that end). If the circle never meets the path (the car is off it by more than l_d), the
   point l_d further along the path from the nearest point is used.
3. **Steering.** With the lookahead point at (x_la, y_la) in the vehicle frame (x forward,
   y left) and ℓ² = x_la² + y_la²:

       δ = atan(2 L y_la / ℓ²) = atan(2 L sin α / ℓ)                        (pure pursuit)

   i.e. δ = atan(L/R) for the circle of radius R = ℓ²/(2 y_la) through the car and the
   point, tangent to the heading; L is the wheelbase (0.33 m), α the angle to the point.
   The paper prints δ = arctan(L sin α / l_d) (eq. 1), without the factor 2 of the
   geometric law; the author's code and this module use the geometric law. |y_la| < 1e-6
   gives δ = 0. Clipped to ±``max_steer`` when set.
4. **Speed.** The path's speed profile at the nearest point, interpolated by t* (or, with
   ``speed_preview`` T > 0, the larger of that and the profile at the arc length s* + v T
   the car reaches T seconds later: a feed-forward for the lag of the speed controller
   when accelerating, braking is left as planned); optionally capped by the steering speed
   cap (below, ``cap_accel``, applied for |δ| ≥ ``cap_min_steer``).

Steering speed cap (:func:`steer_speed_cap`). Steering δ drives an arc of curvature
κ = tan|δ| / L; at speed v its lateral acceleration is v² κ, so the fastest speed at which
that arc stays within a lateral acceleration a is

    v_cap = √(a / κ) = √(a L / tan|δ|)                                      (speed cap)

(the paper author's global planner: a = f g with f = 1.2; FTG's continuous speed rule and
the local planner use the same law).

The functions are pure (arrays in, numbers out); :class:`PurePursuit` adds the window state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lmrace.core.localmap_geometry import nearest_on_segments

__all__ = [
    "PurePursuit",
    "PurePursuitParams",
    "clip_steer",
    "lookahead_point",
    "nearest_point",
    "path_segments",
    "pure_pursuit_steer",
    "pursuit_steer",
    "speed_at",
    "steer_speed_cap",
]

STRAIGHT_EPS = 1e-6
"""|y_la| below which the steering is 0 (m)."""


@dataclass(frozen=True)
class PurePursuitParams:
    """Pure-pursuit parameters (defaults: the author's global planner, ART)."""

    l_c: float = 0.6
    """Constant lookahead (m)."""
    l_s: float = 0.0875
    """Lookahead per unit speed (s); the author's 0.7 v / v_max with v_max = 8."""
    wheelbase: float = 0.33
    """Wheelbase L (m)."""
    max_steer: float | None = 0.4
    """Steering clip (rad); None: no clip."""
    cap_accel: float | None = None
    """Lateral acceleration a of the steering speed cap √(a L / tan|δ|) (m/s²; the
    author's 1.2 g = 11.772 ART, 1.5 g HEAD); None: no cap."""
    cap_min_steer: float = 0.03
    """|δ| below which the steering speed cap is not applied (rad)."""
    search_window: float = 3.0
    """Half-length of path searched around the previous nearest point (m)."""
    rescan_distance: float = 1.0
    """A windowed nearest point farther than this from the car triggers a full scan (m)."""
    speed_preview: float = 0.0
    """Where the profile rises, command its speed where the car will be this much later,
    s + v·T (s): a feed-forward for a lagging speed loop when accelerating,
    v(s + vT) ≈ v(s) + T a_x; braking commands stay at the car (0: off)."""
    offset_gain: float = 0.0
    """The lookahead is at least this times the car's distance to the path (-): joining a
    path from the side at an angle of at most asin(1/gain) instead of steering hard onto it
    (0: off, the plain law)."""


@dataclass(frozen=True)
class Segments:
    """Segment start points (S, 2), directions (S, 2), squared lengths and lengths (S,)."""

    start: np.ndarray
    direction: np.ndarray
    len2: np.ndarray
    length: np.ndarray
    closed: bool


def path_segments(path: np.ndarray, closed: bool) -> Segments:
    """The segments of an (N, 2) polyline, for the ``segs`` argument of the functions below
    when several of them run on the same path."""
    p = np.ascontiguousarray(path, dtype=float)
    direction, len2, length = _segments(p, closed)
    return Segments(p if closed else p[:-1], direction, len2, length, closed)


@njit(cache=True)
def _segments(p: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Directions d_k = p_{k+1} - p_k (S, 2), |d_k|² and |d_k| (S,) of the polyline's S
    segments (the closing one last when ``closed``)."""
    n = p.shape[0]
    m = n if closed else max(n - 1, 0)
    direction, len2, length = np.empty((m, 2)), np.empty(m), np.empty(m)
    for k in range(m):
        j = (k + 1) % n
        dx, dy = p[j, 0] - p[k, 0], p[j, 1] - p[k, 1]
        direction[k, 0], direction[k, 1] = dx, dy
        len2[k] = dx * dx + dy * dy
        length[k] = np.sqrt(len2[k])
    return direction, len2, length


def nearest_point(
    path: np.ndarray,
    position: np.ndarray,
    closed: bool,
    segments: np.ndarray | None = None,
    segs: Segments | None = None,
) -> tuple[int, float, float]:
    """The closest point of the polyline to ``position``.

    Args:
        path: (N, 2) path points.
        position: (2,) car position.
        closed: whether segment N-1 joins the last point to the first.
        segments: optional segment indices to search (a window); default all.

    Returns:
        (i, t, distance): segment index, parameter in [0, 1] and distance (m).
    """
    seg = segs or path_segments(path, closed)
    start, direction, len2 = seg.start, seg.direction, seg.len2
    if segments is not None:
        start, direction, len2 = start[segments], direction[segments], len2[segments]
    pos = np.asarray(position, dtype=float)
    k, t, d2 = nearest_on_segments(start, direction, len2, float(pos[0]), float(pos[1]))
    i = int(segments[k]) if segments is not None else k
    return i, t, math.sqrt(d2)


def lookahead_point(
    path: np.ndarray,
    position: np.ndarray,
    closed: bool,
    index: int,
    t: float,
    distance: float,
    segs: Segments | None = None,
) -> tuple[np.ndarray, int, float]:
    """Where the circle of radius ``distance`` around ``position`` leaves the path.

    The walk starts on segment ``index`` at parameter ``t`` (the nearest point), wraps
    around a closed path and is clamped at the end of an open one.

    Returns:
        (point, i, t): the (2,) lookahead point and its segment index and parameter.
    """
    seg = segs or path_segments(path, closed)
    c = np.asarray(position, dtype=float)
    x, y, i, tk = _lookahead_kernel(
        seg.start, seg.direction, seg.len2, seg.length, closed, index, t,
        float(c[0]), float(c[1]), distance,
    )  # fmt: skip
    return np.array([x, y]), i, tk


@njit(cache=True)
def _lookahead_kernel(
    start: np.ndarray,
    direction: np.ndarray,
    len2: np.ndarray,
    length: np.ndarray,
    closed: bool,
    index: int,
    t: float,
    cx: float,
    cy: float,
    distance: float,
) -> tuple[float, float, int, float]:
    """Step 2: (x, y, i, t) of the exit root, walking the segments from (index, t) once
    (around a closed path, to the end of an open one); else the point ``distance`` along
    the path from (index, t), clamped at an open end."""
    n_seg = start.shape[0]
    count = n_seg if closed else n_seg - index
    for j in range(count):
        i = (index + j) % n_seg
        rx, ry = start[i, 0] - cx, start[i, 1] - cy
        dx, dy = direction[i, 0], direction[i, 1]
        a = len2[i]
        b = dx * rx + dy * ry
        e = rx * rx + ry * ry - distance * distance
        disc = b * b - a * e
        if disc < 0.0 or not a > 0.0:
            continue
        root = (-b + math.sqrt(disc)) / a
        if (t if j == 0 else 0.0) <= root <= 1.0:
            return start[i, 0] + root * dx, start[i, 1] + root * dy, i, root
    remaining = distance + t * length[index]
    i = index
    for _ in range(n_seg):
        if remaining <= length[i] or (not closed and i == n_seg - 1):
            tt = min(remaining / length[i], 1.0) if length[i] > 0 else 0.0
            return start[i, 0] + tt * direction[i, 0], start[i, 1] + tt * direction[i, 1], i, tt
        remaining -= length[i]
        i = (i + 1) % n_seg
    return start[i, 0], start[i, 1], i, 0.0


def pure_pursuit_steer(pose: np.ndarray, point: np.ndarray, wheelbase: float) -> float:
    """δ = atan(2 L y_la / ℓ²) for a lookahead ``point`` seen from ``pose`` (x, y, yaw)."""
    dx, dy = float(point[0] - pose[0]), float(point[1] - pose[1])
    cy, sy = math.cos(pose[2]), math.sin(pose[2])
    y_la = -sy * dx + cy * dy
    ell2 = dx * dx + dy * dy
    if abs(y_la) < STRAIGHT_EPS or ell2 <= 0.0:
        return 0.0
    return math.atan(2.0 * wheelbase * y_la / ell2)


def clip_steer(steer: float, max_steer: float | None) -> float:
    """``steer`` clipped to ±``max_steer`` (no clip for None)."""
    if max_steer is None:
        return steer
    return min(max(steer, -max_steer), max_steer)


def pursuit_steer(
    path: np.ndarray,
    pose: np.ndarray,
    closed: bool,
    nearest: tuple[int, float],
    distance: float,
    wheelbase: float,
    max_steer: float | None,
    segs: Segments | None = None,
) -> tuple[float, np.ndarray]:
    """Steps 2-3: the clipped pure-pursuit steering for the car at ``pose`` on ``path``.

    Args:
        path: (N, 2) path points (the frame of ``pose``).
        pose: (3,) x, y (m), yaw (rad) of the car.
        closed: whether the path is a loop.
        nearest: (i, t) of the car's nearest path point (:func:`nearest_point`).
        distance: lookahead distance l_d (m).
        wheelbase: L (m).
        max_steer: steering clip (rad) or None.

    Returns:
        (steering angle (rad), the (2,) lookahead point).
    """
    i, t = nearest
    point, _, _ = lookahead_point(path, pose[:2], closed, i, t, distance, segs)
    steer = pure_pursuit_steer(pose, point, wheelbase)
    return clip_steer(steer, max_steer), point


def steer_speed_cap(steer: float, accel: float, wheelbase: float) -> float:
    """v_cap = √(a L / tan|δ|): the speed at which the steered arc has lateral
    acceleration ``accel`` (module docstring); inf for straight steering (m/s)."""
    tan = math.tan(abs(steer))
    if tan <= 0.0:
        return math.inf
    return math.sqrt(accel * wheelbase / tan)


def speed_at(speeds: np.ndarray, closed: bool, index: int, t: float) -> float:
    """The profile speed between point ``index`` and the next, interpolated by ``t``."""
    n = speeds.shape[0]
    j = (index + 1) % n if closed else min(index + 1, n - 1)
    return float((1.0 - t) * speeds[index] + t * speeds[j])


class PurePursuit:
    """Pure pursuit on one path, keeping the nearest-point window between calls.

    Args:
        path: (N, 2) path points (world or vehicle frame, as the poses).
        speeds: (N,) speed profile along the path (m/s).
        params: pure-pursuit parameters.
        closed: the path is a loop.
    """

    def __init__(
        self,
        path: np.ndarray,
        speeds: np.ndarray,
        params: PurePursuitParams | None = None,
        closed: bool = True,
    ) -> None:
        self.path = np.ascontiguousarray(path, dtype=float)
        self.speeds = np.asarray(speeds, dtype=float)
        if self.speeds.shape[0] != self.path.shape[0]:
            raise ValueError("speeds must have one value per path point")
        self.params = params or PurePursuitParams()
        self.closed = closed
        self._seg = path_segments(self.path, closed)
        self._s = np.concatenate([[0.0], np.cumsum(self._seg.length)])  # node arc lengths
        self._n_seg = self._seg.start.shape[0]
        mean_len = float(np.mean(self._seg.length))
        self._half_window = max(int(np.ceil(self.params.search_window / mean_len)), 2)
        self._last: int | None = None
        self.lookahead: np.ndarray = self.path[0].copy()
        """The last lookahead point (for plots and tests)."""

    def reset(self) -> None:
        """Forget the previous nearest point (the next call scans the whole path)."""
        self._last = None

    def nearest(self, position: np.ndarray) -> tuple[int, float, float]:
        """(i, t, distance) of the nearest path point, windowed around the previous one."""
        if self._last is not None and 2 * self._half_window + 1 < self._n_seg:
            offsets = np.arange(-self._half_window, self._half_window + 1)
            window = self._last + offsets
            window = (
                window % self._n_seg
                if self.closed
                else window[(window >= 0) & (window < self._n_seg)]
            )
            i, t, dist = nearest_point(self.path, position, self.closed, window, self._seg)
            if dist <= self.params.rescan_distance:
                self._last = i
                return i, t, dist
        i, t, dist = nearest_point(self.path, position, self.closed, None, self._seg)
        self._last = i
        return i, t, dist

    def speed_at_s(self, s: float) -> float:
        """The profile speed at arc length ``s`` along the path (wrapped when closed)."""
        n = self.path.shape[0]
        if self.closed:
            total = self._s[-1]
            return float(np.interp(s % total, self._s, np.append(self.speeds, self.speeds[0])))
        return float(np.interp(s, self._s[:n], self.speeds))

    def control(self, pose: np.ndarray, speed: float) -> tuple[float, float]:
        """(steering angle, speed command) for the car at ``pose`` (x, y, yaw) and ``speed``."""
        prm = self.params
        pose = np.asarray(pose, dtype=float)
        i, t, offset = self.nearest(pose[:2])
        l_d = max(prm.l_c + prm.l_s * max(float(speed), 0.0), prm.offset_gain * offset)
        steer, self.lookahead = pursuit_steer(
            self.path, pose, self.closed, (i, t), l_d, prm.wheelbase, prm.max_steer, self._seg
        )
        v_cmd = speed_at(self.speeds, self.closed, i, t)
        if prm.speed_preview > 0.0:
            s_car = self._s[i] + t * self._seg.length[i]
            ahead = self.speed_at_s(s_car + prm.speed_preview * max(float(speed), 0.0))
            v_cmd = max(v_cmd, ahead)
        if prm.cap_accel is not None and abs(steer) >= prm.cap_min_steer:
            v_cmd = min(v_cmd, steer_speed_cap(steer, prm.cap_accel, prm.wheelbase))
        return steer, v_cmd
