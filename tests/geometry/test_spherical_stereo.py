import math

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.erp import lat_range, polar_angle, polar_angle_rows, ray_grid, ray_to_lonlat, ray_to_pixel
from omnivo.geometry.spherical_stereo import (
    ddepth_ddisparity,
    ddepth_ddisparity_px,
    depth_to_disparity,
    depth_to_disparity_px,
    depth_to_points,
    disparity_px_to_depth,
    disparity_to_depth,
    disparity_to_points,
    point_disparity,
    top_to_bottom_grid,
    top_to_bottom_grid_normalized,
)

from .synthetic import FEW_EXAMPLES, render_box_room

FOVS = [None, [-180.0, 180.0, -70.0, 80.0], [-90.0, 120.0, -90.0, 90.0]]


def _project_pair(points, baseline, h, w, fov):
    """Bottom and top index coordinates of points (N, 3) by direct ray geometry (top at (0, −B, 0))."""
    ub, vb = ray_to_pixel(points, w, h, fov)
    ut, vt = ray_to_pixel(points - np.array([0.0, -baseline, 0.0]), w, h, fov)
    return ub, vb, ut, vt


def _in_view(u, v, h, w):
    return (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)


class TestStereoProjectionConvention:
    """The issue's required test: synthetic points seen by the two cameras of an ideal rig."""

    @FEW_EXAMPLES
    @given(baseline=st.floats(0.02, 2.0), seed=st.integers(0, 2 ** 16), fov_index=st.integers(0, len(FOVS) - 1))
    def test_row_difference_is_the_formula_disparity_and_columns_agree(self, baseline, seed, fov_index):
        h, w, fov = 256, 512, FOVS[fov_index]
        points = np.random.default_rng(seed).normal(size=(300, 3)) * 4.0
        points = points[np.linalg.norm(points, axis=1) > 0.2]
        ub, vb, ut, vt = _project_pair(points, baseline, h, w, fov)
        _, lat_b = ray_to_lonlat(points)
        keep = _in_view(ub, vb, h, w) & _in_view(ut, vt, h, w) & (np.cos(lat_b) > 1e-3)
        assert keep.sum() > 50
        np.testing.assert_allclose(ut[keep], ub[keep], atol=1e-9)   # epipolar lines are columns
        r = np.linalg.norm(points, axis=1)
        d_px = depth_to_disparity(r, polar_angle(lat_b), baseline) * h / lat_range(fov)
        np.testing.assert_allclose((vt - vb)[keep], d_px[keep], atol=1e-6)
        assert (d_px[keep] >= 0).all()

    @pytest.mark.parametrize("fov", FOVS)
    def test_map_functions_at_pixel_centres(self, fov):
        h, w, baseline = 64, 128, 0.4
        depth = np.random.default_rng(1).uniform(0.5, 20.0, (h, w))
        points = depth_to_points(depth, fov).reshape(-1, 3)
        _, vb, _, vt = _project_pair(points, baseline, h, w, fov)
        disparity = depth_to_disparity_px(depth, baseline, fov)
        assert disparity.dtype == np.float32
        np.testing.assert_allclose(disparity.ravel(), vt - vb, rtol=1e-6, atol=1e-6)   # float32 output


class TestDisparityToDepth:
    @FEW_EXAMPLES
    @given(r=st.floats(0.05, 500.0), theta=st.floats(0.01, math.pi - 0.01), baseline=st.floats(0.01, 3.0))
    def test_round_trip(self, r, theta, baseline):
        d = depth_to_disparity(r, theta, baseline)
        assert abs(disparity_to_depth(d, theta, baseline) - r) < 1e-9 * r

    def test_formula(self):
        theta, d, b = 1.1, 0.05, 0.3
        assert disparity_to_depth(d, theta, b) == pytest.approx(b * (math.sin(theta) / math.tan(d) - math.cos(theta)))

    def test_non_positive_disparity_is_infinite(self):
        np.testing.assert_array_equal(disparity_to_depth(np.array([0.0, -0.1]), 1.0, 0.3), [np.inf, np.inf])

    def test_torch_matches_numpy(self):
        import torch
        d, th = np.array([0.01, 0.2, 0.0]), np.array([0.5, 2.0, 1.0])
        out = disparity_to_depth(torch.as_tensor(d), torch.as_tensor(th), 0.3)
        np.testing.assert_allclose(out.numpy(), disparity_to_depth(d, th, 0.3))


