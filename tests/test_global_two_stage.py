"""Global two-stage settings: the steering speed cap that follows the assumed friction."""

from __future__ import annotations

import pytest

from lmrace.core.planners.global_two_stage import GlobalTwoStageConfig


def test_the_steering_cap_share_follows_the_assumed_friction():
    default = GlobalTwoStageConfig().pursuit_params().cap_accel
    assert default == pytest.approx(1.2 * 9.81)  # the author's 1.2 g
    assert GlobalTwoStageConfig(steer_cap_accel=None).pursuit_params().cap_accel is None
    assert GlobalTwoStageConfig(steer_cap_accel=0.0).pursuit_params().cap_accel is None
    with pytest.raises(ValueError, match="steer_cap_accel"):
        GlobalTwoStageConfig(steer_cap_accel=-1.0)
    for mu in (0.5, 0.8):
        cfg = GlobalTwoStageConfig(mu=mu, steer_cap_accel=11.772, steer_cap_share=0.75)
        assert cfg.pursuit_params().cap_accel == pytest.approx(0.75 * mu * cfg.ay_max)


def test_a_non_positive_cap_share_is_refused():
    with pytest.raises(ValueError, match="steer_cap_share"):
        GlobalTwoStageConfig(steer_cap_share=0.0)
