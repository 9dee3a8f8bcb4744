import cv2
import numpy as np
import pytest

from omnivo.geometry.erp import pixel_to_ray, ray_grid, ray_to_pixel
from omnivo.geometry.resample import ErpSampler, RemapMaps, index_grid, pad_erp, remap

from .synthetic import psnr, texture


def _extended_texture(height, width, pad, fov_deg=None):
    """The sphere texture on the index grid extended by pad pixels (rays past the poles wrap)."""
    v, u = np.mgrid[-pad:height + pad, -pad:width + pad].astype(np.float64)
    return texture(pixel_to_ray(u, v, width, height, fov_deg))


class TestPadErp:
    @pytest.mark.parametrize("width", [32, 33])
    def test_full_sphere_border_is_the_sphere_beyond_the_seam_and_poles(self, width):
        img = texture(ray_grid(16, width))
        padded = pad_erp(img, 3)
        assert padded.shape == (22, width + 6, 3)
        truth = _extended_texture(16, width, 3)
        # even widths are exact; an odd width averages the two columns half a turn away
        tol = 1e-12 if width % 2 == 0 else 0.02
        np.testing.assert_allclose(padded, truth, atol=tol)

    def test_odd_width_pole_rows_are_half_a_column_off(self):
        img = texture(ray_grid(16, 33))
        err_padded = np.abs(pad_erp(img, 3) - _extended_texture(16, 33, 3))[:3].max()
        err_one_col = np.abs(np.roll(img[:3], -16, axis=1) - img[:3]).max()  # scale of a wrong column
        assert err_padded < 0.5 * err_one_col

    def test_partial_fov_replicates_edges(self):
        fov = [-90.0, 90.0, -45.0, 45.0]
        img = np.arange(5 * 6, dtype=np.float32).reshape(5, 6)
        padded = pad_erp(img, 2, fov)
        np.testing.assert_array_equal(padded[2:7, 2:8], img)
        np.testing.assert_array_equal(padded[0, 2:8], img[0])
        np.testing.assert_array_equal(padded[-1, 2:8], img[-1])
        np.testing.assert_array_equal(padded[:, 0], padded[:, 2])
        np.testing.assert_array_equal(padded[:, -1], padded[:, -3])

    def test_full_longitude_partial_latitude_wraps_columns_and_replicates_rows(self):
        fov = [-180.0, 180.0, -60.0, 60.0]
        img = np.arange(4 * 8, dtype=np.float32).reshape(4, 8)
        padded = pad_erp(img, 2, fov)
        np.testing.assert_array_equal(padded[2:6, :2], img[:, -2:])
        np.testing.assert_array_equal(padded[2:6, -2:], img[:, :2])
        np.testing.assert_array_equal(padded[0, 2:10], img[0])

    def test_integer_dtype_kept(self):
        img = np.arange(8 * 9, dtype=np.uint8).reshape(8, 9)
        assert pad_erp(img, 2).dtype == np.uint8

    def test_pad_larger_than_image_raises(self):
        with pytest.raises(ValueError, match="pad"):
            pad_erp(np.zeros((3, 8)), 4)


class TestRemap:
    def test_keeps_singleton_channel(self):
        img = np.random.default_rng(0).random((6, 7, 1)).astype(np.float32)
        m = np.full((3, 4), 2.0, np.float32)
        out = remap(img, m, m)
        assert out.shape == (3, 4, 1)
        np.testing.assert_allclose(out[..., 0], img[2, 2, 0])

    def test_same_array_for_both_maps(self):
        img = np.random.default_rng(0).random((6, 7)).astype(np.float32)
        m = np.full((3, 4), 2.0, np.float32)
        np.testing.assert_array_equal(remap(img, m, m, cv2.INTER_NEAREST), img[2, 2])

    def test_many_channels(self):
        img = np.random.default_rng(0).random((6, 7, 9)).astype(np.float32)
        mx, my = np.full((2, 2), 3.0, np.float32), np.full((2, 2), 1.0, np.float32)
        np.testing.assert_allclose(remap(img, mx, my)[0, 0], img[1, 3])

    def test_unsupported_dtype_raises(self):
        with pytest.raises(ValueError, match="dtype"):
            remap(np.zeros((4, 4), bool), np.zeros((2, 2), np.float32), np.zeros((2, 2), np.float32))