class TestDepthToDisparity:
    def test_formula(self):
        r, theta, b = 3.0, 0.7, 0.25
        assert depth_to_disparity(r, theta, b) == pytest.approx(math.atan2(math.sin(theta), r / b + math.cos(theta)))

    def test_far_points_have_vanishing_disparity(self):
        assert depth_to_disparity(1e9, 1.0, 0.3) < 1e-9


class TestPointDisparity:
    def test_the_angle_between_the_two_cameras_rays(self):
        """Direct ray geometry: the angle at the point between the rays to the bottom and top centres."""
        rng = np.random.default_rng(3)
        X = rng.standard_normal((200, 3)) * rng.uniform(0.3, 30, (200, 1))
        B = 0.2
        to_bottom, to_top = X, X - np.array([0.0, -B, 0.0])
        cos = (to_bottom * to_top).sum(1) / np.linalg.norm(to_bottom, axis=1) / np.linalg.norm(to_top, axis=1)
        d, _ = point_disparity(X, B)
        np.testing.assert_allclose(d, np.arccos(np.clip(cos, -1, 1)), atol=1e-7)

    def test_agrees_with_depth_to_disparity(self):
        rng = np.random.default_rng(4)
        X = rng.standard_normal((100, 3)) * 5
        r = np.linalg.norm(X, axis=1)
        theta = math.pi / 2 - ray_to_lonlat(X / r[:, None])[1]
        np.testing.assert_allclose(point_disparity(X, 0.3)[0], depth_to_disparity(r, theta, 0.3), atol=1e-12)

    def test_gradient_matches_finite_differences(self):
        X = np.random.default_rng(5).standard_normal((50, 3)) * 4
        d, g = point_disparity(X, 0.2)
        eps = 1e-6
        num = np.stack([(point_disparity(X + eps * np.eye(3)[k], 0.2)[0] - point_disparity(X - eps * np.eye(3)[k], 0.2)[0])
                        / (2 * eps) for k in range(3)], 1)
        np.testing.assert_allclose(g, num, atol=1e-7)

    def test_batched_shapes(self):
        d, g = point_disparity(np.ones((2, 4, 3)), 0.1)
        assert d.shape == (2, 4) and g.shape == (2, 4, 3)


class TestDdepthDdisparity:
    @FEW_EXAMPLES
    @given(d=st.floats(0.005, 1.0), theta=st.floats(0.05, math.pi - 0.05), baseline=st.floats(0.05, 2.0))
    def test_against_finite_differences(self, d, theta, baseline):
        step = 1e-6 * d
        fd = (disparity_to_depth(d + step, theta, baseline) - disparity_to_depth(d - step, theta, baseline)) / (2 * step)
        assert ddepth_ddisparity(d, theta, baseline) == pytest.approx(fd, rel=1e-5)

    def test_px_version(self):
        h, baseline, fov = 32, 0.3, [-180.0, 180.0, -60.0, 90.0]
        disp = np.random.default_rng(2).uniform(0.5, 5.0, (h, 8))
        scale = lat_range(fov) / h
        theta = polar_angle_rows(h, fov)[:, None]
        step = 1e-5
        fd = (disparity_to_depth((disp + step) * scale, theta, baseline)
              - disparity_to_depth((disp - step) * scale, theta, baseline)) / (2 * step)
        np.testing.assert_allclose(ddepth_ddisparity_px(disp, baseline, fov), fd, rtol=1e-6)
        assert np.isneginf(ddepth_ddisparity_px(np.zeros((2, 2)), baseline)).all()


