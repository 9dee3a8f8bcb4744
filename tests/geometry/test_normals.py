import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.erp import lonlat_grid, pixel_to_lonlat, ray_grid
from omnivo.geometry.normals import (
    cam_to_heading_aligned,
    cam_to_heading_aligned_map,
    heading_aligned_to_cam,
    heading_aligned_to_cam_map,
    heading_rotation,
    normals_from_depth,
)
from omnivo.geometry.spherical_stereo import depth_to_disparity_px

from .synthetic import FEW_EXAMPLES, render_box_room

H, W = 64, 128
MAX_MEDIAN_ERR_DEG = 0.5


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _plane_depth(normal, offset, h, w, centre=(0.0, 0.0, 0.0), fov_deg=None):
    """Radial depth (H, W) of the plane normal·X = offset seen from an ERP camera at centre (0 = missed)."""
    rays = ray_grid(h, w, fov_deg)
    n = np.asarray(normal, dtype=np.float64)
    dist = offset - n @ np.asarray(centre, dtype=np.float64)
    with np.errstate(divide="ignore"):
        t = dist / (rays @ n)
    return np.where(np.isfinite(t) & (t > 0), t, 0.0)


class TestHeadingRotation:
    def test_matches_the_conventions_matrix(self):
        a = 0.7
        expected = [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]
        np.testing.assert_allclose(heading_rotation(a), expected, atol=1e-15)

    def test_forward_goes_to_the_pixel_heading(self):
        lon = np.linspace(-3, 3, 7)
        np.testing.assert_allclose(heading_rotation(lon) @ [0, 0, 1],
                                   np.stack([np.sin(lon), 0 * lon, np.cos(lon)], -1), atol=1e-15)

    def test_torch_matches_numpy(self):
        import torch
        lon = np.array([0.1, -2.0])
        np.testing.assert_allclose(heading_rotation(torch.as_tensor(lon)).numpy(), heading_rotation(lon), atol=1e-15)


class TestCamToHeadingAligned:
    @FEW_EXAMPLES
    @given(lon=st.floats(-math.pi, math.pi))
    def test_wall_seen_head_on(self, lon):
        heading = np.array([math.sin(lon), 0.0, math.cos(lon)])
        np.testing.assert_allclose(cam_to_heading_aligned(-heading, lon), [0, 0, -1], atol=1e-12)

    def test_equals_transposed_rotation(self):
        rng = np.random.default_rng(0)
        n, lon = rng.normal(size=(20, 3)), rng.uniform(-3, 3, 20)
        expected = np.einsum("nji,nj->ni", heading_rotation(lon), n)
        np.testing.assert_allclose(cam_to_heading_aligned(n, lon), expected, atol=1e-14)

    def test_torch_matches_numpy(self):
        import torch
        n, lon = np.random.default_rng(1).normal(size=(5, 3)), np.linspace(-1, 1, 5)
        out = cam_to_heading_aligned(torch.as_tensor(n), torch.as_tensor(lon))
        np.testing.assert_allclose(out.numpy(), cam_to_heading_aligned(n, lon), atol=1e-15)


class TestHeadingAlignedToCam:
    @FEW_EXAMPLES
    @given(lon=st.floats(-4, 4), seed=st.integers(0, 1000))
    def test_round_trip(self, lon, seed):
        n = np.random.default_rng(seed).normal(size=3)
        np.testing.assert_allclose(heading_aligned_to_cam(cam_to_heading_aligned(n, lon), lon), n, atol=1e-12)


class TestHeadingAlignedMaps:
    def test_maps_use_the_pixel_longitudes(self):
        fov = [-120.0, 60.0, -90.0, 90.0]
        n = np.random.default_rng(2).normal(size=(4, 6, 3)).astype(np.float32)
        lon, _ = lonlat_grid(4, 6, fov)
        ha = cam_to_heading_aligned_map(n, fov)
        assert ha.dtype == np.float32
        np.testing.assert_allclose(ha, cam_to_heading_aligned(n, lon), atol=1e-6)
        np.testing.assert_allclose(heading_aligned_to_cam_map(ha, fov), n, atol=1e-6)


