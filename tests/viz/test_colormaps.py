"""Colour maps: invalid → black, strictly monotonic lightness, ranges, log scale."""

import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.viz import colormaps as cm

BLACK = (0, 0, 0)
MIN_VALID_LIGHTNESS = 12.0
"""Every valid colour is at least this light (CIE L*), so it cannot be mistaken for invalid black."""


def lightness(rgb: np.ndarray) -> np.ndarray:
    """CIE L* (0–100) of sRGB uint8 colours (*, 3)."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    y = linear @ np.array([0.2126, 0.7152, 0.0722])
    return np.where(y > 216 / 24389, 116 * np.cbrt(y) - 16, y * 24389 / 27)


class TestColormapLut:
    @pytest.mark.parametrize("name", list(cm.COLORMAPS))
    def test_strictly_lighter_and_never_black(self, name):
        lut = cm.colormap_lut(name)
        ell = lightness(lut)
        assert np.all(np.diff(ell) > 0)
        assert ell[0] > MIN_VALID_LIGHTNESS

    def test_unknown_name(self):
        with pytest.raises(InputError, match="jet"):
            cm.colormap_lut("jet")


class TestColorize:
    def test_invalid_is_black(self):
        values = np.array([[1.0, np.nan, np.inf], [2.0, 3.0, -np.inf]])
        valid = np.array([[True, True, True], [False, True, True]])
        out = cm.colorize(values, valid=valid)
        assert out.shape == (2, 3, 3) and out.dtype == np.uint8
        invalid = np.array([[False, True, True], [True, False, True]])
        assert np.all(out[invalid] == BLACK)
        assert np.all(lightness(out[~invalid]) > MIN_VALID_LIGHTNESS)

    def test_all_invalid(self):
        out = cm.colorize(np.full((4, 5), np.nan))
        assert np.all(out == 0)

    def test_range_ends_and_clipping(self):
        lut = cm.colormap_lut("plasma")
        out = cm.colorize(np.array([-5.0, 0.0, 10.0, 99.0]), vmin=0.0, vmax=10.0)
        np.testing.assert_array_equal(out, lut[[0, 0, -1, -1]])

    def test_robust_range_ignores_outliers(self):
        values = np.concatenate([np.linspace(0.0, 1.0, 1000), [1e6]])
        out = cm.colorize(values)
        lut = cm.colormap_lut("plasma")
        # the 1e6 outlier does not squash the ramp into the darkest colour
        assert len(np.unique(out[:-1], axis=0)) > len(lut) // 2
        np.testing.assert_array_equal(out[-1], lut[-1])

    def test_constant_image_is_mid_colour(self):
        out = cm.colorize(np.full((3, 3), 7.0))
        lut = cm.colormap_lut("plasma")
        assert np.all(out == lut[round(0.5 * (len(lut) - 1))])

    def test_log_scale_geometric_midpoint(self):
        lut = cm.colormap_lut("inferno")
        out = cm.colorize(np.array([0.1, 1.0, 10.0]), vmin=0.1, vmax=10.0, cmap="inferno", log_scale=True)
        np.testing.assert_array_equal(out[[0, 2]], lut[[0, -1]])
        (middle,) = np.flatnonzero(np.all(lut == out[1], axis=1))
        assert abs(middle - 0.5 * (len(lut) - 1)) <= 0.5  # 1 is halfway between 0.1 and 10 in log


class TestNamedMaps:
    ramp = np.linspace(0.5, 20.0, 200)[None, :]

    def test_disparity_lighter_when_larger(self):
        ell = lightness(cm.colorize_disparity(self.ramp)[0])
        assert np.all(np.diff(ell) >= 0) and ell[-1] - ell[0] > 50

    def test_disparity_zero_is_darkest(self):
        out = cm.colorize_disparity(np.array([0.0, 4.0, 8.0]), vmax=8.0)
        np.testing.assert_array_equal(out[0], cm.colormap_lut("plasma")[0])

    def test_depth_lighter_when_closer_zero_invalid(self):
        depth = np.concatenate([[0.0], self.ramp[0]])
        out = cm.colorize_depth(depth)
        assert np.all(out[0] == BLACK)
        ell = lightness(out[1:])
        assert np.all(np.diff(ell) <= 0) and ell[0] - ell[-1] > 50

    def test_depth_fixed_range(self):
        lut = cm.colormap_lut("plasma")
        out = cm.colorize_depth(np.array([0.5, 1.0, 10.0, 50.0]), min_depth_m=1.0, max_depth_m=10.0)
        np.testing.assert_array_equal(out, lut[[-1, -1, 0, 0]])

    def test_uncertainty_lighter_when_larger_inf_invalid(self):
        unc = np.concatenate([[np.inf], np.geomspace(0.05, 5.0, 100)])
        out = cm.colorize_uncertainty(unc)
        assert np.all(out[0] == BLACK)
        ell = lightness(out[1:])
        assert np.all(np.diff(ell) >= 0) and ell[-1] - ell[0] > 50
