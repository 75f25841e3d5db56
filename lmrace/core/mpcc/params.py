"""Parameters of the MPCC: horizon, cost weights, limits and solver settings.

The planner configurations (``global-mpcc``, ``local-mpcc``) inherit these fields, so
every one of them is a ``planner.<name>`` key; the defaults are defined here, once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lmrace.core.speed import SpeedParams

DIAMOND = 1.0
"""Combined-slip exponent of the friction diamond |a_x| + |a_y| ≤ μ g (-)."""
STANDARD_GRAVITY = 9.81
"""g of the friction bounds (m/s²)."""


@dataclass(frozen=True)
class MpccParams:
    """The MPCC's horizon, model, cost, constraints and solver settings."""

    horizon: int = 20
    """Stages N of the horizon (-)."""
    dt: float = 0.04
    """Stage length (s): the planner period at 25 Hz, so stage 1 is the next step."""
    wheelbase: float = 0.33
    """Wheelbase L of the kinematic bicycle (m)."""
    mu: float = 0.7
    """Friction coefficient: the lateral acceleration of the kinematic bicycle is bounded,
    |v² tan δ / L| ≤ μ g, and the speed envelope brakes and accelerates within the
    friction diamond |a_x| + |a_y| ≤ μ g (-)."""
    # ---------------------------------------------------------------- cost
    weight_contour: float = 2.0
    """q_c on the contouring (lateral) error e_c² per stage (1/m²)."""
    weight_lag: float = 200.0
    """q_l on the lag (longitudinal) error e_l² per stage (1/m²): keeps s at the car."""
    weight_progress: float = 10.0
    """q_p on the progress over the horizon, -q_p (s_N - s_0) (1/m)."""
    weight_steer: float = 10.0
    """Regularisation of the steering towards the reference's own, q_δ (δ - δ_ref)² per
    stage, δ_ref = atan(L κ_ref) (1/rad²). The Gauss-Newton model sees the progress through
    cos ψ only to first order, so at the end of the horizon, where the steering barely
    changes the cost, it would swing δ from one friction bound to the other between
    iterations; this curvature keeps the tail on the reference's line, and it does not
    penalise the full lock a hairpin needs."""
    weight_speed: float = 0.0
    """Regularisation of the speed, q_v v² per stage (s²/m²)."""
    weight_progress_rate: float = 0.0
    """Regularisation of the progress rate, q_pr p² per stage (s²/m²)."""
    weight_steer_rate: float = 20.0
    """Input rate, q_Δδ (δ_k - δ_{k-1})² per stage; δ_{-1} is the last command (1/rad²)."""
    weight_speed_rate: float = 2.0
    """Input rate, q_Δv (v_k - v_{k-1})² per stage; v_{-1} the measured speed (s²/m²)."""
    regularisation: float = 1e-6
    """Added to every diagonal entry of the Hessian (keeps it positive definite) (-)."""
    # ---------------------------------------------------------------- constraints
    margin: float = 0.35
    """Distance kept from each boundary: the slab per stage is n·(p - c) ∈ [-w_r + m,
    w_l - m] (the author's exclusion) (m)."""
    slack_linear: float = 100.0
    """ρ₁ of the track slack σ ≥ 0, cost ρ₁ σ + ρ₂ σ² (1/m)."""
    slack_quadratic: float = 1000.0
    """ρ₂ of the track slack (1/m²)."""
    friction_slack_linear: float = 10.0
    """Linear penalty of the friction slack (s²/m): the friction bound is soft, so a
    plan that starts beyond it (the car steering hard at speed) stays feasible."""
    friction_slack_quadratic: float = 100.0
    """Quadratic penalty of the friction slack (s⁴/m²)."""
    max_steer: float = 0.4
    """Steering bound |δ| (rad)."""
    min_speed: float = 0.0
    """Lower speed bound (m/s): 0, so a plan can start from rest."""
    max_speed: float = 8.0
    """Upper speed bound (m/s)."""
    max_progress_rate: float = 12.0
    """Upper bound of p (m/s); its lower bound is 0."""
    accel: float = 8.5
    """Speed-up limit, v_k - v_{k-1} ≤ a dt, v_{-1} the measured speed (m/s²)."""
    decel: float = 8.5
    """Braking limit, v_k - v_{k-1} ≥ -a dt (m/s²)."""
    max_steer_rate: float = 3.2
    """Steering rate limit |δ_k - δ_{k-1}| ≤ rate dt, the car's actuator limit (rad/s)."""
    trust_progress: float = 1.0
    """Trust region of the progress: |s_k - s̄_k| ≤ this around the linearisation (m)."""
    speed_envelope: Literal["all", "terminal", "none"] = "all"
    """Bound the speeds by the reference's speed envelope v_env(s̄_{k+1}): at every stage
    (``all``), or only the last one (``terminal``, a terminal set: the car can still slow
    down for what lies beyond the horizon), or not at all (``none``)."""
    terminal_window: float = 1.0
    """Arc length the envelope's curvature is averaged over (m)."""
    linearisation_speed: float = 0.5
    """Speeds of the linearisation point are at least this (m/s): at v̄ = 0 the linear
    model could not steer (∂ψ̇/∂δ = v̄ / (L cos² δ̄)), and a car at rest would stay there."""
    # ---------------------------------------------------------------- solver
    sqp_iterations: int = 1
    """QPs per step from a warm start (1: real-time iteration) (-)."""
    cold_sqp_iterations: int = 3
    """QPs per step after a cold start (the first step of a lap, after a failure) (-)."""
    eps_abs: float = 1e-2
    """OSQP's absolute tolerance on the step's residuals (m, rad, m/s) (-)."""
    eps_rel: float = 1e-3
    """OSQP's relative tolerance (-). The dual residual is judged relative to the largest
    cost gradient, which the slack penalties set: at 1e-2 ADMM stops with the speed a few
    percent under an active speed bound."""
    check_termination: int = 5
    """OSQP checks its termination criteria every this many iterations (-)."""
    max_iter: int = 4000
    """OSQP's iteration limit per QP (-)."""
    cold_speed: float = 2.0
    """Progress rate of a cold-start guess when the car is slower (m/s)."""

    def check(self) -> list[str]:
        """Problems with these parameters (for a configuration's ``__post_init__``)."""
        problems = []
        if self.horizon < 2:
            problems.append(f"horizon must be >= 2 (got {self.horizon})")
        positive = ("dt", "wheelbase", "mu", "max_steer", "max_speed", "max_progress_rate",
                    "accel", "decel", "max_steer_rate", "trust_progress", "eps_abs", "eps_rel",
                    "weight_lag", "regularisation", "cold_speed")  # fmt: skip
        problems += [f"{n} must be > 0" for n in positive if not getattr(self, n) > 0]
        non_negative = ("terminal_window", "linearisation_speed", "weight_contour",
                        "weight_progress", "weight_steer", "weight_speed",
                        "weight_progress_rate", "weight_steer_rate", "weight_speed_rate",
                        "margin", "slack_linear", "slack_quadratic", "friction_slack_linear",
                        "friction_slack_quadratic", "min_speed")  # fmt: skip
        problems += [f"{n} must be >= 0" for n in non_negative if not getattr(self, n) >= 0]
        if not self.min_speed < self.max_speed:
            problems.append("min_speed must be < max_speed")
        counts = ("sqp_iterations", "cold_sqp_iterations", "max_iter", "check_termination")
        problems += [f"{n} must be >= 1" for n in counts if getattr(self, n) < 1]
        return problems

    @property
    def max_lateral_accel(self) -> float:
        """μ g (m/s²)."""
        return self.mu * STANDARD_GRAVITY

    def envelope_limits(self) -> SpeedParams:
        """The limits of the terminal speed envelope: the friction diamond at μ g, the
        speed-up limit and the speed bound."""
        return SpeedParams(
            mu=self.mu,
            ax_max=STANDARD_GRAVITY,
            ay_max=STANDARD_GRAVITY,
            a_machine=self.accel,
            v_max=self.max_speed,
            exponent=DIAMOND,
        )