class TestRemapMaps:
    def test_fixed_point_matches_float_maps_to_a_32nd_of_a_pixel(self):
        rng = np.random.default_rng(4)
        img = rng.random((40, 50)).astype(np.float32)
        mx, my = rng.uniform(0, 49, (30, 20)), rng.uniform(0, 39, (30, 20))
        fast, exact = RemapMaps(mx, my), RemapMaps(mx, my, fixed_point=False)
        assert exact.fixed is None
        ref = exact(img)
        np.testing.assert_allclose(ref, remap(img, mx.astype(np.float32), my.astype(np.float32)))
        gradient = np.abs(np.diff(img, axis=0)).max() + np.abs(np.diff(img, axis=1)).max()
        err = np.abs(fast(img) - ref).max()
        assert 0 < err <= gradient / 32

    def test_nearest_rounds_like_the_float_maps(self):
        img = np.arange(100, dtype=np.float32).reshape(10, 10)
        maps = RemapMaps(np.array([[2.6, 3.4]]), np.array([[4.7, 1.2]]))
        np.testing.assert_array_equal(maps(img, cv2.INTER_NEAREST), [[img[5, 3], img[1, 3]]])


class TestErpSampler:
    def test_samples_rotated_sphere(self):
        h, w = 64, 128
        R = cv2.Rodrigues(np.array([0.3, -1.1, 0.5]))[0]
        rays = ray_grid(h, w) @ R.T
        u, v = ray_to_pixel(rays, w, h)
        sampler = ErpSampler(h, w, u, v)
        out = sampler(texture(ray_grid(h, w)).astype(np.float32))
        assert out.shape == (h, w, 3) and sampler.valid.all()
        assert psnr(out, texture(rays)) > 40.0

    def test_wraps_out_of_range_columns(self):
        img = np.random.default_rng(0).random((8, 16)).astype(np.float32)
        sampler = ErpSampler(8, 16, np.array([3.0, 3.0 + 16, 3.0 - 32]), np.array([2.0, 2.0, 2.0]))
        np.testing.assert_allclose(sampler(img), img[2, 3])

    def test_outside_partial_fov_is_invalid_and_zero(self):
        fov = [-90.0, 90.0, -90.0, 90.0]
        img = np.ones((8, 8), np.float32)
        sampler = ErpSampler(8, 8, np.array([-0.5, 3.0, 7.5, 7.6, -2.0]), np.zeros(5), fov)
        np.testing.assert_array_equal(sampler.valid, [True, True, True, False, False])
        np.testing.assert_array_equal(sampler(img), [1, 1, 1, 0, 0])

    def test_shape_checks(self):
        sampler = ErpSampler(8, 16, np.zeros((2, 3, 4)), np.zeros((2, 3, 4)))
        assert sampler(np.zeros((8, 16, 2), np.float32)).shape == (2, 3, 4, 2)
        assert sampler.maps.map_x.shape == (6, 4)
        with pytest.raises(ValueError, match="does not match"):
            sampler(np.zeros((8, 15), np.float32))

    @pytest.mark.parametrize("interpolation", [cv2.INTER_LINEAR, cv2.INTER_CUBIC, cv2.INTER_LANCZOS4])
    def test_seam_sampling_equals_interior_sampling_of_the_rolled_image(self, interpolation):
        h, w = 16, 32
        img = np.random.default_rng(1).random((h, w)).astype(np.float32)
        u = np.array([-0.4, 0.2, 1.7, w - 1.2, w - 0.6])
        v = np.array([5.0, 7.3, 2.0, 9.9, 12.5])
        at_seam = ErpSampler(h, w, u, v)(img, interpolation)
        inside = ErpSampler(h, w, u + w // 2, v)(np.roll(img, w // 2, axis=1), interpolation)
        np.testing.assert_allclose(at_seam, inside, atol=1e-6)


class TestIndexGrid:
    def test_identity_maps_of_remap(self):
        """x, y are the pixel's column and row: remapping through them returns the image itself."""
        x, y = index_grid(3, 5)
        assert x.shape == y.shape == (3, 5) and x.dtype == y.dtype == np.float32
        assert (x[2] == np.arange(5)).all() and (y[:, 4] == np.arange(3)).all()
        img = np.arange(15, dtype=np.float32).reshape(3, 5)
        np.testing.assert_array_equal(cv2.remap(img, x, y, cv2.INTER_LINEAR), img)

    def test_cached_and_read_only(self):
        x, y = index_grid(4, 6)
        assert index_grid(4, 6)[0] is x
        assert not x.flags.writeable and not y.flags.writeable
