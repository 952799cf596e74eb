"""Formation shapes, frames and rotation."""

import math

import numpy as np
import pytest

from mavpilot.formation.shapes import (FormationError, check_offsets, ned_to_frame, offsets_to_ned,
                                       shape_offsets)


def test_wedge_is_symmetric_and_behind():
    off = shape_offsets("wedge", 4, 8.0)
    # rank 1 right, rank 1 left, rank 2 right, rank 2 left
    np.testing.assert_allclose(off, [[-8, 8, 0], [-8, -8, 0], [-16, 16, 0], [-16, -16, 0]])
    np.testing.assert_allclose(off[0::2, 1], -off[1::2, 1])  # mirror pairs
    assert np.all(off[:, 0] < 0)


def test_column_is_behind_the_leader_in_heading_frame():
    off = shape_offsets("column", 3, 5.0)
    np.testing.assert_allclose(off, [[-5, 0, 0], [-10, 0, 0], [-15, 0, 0]])
    # leader heading east: behind is west
    ned = offsets_to_ned(off, "heading", math.pi / 2)
    np.testing.assert_allclose(ned, [[0, -5, 0], [0, -10, 0], [0, -15, 0]], atol=1e-12)


def test_line_abreast_alternates_sides():
    np.testing.assert_allclose(shape_offsets("line", 3, 4.0), [[0, 4, 0], [0, -4, 0], [0, 8, 0]])


@pytest.mark.parametrize("yaw_deg, expect", [
    (0, [-8, 8, 0]),        # north: behind = south, right = east
    (90, [-8, -8, 0]),      # east: behind = west, right = south
    (180, [8, -8, 0]),      # south: behind = north, right = west
    (-90, [8, 8, 0]),       # west: behind = east, right = north
])
def test_rotation_with_leader_heading(yaw_deg, expect):
    ned = offsets_to_ned(np.array([[-8.0, 8.0, 0.0]]), "heading", math.radians(yaw_deg))
    np.testing.assert_allclose(ned[0], expect, atol=1e-12)


def test_ned_frame_ignores_heading_and_round_trips():
    off = shape_offsets("wedge", 2, 3.0)
    np.testing.assert_allclose(offsets_to_ned(off, "ned", 1.3), off)
    back = ned_to_frame(offsets_to_ned(off, "heading", 0.7), "heading", 0.7)
    np.testing.assert_allclose(back, off, atol=1e-12)


@pytest.mark.parametrize("args, match", [
    (("vee", 3, 5.0), "unknown formation shape"),
    (("wedge", 0, 5.0), "positive integer"),
    (("wedge", 3, -1.0), "positive number"),
    (("wedge", 3, math.nan), "positive number"),
])
def test_bad_shape_arguments(args, match):
    with pytest.raises(FormationError, match=match):
        shape_offsets(*args)


def test_custom_offsets_checked():
    np.testing.assert_allclose(check_offsets([[1, 2], [3, 4]]), [[1, 2, 0], [3, 4, 0]])
    with pytest.raises(FormationError, match="NaN"):
        check_offsets([[1, math.nan, 0]])
    with pytest.raises(FormationError, match="2 offsets given for 3"):
        check_offsets([[1, 2, 0], [3, 4, 0]], 3)