class TestNormalsFromDepth:
    def test_box_room_matches_the_true_normals(self):
        room = render_box_room(H, W, [0.2, 0.3, -0.1])
        n, valid = normals_from_depth(room["depth"])
        assert n.dtype == np.float32 and valid.mean() > 0.85
        assert np.median(_angle_deg(n[valid], room["normals"][valid])) < MAX_MEDIAN_ERR_DEG

    def test_tilted_plane_partial_fov(self):
        fov = [-90.0, 90.0, -30.0, 90.0]
        normal = np.array([0.3, 1.0, 0.4]) / np.linalg.norm([0.3, 1.0, 0.4])
        depth = _plane_depth(normal, 1.5, H, W, fov_deg=fov)
        n, valid = normals_from_depth(depth, fov)
        assert valid.mean() > 0.5
        assert not valid[:, 0].any() and not valid[:, -1].any()   # no wrap for a partial fov
        assert np.median(_angle_deg(n[valid], -normal)) < MAX_MEDIAN_ERR_DEG

    def test_oriented_towards_the_camera(self):
        n, valid = normals_from_depth(render_box_room(H, W, [0.0, 0.0, 0.0])["depth"])
        assert (np.sum(n * ray_grid(H, W), axis=-1)[valid] < 0).all()
        np.testing.assert_array_equal(n[~valid], 0.0)

    def test_invalid_depth_and_jumps(self):
        depth = np.full((16, 32), 3.0)
        depth[5, 7] = 0.0
        depth[10:, 20:] = 6.0
        _, valid = normals_from_depth(depth)
        assert not valid[5, 7] and not valid[4, 7] and not valid[5, 8]
        assert not valid[10, 25] and not valid[9, 25] and not valid[12, 20]
        assert valid[12, 25] and valid[2, 2]
        assert not valid[0].any() and not valid[-1].any()

    def test_wall_seen_head_on_has_minus_z_heading_aligned_normal(self):
        u0 = 37
        lon0, _ = pixel_to_lonlat(u0, 0, W, H)
        heading = np.array([math.sin(lon0), 0.0, math.cos(lon0)])
        n, valid = normals_from_depth(_plane_depth(heading, 2.0, H, W))
        ha = cam_to_heading_aligned_map(n)
        rows = valid[:, u0]
        assert rows.sum() > H // 2
        np.testing.assert_allclose(ha[rows, u0], np.broadcast_to([0, 0, -1], (rows.sum(), 3)), atol=1e-4)

    def test_heading_rotation_of_the_scene_leaves_heading_aligned_normals_unchanged(self):
        depth = render_box_room(H, W, [0.2, 0.3, -0.1])["depth"]
        k = 11                       # rotate the scene about y by 11 columns = roll the ERP
        n1, v1 = normals_from_depth(depth)
        n2, v2 = normals_from_depth(np.roll(depth, k, axis=1))
        np.testing.assert_array_equal(v2, np.roll(v1, k, axis=1))
        both = v2
        ha1 = np.roll(cam_to_heading_aligned_map(n1), k, axis=1)
        ha2 = cam_to_heading_aligned_map(n2)
        np.testing.assert_allclose(ha2[both], ha1[both], atol=1e-5)
        # camera-frame normals rotate with the scene: n2 = R_y(α) · n1, not n1
        rolled = np.roll(n1, k, axis=1)[both]
        alpha = k * 2 * math.pi / W
        np.testing.assert_allclose(n2[both], rolled @ heading_rotation(alpha).T, atol=1e-5)
        assert _angle_deg(n2[both], rolled).max() > 0.9 * math.degrees(alpha)   # walls turn by α

    def test_top_and_bottom_share_heading_aligned_normals(self):
        baseline = 0.3
        normal = np.array([0.5, 0.8, -0.3]) / np.linalg.norm([0.5, 0.8, -0.3])
        depth_b = _plane_depth(normal, 1.2, H, W)
        depth_t = _plane_depth(normal, 1.2, H, W, centre=[0.0, -baseline, 0.0])
        ha_b = cam_to_heading_aligned_map(normals_from_depth(depth_b)[0])
        n_t, valid_t = normals_from_depth(depth_t)
        ha_t = cam_to_heading_aligned_map(n_t)
        valid_b = normals_from_depth(depth_b)[1]
        # bottom pixel (u, v) sees what the top image shows at (u, v + d)
        disparity = depth_to_disparity_px(depth_b, baseline)
        v, u = np.mgrid[0:H, 0:W]
        vt = np.rint(v + disparity).astype(int)
        ok = valid_b & (vt < H)
        ok[ok] &= valid_t[vt[ok], u[ok]]
        assert ok.sum() > 500
        assert np.median(_angle_deg(ha_b[ok], ha_t[vt[ok], u[ok]])) < MAX_MEDIAN_ERR_DEG
        # whereas the heading-aligned normals are not one constant vector
        assert _angle_deg(ha_b[ok], ha_b[ok][0]).max() > 45
