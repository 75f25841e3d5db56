"""The hidden corner appended beyond a local map's end (lmrace.core.localmap_horizon)."""

from __future__ import annotations

import numpy as np
import pytest

from lmrace.core.localmap_horizon import hidden_corner


def arc(kappa: float, length: float, spacing: float = 0.4) -> np.ndarray:
    """(n, 2) points of an arc from the origin along +x, signed curvature ``kappa``."""
    u = np.arange(0.0, length + 1e-9, spacing)
    if kappa == 0:
        return np.column_stack([u, np.zeros_like(u)])
    return np.column_stack([np.sin(kappa * u) / kappa, (1 - np.cos(kappa * u)) / kappa])


def widths_for(centre: np.ndarray) -> np.ndarray:
    w = np.empty((centre.shape[0], 2))
    w[:, 0] = np.linspace(1.0, 1.2, centre.shape[0])
    w[:, 1] = np.linspace(1.1, 0.9, centre.shape[0])
    return w


def test_a_map_ending_straight_is_left_as_it_is():
    centre = arc(0.0, 6.0)
    widths = widths_for(centre)
    out, out_w = hidden_corner(centre, widths, 0.8, 4.0, 0.4, 0.1, 2.0)
    assert out is centre and out_w is widths


def test_no_length_appends_nothing():
    centre = arc(0.3, 6.0)
    out, _ = hidden_corner(centre, widths_for(centre), 0.8, 0.0, 0.4, 0.1, 2.0)
    assert out is centre


@pytest.mark.parametrize("turn", [0.3, -0.3])
def test_a_turning_end_continues_into_the_sharpest_corner_the_same_way(turn):
    centre = arc(turn, 6.0)
    widths = widths_for(centre)
    kappa, length, spacing = 0.8, 4.0, 0.4
    out, out_w = hidden_corner(centre, widths, kappa, length, spacing, 0.1, 2.0)
    n = round(length / spacing)
    assert out.shape == (centre.shape[0] + n, 2) and out_w.shape == (out.shape[0], 2)
    np.testing.assert_array_equal(out[: centre.shape[0]], centre)
    np.testing.assert_array_equal(out_w[centre.shape[0] :], np.repeat(widths[-1:], n, axis=0))
    # the appended points lie on the circle of radius 1/kappa tangent to the map's end
    end, before = centre[-1], centre[-2]
    tangent = (end - before) / np.linalg.norm(end - before)
    side = np.sign(turn)
    middle = end + side / kappa * np.array([-tangent[1], tangent[0]])
    radii = np.linalg.norm(out[centre.shape[0] :] - middle, axis=1)
    np.testing.assert_allclose(radii, 1 / kappa, rtol=1e-12)
    steps = np.linalg.norm(np.diff(out[centre.shape[0] - 1 :], axis=0), axis=1)
    np.testing.assert_allclose(steps, 2 / kappa * np.sin(kappa * spacing / 2), rtol=1e-12)
    # and turn the same way as the map: the heading keeps changing with the turn's sign
    heading = np.unwrap(np.arctan2(*np.diff(out, axis=0)[:, ::-1].T))
    assert np.all(side * np.diff(heading[centre.shape[0] - 2 :]) > 0)


def test_a_gentle_turn_below_the_threshold_is_a_straight_end():
    centre = arc(0.02, 6.0)  # 0.04 rad over the last 2 m
    out, _ = hidden_corner(centre, widths_for(centre), 0.8, 4.0, 0.4, 0.1, 2.0)
    assert out is centre
