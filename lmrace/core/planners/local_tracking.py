r"""Step 4 of ``local-two-stage``: pure pursuit on the local plan, and its speed command.

From the car at the origin of the vehicle frame (x forward), on a plan's path (n, 2) and
speed profile (n,):

1. **Steering.** Pure pursuit (:mod:`lmrace.core.control`) with lookahead
   l_d = l_c + l_s v_0 gives the steering δ_a the path asks for; the command is δ_a
   clipped to ±``max_steer``.
2. **Raw speed.** The profile ``preview_const + preview_speed * v_0`` metres ahead of the
   car, capped by the steering speed cap √(a L / tan|δ|) on δ_a (``steer_cap_unclipped``;
   else on the clipped command): where the path turns tighter than the car can steer, it
   slows until the arc it can steer is the one it needs.
3. **Command.** The raw speed through a first-order filter, v_k = v_k-1 + Δt / (τ + Δt)
   (v_raw - v_k-1), with τ = ``speed_filter`` when it falls and ``speed_filter_rise`` when
   it rises, then held within v_0 + a_h ``speed_headroom``, where

       a_h = a_machine max(1 - v_0² tan|δ| / (L a_g), 0)                    (headroom)

   is what the turn on the clipped command δ leaves of the grip a_g (``headroom_grip``,
   by default the cap's a): the car accelerates out of a corner as it unwinds the
   steering, not at full power while still turning.

The functions are pure; the planner keeps the previous command the filter starts from.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lmrace.core.control import (
    clip_steer,
    nearest_point,
    path_segments,
    pursuit_steer,
    steer_speed_cap,
)

if TYPE_CHECKING:
    from lmrace.core.planners.local_two_stage_config import LocalTwoStageConfig

__all__ = ["pursue", "shape_speed"]

CAR = np.zeros(3)
"""The car's pose (x, y, yaw) in its own frame."""


def pursue(
    path: np.ndarray, speeds: np.ndarray, speed: float, cfg: LocalTwoStageConfig, cap: float
) -> tuple[float, float]:
    """Steps 1-2: (steering command (rad), raw speed command (m/s)) on ``path`` (n, 2) with
    profile ``speeds`` (n,) at the measured ``speed`` (m/s); ``cap``: the steering cap's
    lateral acceleration (m/s²; 0: off)."""
    v_0 = max(float(speed), 0.0)
    seg = path_segments(path, closed=False)
    i, t, _ = nearest_point(path, CAR[:2], False, None, seg)
    l_d = cfg.lookahead_const + cfg.lookahead_speed * v_0
    asked, _ = pursuit_steer(path, CAR, False, (i, t), l_d, cfg.wheelbase, None, seg)
    steer = clip_steer(asked, cfg.max_steer)
    s_nodes = np.concatenate([[0.0], np.cumsum(seg.length)])
    s_cmd = s_nodes[i] + t * seg.length[i] + cfg.preview_const + cfg.preview_speed * v_0
    v_raw = float(np.interp(s_cmd, s_nodes, speeds))
    if cap > 0:
        capped = asked if cfg.steer_cap_unclipped else steer
        v_raw = min(v_raw, steer_speed_cap(capped, cap, cfg.wheelbase))
    return steer, v_raw


def shape_speed(
    v_raw: float,
    speed: float,
    steer: float,
    before: float | None,
    period: float,
    cfg: LocalTwoStageConfig,
    grip: float,
) -> float:
    """Step 3: the speed command (m/s) from the raw one at the measured ``speed``, the
    steering command ``steer`` (rad) and the previous command ``before`` (None at a lap's
    first step: the filter starts from the measured speed); ``period``: time between
    commands (s); ``grip``: a_g of the headroom (m/s²; 0: a_machine)."""
    v_0 = max(float(speed), 0.0)
    v_cmd = v_raw
    if cfg.speed_filter > 0:
        start = v_0 if before is None else before
        tau = cfg.speed_filter
        if v_raw > start and cfg.speed_filter_rise is not None:
            tau = cfg.speed_filter_rise
        v_cmd = start + period / (tau + period) * (v_raw - start)
    if cfg.speed_headroom > 0:
        accel = cfg.a_machine
        if grip > 0:
            lateral = v_0 * v_0 * math.tan(abs(steer)) / cfg.wheelbase
            accel *= max(1.0 - lateral / grip, 0.0)
        v_cmd = min(v_cmd, v_0 + accel * cfg.speed_headroom)
    return v_cmd
