"""The tests' one box-room ray caster (tests/box_caster.py) on rays whose answer is known."""

import numpy as np

from box_caster import cast_box


def test_axis_rays_and_a_diagonal_from_inside():
    lo, hi = np.array([-3.0, -1.0, -4.0]), np.array([2.0, 1.5, 3.0])
    origin = np.array([0.5, 0.5, -1.0])
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0],
                     [0.6, 0.0, 0.8]])
    t, axis, normal = cast_box(origin, dirs, lo, hi)
    np.testing.assert_allclose(t, [1.5, 3.5, 1.0, 1.5, 4.0, 3.0, 2.5])
    assert axis.tolist() == [0, 0, 1, 1, 2, 2, 0]
    np.testing.assert_array_equal(normal[[0, 3, 6]], [[-1, 0, 0], [0, 1, 0], [-1, 0, 0]])
    # broadcast origins (*, 3) with directions (*, 3)
    t2, _, _ = cast_box(np.broadcast_to(origin, (2, 7, 3)), np.broadcast_to(dirs, (2, 7, 3)), lo, hi)
    assert t2.shape == (2, 7) and np.array_equal(t2[1], t)