class TestDisparityPxToDepth:
    def test_round_trip_with_depth_to_disparity_px(self):
        depth = np.random.default_rng(3).uniform(0.3, 30.0, (40, 80))
        back = disparity_px_to_depth(depth_to_disparity_px(depth, 0.2), 0.2)
        assert back.dtype == np.float32
        np.testing.assert_allclose(back, depth, rtol=2e-5)       # float32 disparity in between

    def test_invalid_is_zero(self):
        disp = np.full((16, 6), 0.5)
        disp[8] = [0.0, -1.0, np.nan, np.inf, 1e-9, 0.5]
        depth = disparity_px_to_depth(disp, 0.3)
        np.testing.assert_array_equal(depth[8, :5], 0.0)
        assert (np.delete(depth, 8, axis=0) > 0).all() and depth[8, 5] > 0

    def test_depth_beyond_the_geometry_is_invalid(self):
        # near the nadir (bottom rows) a large disparity has no intersection in front of the camera
        h = 16
        disp = np.zeros((h, 4))
        disp[-1] = 5.0
        assert (disparity_px_to_depth(disp, 0.3)[-1] == 0).all()

    def test_invalid_depth_gives_zero_disparity(self):
        np.testing.assert_array_equal(depth_to_disparity_px(np.array([[0.0, -2.0], [np.nan, np.inf]]), 0.3), 0)


class TestDepthToPoints:
    def test_points_are_depth_times_rays(self):
        depth = np.random.default_rng(4).uniform(0.5, 9.0, (6, 12))
        depth[0, 0] = 0.0
        points = depth_to_points(depth, FOVS[2])
        expected = ray_grid(6, 12, FOVS[2]) * depth[..., None]
        np.testing.assert_allclose(points, expected, atol=1e-15)
        np.testing.assert_array_equal(points[0, 0], 0.0)


class TestDisparityToPoints:
    def test_equals_depth_times_ray(self):
        depth = np.random.default_rng(5).uniform(0.5, 9.0, (16, 32))
        disp = depth_to_disparity_px(depth, 0.25)
        points = disparity_to_points(disp, 0.25)
        expected_depth = disparity_px_to_depth(disp, 0.25)
        np.testing.assert_allclose(points, ray_grid(16, 32) * expected_depth[..., None], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(points, axis=-1), depth, rtol=2e-5)


class TestTopToBottomGrid:
    def test_grid_values(self):
        disp = np.full((3, 4), 1.5, np.float32)
        mx, my = top_to_bottom_grid(disp)
        np.testing.assert_array_equal(mx, np.tile(np.arange(4), (3, 1)))
        np.testing.assert_array_equal(my, np.broadcast_to(np.arange(3)[:, None] + 1.5, (3, 4)))
        assert mx.dtype == my.dtype == np.float32

    def test_warps_the_rendered_top_image_onto_the_bottom(self):
        h, w, baseline = 128, 256, 0.3
        centre = np.array([0.2, 0.3, -0.1])
        bottom = render_box_room(h, w, centre)
        top = render_box_room(h, w, centre + [0.0, -baseline, 0.0])
        disparity = depth_to_disparity_px(bottom["depth"], baseline)
        mx, my = top_to_bottom_grid(disparity)
        warped = cv2.remap(top["image"], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        inside = (my <= h - 1)[..., None]
        err = np.median(np.abs(warped - bottom["image"])[np.broadcast_to(inside, warped.shape)])
        err_unwarped = np.median(np.abs(top["image"] - bottom["image"]))
        assert err < 2e-3 and err < 0.1 * err_unwarped


class TestTopToBottomGridNormalized:
    def test_matches_the_pixel_grid(self):
        disp = np.random.default_rng(6).uniform(0, 3, (2, 5, 7)).astype(np.float32)
        grid = top_to_bottom_grid_normalized(disp)
        assert grid.shape == (2, 5, 7, 2)
        mx, my = top_to_bottom_grid(disp[1])
        np.testing.assert_allclose((grid[1, ..., 0] + 1) / 2 * 7 - 0.5, mx, atol=1e-5)
        np.testing.assert_allclose((grid[1, ..., 1] + 1) / 2 * 5 - 0.5, my, atol=1e-5)

    def test_grid_sample_equals_cv2_remap(self):
        import torch
        rng = np.random.default_rng(7)
        top = rng.random((12, 20)).astype(np.float32)
        disp = rng.uniform(0, 2, (12, 20)).astype(np.float32)
        grid = top_to_bottom_grid_normalized(torch.as_tensor(disp)[None])
        out = torch.nn.functional.grid_sample(torch.as_tensor(top)[None, None], grid, align_corners=False)
        ref = cv2.remap(top, *top_to_bottom_grid(disp), cv2.INTER_LINEAR)
        inside = top_to_bottom_grid(disp)[1] <= 11
        np.testing.assert_allclose(out[0, 0].numpy()[inside], ref[inside], atol=1e-5)
