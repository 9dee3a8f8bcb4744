"""omnivo.geometry.bilinear: the one bilinear sampler (taps, the three rounding forms, edge policy, seam)."""

import numpy as np
import pytest

from omnivo.geometry.bilinear import bilinear_taps
from omnivo.geometry.erp import pixel_to_lonlat

H, W = 8, 16


def linear_map(h=H, w=W, dtype=np.float64):
    """value(u, v) = 2u + 3v + 1, and a second channel v (H, W, 2)."""
    v, u = np.mgrid[0:h, 0:w].astype(dtype)
    return np.stack([2 * u + 3 * v + 1, v], -1)


class TestKnownValues:
    def test_taps_weights_and_values_of_one_position(self):
        taps = bilinear_taps(np.array([2.25]), np.array([5.5]), H, W)
        assert (taps.rows[0][0], taps.rows[1][0], taps.cols[0][0], taps.cols[1][0]) == (5, 6, 2, 3)
        np.testing.assert_array_equal(taps.weights()[:, 0], [0.5 * 0.75, 0.5 * 0.25, 0.5 * 0.75, 0.5 * 0.25])
        maps = linear_map()
        assert taps.interpolate(maps)[0].tolist() == [2 * 2.25 + 3 * 5.5 + 1, 5.5]
        assert taps.interpolate(maps, form="weights")[0].tolist() == [2 * 2.25 + 3 * 5.5 + 1, 5.5]
        assert taps.combine(taps.corners(maps))[0].tolist() == [2 * 2.25 + 3 * 5.5 + 1, 5.5]

    def test_linear_maps_are_reproduced_by_every_form(self):
        rng = np.random.default_rng(0)
        u, v = rng.uniform(0, W - 1, 200), rng.uniform(0, H - 1, 200)
        maps = linear_map(dtype=np.float32)
        taps = bilinear_taps(u, v, H, W)
        expected = 2 * u + 3 * v + 1
        for values in (taps.interpolate(maps), taps.interpolate(maps, form="weights"),
                       taps.combine(taps.corners(maps))):
            assert values.dtype == np.float64 and values.shape == (200, 2)
            assert np.abs(values[:, 0] - expected).max() < 1e-12
        np.testing.assert_allclose(taps.weights().sum(0), 1.0, rtol=0, atol=1e-15)

    def test_pixel_centres_read_the_pixel(self):
        rng = np.random.default_rng(1)
        img = rng.normal(size=(H, W, 3))
        v, u = np.mgrid[0:H, 0:W]
        taps = bilinear_taps(u.ravel(), v.ravel(), H, W)
        assert np.array_equal(taps.interpolate(img, form="weights"), img.reshape(-1, 3))
        assert np.array_equal(taps.combine(taps.corners(img)), img.reshape(-1, 3))
        # the lerp form reads the last row and column as a + 1 · (b − a): equal up to rounding
        assert np.abs(taps.interpolate(img) - img.reshape(-1, 3)).max() < 1e-15 * np.abs(img).max() * 4
        inner = (u.ravel() < W - 1) & (v.ravel() < H - 1)
        assert np.array_equal(taps.interpolate(img)[inner], img.reshape(-1, 3)[inner])

    def test_a_batch_of_maps_with_one_index_per_position(self):
        maps = np.stack([linear_map() * k for k in (1.0, 10.0, 100.0)])   # (3, H, W, 2)
        taps = bilinear_taps(np.array([1.5, 1.5]), np.array([2.0, 2.0]), H, W)
        values = taps.interpolate(maps, np.array([2, 0]), form="weights")
        assert values[:, 0].tolist() == [100 * (2 * 1.5 + 3 * 2 + 1), 2 * 1.5 + 3 * 2 + 1]


class TestLongitudeSeam:
    def test_between_the_last_and_the_first_column(self):
        img = linear_map()
        taps = bilinear_taps(np.array([W - 0.75, -0.25]), np.array([3.0, 3.0]), H, W, wrap=True)
        assert taps.inside.all()
        assert [c.tolist() for c in taps.cols] == [[W - 1, W - 1], [0, 0]]
        left, right = img[3, W - 1, 0], img[3, 0, 0]
        expected = [0.75 * left + 0.25 * right, 0.25 * left + 0.75 * right]
        np.testing.assert_allclose(taps.interpolate(img)[:, 0], expected)

    def test_plus_and_minus_180_degrees_are_one_direction(self):
        # u = -0.5 (left edge, λ = -180°) and u = W - 0.5 (right edge, λ = +180°) sample the same value
        lon = pixel_to_lonlat(np.array([-0.5, W - 0.5]), np.array([0.0, 0.0]), W, H)[0]
        np.testing.assert_allclose(np.degrees(lon), [-180.0, 180.0])
        img = np.random.default_rng(2).normal(size=(H, W))
        taps = bilinear_taps(np.array([-0.5, W - 0.5, W - 0.5 + 3 * W]), np.full(3, 4.0), H, W, wrap=True)
        values = taps.interpolate(img)
        assert values[0] == values[1] == values[2] == pytest.approx(0.5 * (img[4, 0] + img[4, -1]))

    def test_without_wrap_the_seam_is_outside(self):
        taps = bilinear_taps(np.array([W - 0.5, -0.25, W - 1.0, 0.0]), np.full(4, 2.0), H, W)
        assert taps.inside.tolist() == [False, False, True, True]


class TestEdgePolicy:
    def test_last_row_and_column_are_read_from_the_last_cell(self):
        img = linear_map()
        taps = bilinear_taps(np.array([W - 1.0]), np.array([H - 1.0]), H, W)
        assert (taps.rows[0][0], taps.cols[0][0], taps.fu[0], taps.fv[0]) == (H - 2, W - 2, 1.0, 1.0)
        assert taps.interpolate(img)[0, 0] == img[H - 1, W - 1, 0]

    def test_outside_and_non_finite_positions_are_flagged_and_read_pixel_0_0(self):
        u = np.array([3.0, 3.0, np.nan, 3.0, np.inf])
        v = np.array([-0.01, H - 0.99, 2.0, np.nan, 2.0])
        taps = bilinear_taps(u, v, H, W, wrap=True)
        assert not taps.inside.any()
        assert (taps.rows[0] == 0).all() and (taps.cols[0] == 0).all() and (taps.fu == 0).all() and (taps.fv == 0).all()
        img = linear_map()
        assert (taps.interpolate(img)[:, 0] == img[0, 0, 0]).all()

    def test_clamp_reads_the_border(self):
        img = linear_map()
        taps = bilinear_taps(np.array([-2.0, W + 3.0, 4.5, np.nan]), np.array([1.0, H + 1.0, -1.0, 1.0]), H, W,
                             outside="clamp")
        assert taps.inside.tolist() == [True, True, True, False]
        np.testing.assert_array_equal(taps.interpolate(img, form="weights")[:3, 0],
                                      [img[1, 0, 0], img[H - 1, W - 1, 0], 2 * 4.5 + 1])

    def test_a_one_pixel_map_with_clamp(self):
        taps = bilinear_taps(np.array([0.3]), np.array([-0.2]), 1, 1, outside="clamp")
        assert taps.interpolate(np.array([[7.0]]), form="weights")[0] == 7.0

    def test_unknown_policy_and_form(self):
        with pytest.raises(ValueError, match="outside"):
            bilinear_taps(np.zeros(1), np.zeros(1), H, W, outside="wrap")
        with pytest.raises(ValueError, match="form"):
            bilinear_taps(np.zeros(1), np.zeros(1), H, W).interpolate(linear_map(), form="cubic")
