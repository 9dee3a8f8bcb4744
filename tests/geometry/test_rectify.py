import math

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.erp import pixel_to_ray, polar_angle, ray_grid, ray_to_lonlat, ray_to_pixel
from omnivo.geometry.poses import euler_rig_rotation
from omnivo.geometry.rectify import Rectifier, rectifying_rotations
from omnivo.geometry.spherical_stereo import depth_to_disparity, depth_to_disparity_px, top_to_bottom_grid

from .synthetic import FEW_EXAMPLES, psnr, render_box_room, texture

angles = st.floats(-45.0, 45.0)
H, W = 64, 128


def _rig(rig_angles, rel_angles, baseline):
    """(R_bottom_top, t_bottom_top): baseline direction = rig rotation of the ideal (0, −B, 0)."""
    t = euler_rig_rotation(*rig_angles) @ np.array([0.0, -baseline, 0.0])
    return euler_rig_rotation(*rel_angles), t


RIGS = [
    _rig((30.0, -20.0, 45.0), (0.0, 0.0, 0.0), 0.3),
    _rig((-45.0, 40.0, -10.0), (10.0, -25.0, 40.0), 0.5),
    _rig((5.0, 45.0, 20.0), (-45.0, 30.0, -35.0), 0.2),
]


class TestRectifyingRotations:
    def test_ideal_rig_is_already_rectified(self):
        rig = rectifying_rotations(np.eye(3), [0.0, -0.25, 0.0])
        np.testing.assert_allclose(rig.R_rect_bottom, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(rig.R_rect_top, np.eye(3), atol=1e-15)
        assert rig.baseline == pytest.approx(0.25)

    def test_pitched_rig_is_pitched_back(self):
        R = euler_rig_rotation(0.0, 30.0, 0.0)
        rig = rectifying_rotations(np.eye(3), R @ [0.0, -1.0, 0.0])
        np.testing.assert_allclose(rig.R_rect_bottom, R.T, atol=1e-12)

    @FEW_EXAMPLES
    @given(rig=st.tuples(angles, angles, angles), rel=st.tuples(angles, angles, angles),
           baseline=st.floats(0.01, 3.0))
    def test_properties(self, rig, rel, baseline):
        R_bottom_top, t = _rig(rig, rel, baseline)
        r = rectifying_rotations(R_bottom_top, t)
        R = r.R_rect_bottom
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R @ t, [0.0, -baseline, 0.0], atol=1e-12)   # top at (0, −B, 0)
        np.testing.assert_allclose(r.R_rect_top, R @ R_bottom_top, atol=1e-12)
        # z_rect is the unit vector ⟂ y_rect closest to the bottom z axis
        y_rect = R[1]
        assert R[2, 2] == pytest.approx(math.sqrt(1.0 - y_rect[2] ** 2), abs=1e-12)
        assert r.baseline == pytest.approx(baseline)

    def test_baseline_along_the_optical_axis_keeps_x(self):
        r = rectifying_rotations(np.eye(3), [0.0, 0.0, 0.3])
        np.testing.assert_allclose(r.R_rect_bottom[0], [1.0, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(r.R_rect_bottom @ [0.0, 0.0, 0.3], [0.0, -0.3, 0.0], atol=1e-15)
        assert np.linalg.det(r.R_rect_bottom) == pytest.approx(1.0)

    def test_errors(self):
        with pytest.raises(ValueError, match="zero baseline"):
            rectifying_rotations(np.eye(3), [0.0, 0.0, 0.0])
        with pytest.raises(ValueError, match="not a rotation"):
            rectifying_rotations(np.diag([1.0, 1.0, -1.0]), [0.0, -1.0, 0.0])
        with pytest.raises(ValueError, match="3x3"):
            rectifying_rotations(np.eye(4), [0.0, -1.0, 0.0])


class TestRigRectification:
    rig = rectifying_rotations(*RIGS[1])

    @pytest.mark.parametrize("camera", ["top", "bottom"])
    def test_ray_round_trip(self, camera):
        rays = np.random.default_rng(0).normal(size=(100, 3))
        back = self.rig.rays_from_rect(self.rig.rays_to_rect(rays, camera), camera)
        np.testing.assert_allclose(back, rays, atol=1e-12)

    @pytest.mark.parametrize("camera", ["top", "bottom"])
    def test_pixel_round_trip(self, camera):
        rng = np.random.default_rng(1)
        u, v = rng.uniform(0, W - 1, 100), rng.uniform(2, H - 3, 100)
        u2, v2 = self.rig.pixels_from_rect(*self.rig.pixels_to_rect(u, v, camera, H, W), camera, H, W)
        np.testing.assert_allclose(pixel_to_ray(u2, v2, W, H), pixel_to_ray(u, v, W, H), atol=1e-12)

    def test_rect_rays_are_rotated_camera_rays(self):
        rays = np.random.default_rng(2).normal(size=(10, 3))
        np.testing.assert_allclose(self.rig.rays_to_rect(rays, "top"), rays @ self.rig.R_rect_top.T, atol=1e-15)
        np.testing.assert_allclose(self.rig.T_rect_bottom[:3, :3], self.rig.R_rect_bottom)

    def test_torch_matches_numpy(self):
        import torch
        rays = np.random.default_rng(3).normal(size=(10, 3))
        out = self.rig.rays_to_rect(torch.as_tensor(rays), "bottom")
        np.testing.assert_allclose(out.numpy(), self.rig.rays_to_rect(rays, "bottom"), atol=1e-15)

    def test_unknown_camera_raises(self):
        with pytest.raises(ValueError, match="camera"):
            self.rig.rays_to_rect(np.zeros(3), "left")


class TestRectifiedStereoGeometry:
    """Points seen by a rotated rig: after rectification, disparity is vertical and follows the formula."""

    @FEW_EXAMPLES
    @given(rig=st.tuples(angles, angles, angles), rel=st.tuples(angles, angles, angles),
           baseline=st.floats(0.05, 1.0), seed=st.integers(0, 2 ** 16))
    def test_vertical_disparity_of_synthetic_points(self, rig, rel, baseline, seed):
        h, w = 256, 512
        R_bottom_top, t = _rig(rig, rel, baseline)
        r = rectifying_rotations(R_bottom_top, t)
        rng = np.random.default_rng(seed)
        points = rng.normal(size=(200, 3)) * 3.0
        points = points[(np.linalg.norm(points, axis=1) > 0.3) & (np.linalg.norm(points - t, axis=1) > 0.3)]
        # original pixels of each camera, by direct ray geometry
        ub, vb = ray_to_pixel(points, w, h)
        ut, vt = ray_to_pixel((points - t) @ R_bottom_top, w, h)    # R_bottom_topᵀ (p − t)
        ubr, vbr = r.pixels_to_rect(ub, vb, "bottom", h, w)
        utr, vtr = r.pixels_to_rect(ut, vt, "top", h, w)
        _, lat = ray_to_lonlat(points @ r.R_rect_bottom.T)
        keep = np.cos(lat) > 0.05          # longitude is undefined at the rectified poles
        du = (utr - ubr + w / 2) % w - w / 2
        assert np.abs(du[keep]).max() < 0.01
        expected = depth_to_disparity(np.linalg.norm(points, axis=1), polar_angle(lat), baseline) * h / math.pi
        np.testing.assert_allclose((vtr - vbr)[keep], expected[keep], atol=1e-6)


def _box_rig_renders(rig_index, h=H, w=W):
    """Original and ideally rectified renders of the box room for RIGS[rig_index]."""
    R_bottom_top, t = RIGS[rig_index]
    centre = np.array([0.2, 0.3, -0.1])
    R_world_rect = rectifying_rotations(R_bottom_top, t).R_rect_bottom.T
    return {
        "bottom": render_box_room(h, w, centre),
        "top": render_box_room(h, w, centre + t, R_bottom_top),
        "bottom_rect": render_box_room(h, w, centre, R_world_rect),
        "top_rect": render_box_room(h, w, centre + t, R_world_rect),
    }


@pytest.fixture(scope="module", params=[0, 1, 2])
def rig_case(request):
    R_bottom_top, t = RIGS[request.param]
    return Rectifier(H, W, R_bottom_top, t), _box_rig_renders(request.param)


class TestRectifier:
    def test_rectified_images_match_the_ideal_rectified_renders(self, rig_case):
        rect, renders = rig_case
        top_rect, bottom_rect = rect.rectify(renders["top"]["image"], renders["bottom"]["image"])
        assert top_rect.shape == (H, W, 3) and top_rect.dtype == np.float32
        assert rect.valid["top"].all() and rect.valid["bottom"].all()
        # edges of the room are sharp texture seams: compare with a robust figure
        assert np.median(np.abs(bottom_rect - renders["bottom_rect"]["image"])) < 2e-3
        assert np.median(np.abs(top_rect - renders["top_rect"]["image"])) < 2e-3

    def test_rectified_pair_warps_with_the_formula_disparity(self, rig_case):
        rect, renders = rig_case
        top_rect, bottom_rect = rect.rectify(renders["top"]["image"], renders["bottom"]["image"])
        disparity = depth_to_disparity_px(renders["bottom_rect"]["depth"], rect.baseline)
        map_x, map_y = top_to_bottom_grid(disparity)
        warped = cv2.remap(top_rect, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        unwarped_err = np.median(np.abs(top_rect - bottom_rect))
        warped_err = np.median(np.abs(warped - bottom_rect))
        assert warped_err < 0.2 * unwarped_err and warped_err < 3e-3

    def test_round_trip_on_a_textured_sphere(self, rig_case):
        rect, _ = rig_case
        img = texture(ray_grid(H, W)).astype(np.float32)
        for camera in ("top", "bottom"):
            back = rect.unrectify(rect.rectify_image(img, camera), camera)
            assert psnr(back, img) > 35.0

    def test_unrectify_depth_gives_the_bottom_depth(self, rig_case):
        rect, renders = rig_case
        depth = rect.unrectify_depth(renders["bottom_rect"]["depth"])
        assert depth.dtype == np.float32
        rel = np.abs(depth - renders["bottom"]["depth"]) / renders["bottom"]["depth"]
        assert np.median(rel) < 0.01

    def test_unrectify_vectors_gives_the_bottom_normals(self, rig_case):
        rect, renders = rig_case
        normals = rect.unrectify_vectors(renders["bottom_rect"]["normals"])
        cos = np.sum(normals * renders["bottom"]["normals"], axis=-1)
        assert np.mean(cos > 1 - 1e-6) > 0.9

    def test_partial_fov(self):
        fov = [-120.0, 120.0, -70.0, 70.0]
        R_bottom_top, t = RIGS[0]
        rect = Rectifier(48, 96, R_bottom_top, t, fov_deg=fov)
        assert 0.2 < rect.valid["bottom"].mean() < 1.0
        out = rect.rectify_image(np.ones((48, 96), np.float32), "bottom")
        np.testing.assert_array_equal(out > 0, rect.valid["bottom"])
        rays = rect.rig.rays_from_rect(ray_grid(48, 96, fov), "bottom")
        u, v = ray_to_pixel(rays, 96, 48, fov)
        inside = (u >= -0.5) & (u <= 95.5) & (v >= -0.5) & (v <= 47.5)
        np.testing.assert_array_equal(inside, rect.valid["bottom"])

    def test_unknown_camera_raises(self, rig_case):
        rect, _ = rig_case
        with pytest.raises(ValueError, match="camera"):
            rect.rectify_image(np.zeros((H, W), np.float32), "middle")
