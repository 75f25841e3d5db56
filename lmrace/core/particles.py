"""Operations on a weighted particle set of poses (x, y, ψ): the arithmetic of Monte Carlo
localisation (:mod:`lmrace.core.localisation`, :mod:`lmrace.core.global_search`).

Weights are carried as log-weights ℓ (any offset) and normalised with a softmax; resampling
is low-variance (systematic); a pose average takes the circular mean of the headings.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-π, π) (rad)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def normalised_weights(log_weights: np.ndarray) -> np.ndarray:
    """(P,) weights w = softmax(ℓ), summing to 1 (ℓ: log-weights, any offset)."""
    w = np.exp(log_weights - log_weights.max())
    return w / w.sum()


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / Σ w_i² of normalised weights: P for uniform weights, 1 for a single particle."""
    return float(1.0 / np.dot(weights, weights))


def systematic_resample(weights: np.ndarray, u: float, count: int | None = None) -> np.ndarray:
    """Indices of a low-variance (systematic) resampling.

    Args:
        weights: (P,) normalised weights.
        u: one uniform draw in [0, 1).
        count: number N of draws (default P).

    Returns:
        (N,) sorted int indices at the points (u + k) / N, k = 0..N-1, of the cumulative
        weights: particle i is drawn ⌊N w_i⌋ or ⌈N w_i⌉ times.
    """
    n = weights.shape[0] if count is None else int(count)
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # guard against rounding: every point lands on a particle
    points = (u + np.arange(n)) / n  # (u + N - 1) / N rounds to 1.0 when u is near 1
    return np.minimum(np.searchsorted(cumulative, points, side="right"), weights.shape[0] - 1)


def weighted_pose(
    particles: np.ndarray, weights: np.ndarray, radius: float = math.inf
) -> np.ndarray:
    """(3,) the weighted mean position and circular mean heading of the particles.

    Args:
        particles: (P, 3) x, y (m), ψ (rad).
        weights: (P,) normalised weights.
        radius: only the particles within this distance of the most likely one count
            (m): the mean of its mode when the cloud has split, e.g. after a global
            re-initialisation; a cloud within ``radius`` gives the plain weighted mean.
    """
    if math.isfinite(radius):
        best = particles[int(np.argmax(weights)), :2]
        near = np.hypot(particles[:, 0] - best[0], particles[:, 1] - best[1]) <= radius
        if not near.all():
            particles, weights = particles[near], weights[near] / weights[near].sum()
    x, y = weights @ particles[:, 0], weights @ particles[:, 1]
    psi = math.atan2(weights @ np.sin(particles[:, 2]), weights @ np.cos(particles[:, 2]))
    return np.array([x, y, psi])
