"""Map memory: the previous local map, moved by odometry, extends the new one where they agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lmrace.core.localmap_fusion import fuse, move

SPACING = 0.4
KW = {"tolerance": 0.4, "max_heading": 0.5, "spacing": SPACING, "max_length": 20.0}


def straight(x0: float, x1: float, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    x = np.arange(x0, x1 + 1e-9, SPACING)
    return np.column_stack([x, np.full_like(x, y)]), np.full((x.size, 2), 0.9)


def test_move_is_the_inverse_of_the_car_motion():
    pts = np.array([[1.0, 0.0], [2.0, 1.0]])
    motion = (0.3, 0.1, 0.2)
    moved = move(pts, motion)
    dx, dy, dyaw = motion
    back = moved @ np.array([[math.cos(dyaw), math.sin(dyaw)], [-math.sin(dyaw), math.cos(dyaw)]])
    np.testing.assert_allclose(back + [dx, dy], pts, atol=1e-12)
    np.testing.assert_allclose(move(pts, (0.0, 0.0, 0.0)), pts)


def test_a_shorter_new_map_is_extended_by_the_memory():
    new_c, new_w = straight(-1.0, 6.0)
    mem_c, mem_w = straight(-1.0, 15.0)
    mem_w = mem_w * 1.1  # the memory's widths come along with its points
    out = fuse(new_c, new_w, (mem_c, mem_w), **KW)
    assert out.consistent and out.appended > 0
    np.testing.assert_array_equal(out.centre[: new_c.shape[0]], new_c)
    assert out.centre[-1, 0] == pytest.approx(15.0)
    assert np.all(np.diff(out.centre[:, 0]) > 0.5 * SPACING)
    np.testing.assert_allclose(out.widths[new_c.shape[0] :], 0.99)


def test_a_longer_new_map_is_kept_as_it_is():
    new_c, new_w = straight(-1.0, 15.0)
    mem_c, mem_w = straight(-1.0, 6.0)
    out = fuse(new_c, new_w, (mem_c, mem_w), **KW)
    assert out.consistent and out.appended == 0
    assert out.centre is new_c


@pytest.mark.parametrize("offset", [0.6, -1.0])
def test_a_contradicting_memory_is_dropped(offset):
    """A new map that lies away from the memory where they overlap (another wall was
    chosen, or the memory was wrong) replaces it."""
    new_c, new_w = straight(-1.0, 6.0, y=offset)
    mem_c, mem_w = straight(-1.0, 15.0)
    out = fuse(new_c, new_w, (mem_c, mem_w), **KW)
    assert not out.consistent and out.appended == 0
    assert out.centre is new_c


def test_a_memory_turning_away_at_the_join_is_dropped():
    """The memory passes through the new map's end but runs at 45 degrees to it there."""
    new_c, new_w = straight(-1.0, 6.0)
    t = np.linspace(-0.3, 8.0, 25)[:, None]
    mem_c = np.array([6.0, 0.0]) + t * np.array([math.sqrt(0.5), math.sqrt(0.5)])
    out = fuse(new_c, new_w, (mem_c, np.full((mem_c.shape[0], 2), 0.9)), **KW)
    assert not out.consistent and out.appended == 0
    loose = fuse(
        new_c, new_w, (mem_c, np.full((mem_c.shape[0], 2), 0.9)), **{**KW, "max_heading": 1.0}
    )
    assert loose.consistent and loose.appended > 0


def test_the_fused_map_is_cut_at_its_maximum_length():
    new_c, new_w = straight(-1.0, 6.0)
    mem = straight(-1.0, 40.0)
    out = fuse(new_c, new_w, mem, **{**KW, "max_length": 12.0})
    length = np.hypot(*np.diff(out.centre, axis=0).T).sum()
    assert length <= 12.0 + 1e-9 and out.appended > 0


def test_no_memory_or_a_degenerate_one_leaves_the_map_alone():
    new_c, new_w = straight(-1.0, 6.0)
    for memory in (None, (np.zeros((1, 2)), np.zeros((1, 2)))):
        out = fuse(new_c, new_w, memory, **KW)
        assert out.consistent and out.appended == 0 and out.centre is new_c
