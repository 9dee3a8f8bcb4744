import math

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.cubemap import (
    FACE_NAMES,
    CubemapConfig,
    CubemapProjector,
    face_intrinsics,
    face_pixel_to_ray,
    face_rotations,
    ray_to_face_pixel,
)
from omnivo.geometry.erp import ray_grid

from .synthetic import FEW_EXAMPLES, erp_texture, psnr, texture

SEAM_MARGIN_PX = 3
SEAM_ERROR_RATIO = 1.5
"""Largest allowed ratio of the worst error at seams / poles to the worst error elsewhere."""


@pytest.fixture(scope="module")
def projector90():
    return CubemapProjector(CubemapConfig(face_size=128, fov_deg=90.0), 128, 256)


@pytest.fixture(scope="module")
def projector100():
    return CubemapProjector(CubemapConfig(face_size=128, fov_deg=100.0), 128, 256)


@pytest.fixture(scope="module", params=[90.0, 100.0])
def exact_projector(request):
    """Float32 maps: no 1/32-pixel rounding, so sampling errors are the geometry's alone."""
    return CubemapProjector(CubemapConfig(face_size=128, fov_deg=request.param), 128, 256, fixed_point=False)


class TestCubemapConfig:
    def test_defaults(self):
        cfg = CubemapConfig()
        assert (cfg.face_size, cfg.fov_deg) == (256, 90.0)

    @pytest.mark.parametrize("fov", [89.9, 180.0, 200.0, -90.0])
    def test_fov_out_of_range_raises(self, fov):
        with pytest.raises(ValueError, match="fov_deg"):
            CubemapConfig(fov_deg=fov)

    @pytest.mark.parametrize("size", [0, -4, 12.5])
    def test_bad_face_size_raises(self, size):
        with pytest.raises(ValueError, match="face_size"):
            CubemapConfig(face_size=size)

    def test_focal_at_90_is_half_the_size(self):
        assert CubemapConfig(face_size=100, fov_deg=90.0).focal == pytest.approx(50.0, abs=1e-12)


class TestFaceRotations:
    def test_named_view_axes(self):
        R = face_rotations()
        expected = {"front": (0, 0, 1), "right": (1, 0, 0), "back": (0, 0, -1),
                    "left": (-1, 0, 0), "up": (0, -1, 0), "down": (0, 1, 0)}
        for i, name in enumerate(FACE_NAMES):
            np.testing.assert_array_equal(R[i][:, 2], expected[name])

    def test_right_handed_rotations(self):
        R = face_rotations()
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), (6, 3, 3)), atol=1e-15)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-15)

    def test_side_faces_keep_y_down(self):
        R = face_rotations()
        for name in ("front", "right", "back", "left"):
            np.testing.assert_array_equal(R[FACE_NAMES.index(name)][:, 1], (0, 1, 0))

    def test_up_and_down_faces_keep_x_right_and_forward_towards_the_front_face(self):
        R = face_rotations()
        up, down = R[FACE_NAMES.index("up")], R[FACE_NAMES.index("down")]
        np.testing.assert_array_equal(up[:, 0], (1, 0, 0))
        np.testing.assert_array_equal(down[:, 0], (1, 0, 0))
        np.testing.assert_array_equal(up[:, 1], (0, 0, 1))     # up face: image down = forward
        np.testing.assert_array_equal(down[:, 1], (0, 0, -1))  # down face: image up = forward

    def test_returns_a_copy(self):
        R = face_rotations()
        R[:] = 0
        assert face_rotations()[0, 0, 0] == 1.0


class TestFaceIntrinsics:
    def test_known_values(self):
        K = face_intrinsics(CubemapConfig(face_size=64, fov_deg=120.0))
        f = 32 / math.tan(math.radians(60))
        np.testing.assert_allclose(K, [[f, 0, 31.5], [0, f, 31.5], [0, 0, 1]], atol=1e-12)

    @pytest.mark.parametrize("fov", [90.0, 110.0])
    def test_projects_face_rays_to_their_pixels(self, fov):
        cfg = CubemapConfig(face_size=16, fov_deg=fov)
        K, R = face_intrinsics(cfg), face_rotations()
        ys, xs = np.mgrid[0:16, 0:16].astype(np.float64)
        for face in range(6):
            rays_face = face_pixel_to_ray(face, xs, ys, cfg) @ R[face]   # R^T · ray
            proj = rays_face @ K.T
            np.testing.assert_allclose(proj[..., 0] / proj[..., 2], xs, atol=1e-9)
            np.testing.assert_allclose(proj[..., 1] / proj[..., 2], ys, atol=1e-9)

    def test_image_edge_is_at_half_the_fov(self):
        cfg = CubemapConfig(face_size=32, fov_deg=100.0)
        ray = face_pixel_to_ray(0, -0.5, cfg.center, cfg)
        assert math.degrees(math.atan2(-ray[0], ray[2])) == pytest.approx(50.0, abs=1e-9)


class TestFacePixelToRay:
    def test_centres_look_along_the_face_axes(self):
        cfg = CubemapConfig(face_size=33)
        rays = face_pixel_to_ray(np.arange(6), cfg.center, cfg.center, cfg)
        np.testing.assert_allclose(rays, face_rotations()[:, :, 2], atol=1e-15)

    def test_unit_length(self):
        cfg = CubemapConfig(face_size=20, fov_deg=150.0)
        rays = face_pixel_to_ray(np.arange(6)[:, None], np.linspace(-5, 25, 7), 3.0, cfg)
        np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-15)

    def test_front_right_edge_meets_right_left_edge(self):
        cfg = CubemapConfig(face_size=10)
        y = np.arange(10.0)
        a = face_pixel_to_ray(FACE_NAMES.index("front"), 9.5, y, cfg)
        b = face_pixel_to_ray(FACE_NAMES.index("right"), -0.5, y, cfg)
        np.testing.assert_allclose(a, b, atol=1e-15)

    def test_up_face_bottom_edge_meets_front_top_edge(self):
        cfg = CubemapConfig(face_size=10)
        x = np.arange(10.0)
        a = face_pixel_to_ray(FACE_NAMES.index("up"), x, 9.5, cfg)
        b = face_pixel_to_ray(FACE_NAMES.index("front"), x, -0.5, cfg)
        np.testing.assert_allclose(a, b, atol=1e-15)

    def test_down_face_top_edge_meets_front_bottom_edge(self):
        cfg = CubemapConfig(face_size=10)
        x = np.arange(10.0)
        a = face_pixel_to_ray(FACE_NAMES.index("down"), x, -0.5, cfg)
        b = face_pixel_to_ray(FACE_NAMES.index("front"), x, 9.5, cfg)
        np.testing.assert_allclose(a, b, atol=1e-15)

    def test_torch_matches_numpy(self):
        import torch
        cfg = CubemapConfig(face_size=16, fov_deg=100.0)
        face, x, y = np.array([0, 2, 4, 5]), np.array([0.0, 3.2, 15.0, 7.5]), np.array([1.0, 9.0, 2.5, 15.5])
        ref = face_pixel_to_ray(face, x, y, cfg)
        out = face_pixel_to_ray(torch.as_tensor(face), torch.as_tensor(x), torch.as_tensor(y), cfg)
        np.testing.assert_allclose(out.numpy(), ref, atol=1e-15)


class TestRayToFacePixel:
    @FEW_EXAMPLES
    @given(face=st.integers(0, 5), x=st.floats(-0.5, 47.5), y=st.floats(-0.5, 47.5),
           fov=st.sampled_from([90.0, 100.0, 135.0]))
    def test_round_trip_in_a_given_face(self, face, x, y, fov):
        cfg = CubemapConfig(face_size=48, fov_deg=fov)
        f2, x2, y2, inside = ray_to_face_pixel(face_pixel_to_ray(face, x, y, cfg), cfg, face=face)
        assert f2 == face and inside
        assert abs(x2 - x) < 1e-9 and abs(y2 - y) < 1e-9

    @FEW_EXAMPLES
    @given(face=st.integers(0, 5), x=st.floats(-0.5, 47.5), y=st.floats(-0.5, 47.5))
    def test_round_trip_most_aligned_face_at_90(self, face, x, y):
        cfg = CubemapConfig(face_size=48)
        ray = face_pixel_to_ray(face, x, y, cfg)
        f2, x2, y2, inside = ray_to_face_pixel(ray, cfg)
        assert inside
        np.testing.assert_allclose(face_pixel_to_ray(f2, x2, y2, cfg), ray, atol=1e-12)
        if 0 < x < 47 and 0 < y < 47:   # not on an edge shared with another face
            assert f2 == face and abs(x2 - x) < 1e-9 and abs(y2 - y) < 1e-9

    def test_most_aligned_face_of_random_rays(self):
        rays = np.random.default_rng(0).normal(size=(1000, 3)) * 7.0
        face, x, y, inside = ray_to_face_pixel(rays, CubemapConfig(face_size=32))
        assert inside.all()
        axes = face_rotations()[:, :, 2]
        np.testing.assert_array_equal(face, np.argmax(rays @ axes.T, axis=1))

    def test_behind_the_given_face(self):
        cfg = CubemapConfig(face_size=8)
        face, x, y, inside = ray_to_face_pixel(np.array([[0.0, 0.0, -1.0], [0.3, 0.1, 1.0]]), cfg, face=0)
        np.testing.assert_array_equal(inside, [False, True])
        assert np.isnan(x[0]) and np.isnan(y[0]) and np.isfinite(x[1])
        np.testing.assert_array_equal(face, [0, 0])

    def test_outside_the_image_of_the_given_face(self):
        cfg = CubemapConfig(face_size=8)
        _, x, _, inside = ray_to_face_pixel(np.array([1.2, 0.0, 1.0]), cfg, face=0)
        assert not inside and x > 7.5

    def test_torch_matches_numpy(self):
        import torch
        cfg = CubemapConfig(face_size=16, fov_deg=100.0)
        rays = np.random.default_rng(1).normal(size=(50, 3))
        ref = ray_to_face_pixel(rays, cfg)
        out = ray_to_face_pixel(torch.as_tensor(rays), cfg)
        for a, b in zip(out, ref):
            np.testing.assert_allclose(a.numpy(), b, atol=1e-12)


def _seam_mask(projector: CubemapProjector, margin_px: float) -> np.ndarray:
    """ERP pixels whose most-aligned face position is at least margin_px from the face edges."""
    h, w = projector.erp_height, projector.erp_width
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    _, x, y = projector.erp_pixels_to_face(u, v)
    n = projector.cfg.face_size
    lo, hi = -0.5 + margin_px, n - 0.5 - margin_px
    return (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi)


class TestCubemapProjector:
    def test_attributes(self, projector90):
        p = projector90
        assert p.face_rays.shape == (6, 128, 128, 3) and p.face_valid.all()
        np.testing.assert_allclose(p.K, face_intrinsics(p.cfg))
        np.testing.assert_array_equal(p.R_cam_face, face_rotations())
        ys, xs = np.mgrid[0:128, 0:128]
        np.testing.assert_allclose(p.face_rays[3], face_pixel_to_ray(3, xs, ys, p.cfg), atol=1e-15)
        assert p.erp_face.shape == (128, 256)

    @pytest.mark.parametrize("fixture", ["projector90", "projector100"])
    def test_erp_to_faces_matches_the_sphere_texture(self, fixture, request):
        p = request.getfixturevalue(fixture)
        faces = p.erp_to_faces(erp_texture(128, 256))
        assert faces.shape == (6, 128, 128, 3) and faces.dtype == np.float32
        assert psnr(faces, texture(p.face_rays)) > 40.0

    def test_erp_to_faces_across_the_seam_and_the_poles(self, exact_projector):
        p = exact_projector
        faces = p.erp_to_faces(erp_texture(128, 256))
        truth = texture(p.face_rays)
        # The back face straddles the longitude seam, up and down are read across the poles:
        # their worst error must be that of the front face (a missing wrap or pole border
        # makes it several times larger).
        max_err = np.abs(faces - truth).max(axis=(1, 2, 3))
        front = max_err[FACE_NAMES.index("front")]
        for name in ("back", "up", "down"):
            assert max_err[FACE_NAMES.index(name)] < SEAM_ERROR_RATIO * front, name

    def test_erp_to_faces_to_erp_round_trip_away_from_seams(self, projector90):
        img = erp_texture(128, 256)
        back = projector90.faces_to_erp(projector90.erp_to_faces(img))
        assert back.shape == img.shape
        mask = _seam_mask(projector90, SEAM_MARGIN_PX)
        assert mask.mean() > 0.8
        assert psnr(back, img, mask) > 35.0

    def test_overlapping_faces_round_trip_everywhere(self, projector100):
        img = erp_texture(128, 256)
        assert psnr(projector100.faces_to_erp(projector100.erp_to_faces(img)), img) > 35.0

    @pytest.mark.parametrize("fixture", ["projector90", "projector100"])
    def test_faces_to_erp_matches_the_sphere_texture(self, fixture, request):
        p = request.getfixturevalue(fixture)
        erp = p.faces_to_erp(texture(p.face_rays).astype(np.float32))
        truth = texture(ray_grid(128, 256))
        assert psnr(erp, truth) > 40.0

    def test_faces_to_erp_is_seamless_with_90_degree_faces(self):
        p = CubemapProjector(CubemapConfig(face_size=128), 128, 256, fixed_point=False)
        err = np.abs(p.faces_to_erp(texture(p.face_rays).astype(np.float32)) - texture(ray_grid(128, 256)))
        err = err.max(axis=-1)
        seams = ~_seam_mask(p, 1.0)
        assert seams.sum() > 200
        assert err[seams].max() < SEAM_ERROR_RATIO * err[~seams].max()

    def test_overlapping_faces_agree(self, projector100):
        p = projector100
        faces = p.erp_to_faces(erp_texture(128, 256))
        front, right = FACE_NAMES.index("front"), FACE_NAMES.index("right")
        _, x, y, inside = ray_to_face_pixel(p.face_rays[front], p.cfg, face=right)
        overlap = inside & (x > 0) & (x < 127) & (y > 0) & (y < 127)
        assert overlap.sum() > 1000
        resampled = cv2.remap(faces[right], x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR)
        assert psnr(resampled[overlap], faces[front][overlap]) > 40.0

    def test_pixel_mappings_round_trip(self, projector100):
        p = projector100
        rng = np.random.default_rng(3)
        face = rng.integers(0, 6, 200)
        x, y = rng.uniform(-0.5, 127.5, (2, 200))
        u, v = p.face_pixels_to_erp(face, x, y)
        f2, x2, y2 = p.erp_pixels_to_face(u, v)
        np.testing.assert_allclose(face_pixel_to_ray(f2, x2, y2, p.cfg), face_pixel_to_ray(face, x, y, p.cfg),
                                   atol=1e-12)

    def test_uint8_and_single_channel(self, projector90):
        img = (erp_texture(128, 256, channels=1)[..., 0] * 255).astype(np.uint8)
        faces = projector90.erp_to_faces(img)
        assert faces.shape == (6, 128, 128) and faces.dtype == np.uint8
        faces1 = projector90.erp_to_faces(img[..., None])
        assert faces1.shape == (6, 128, 128, 1)
        np.testing.assert_array_equal(faces1[..., 0], faces)
        assert projector90.faces_to_erp(faces1).shape == (128, 256, 1)

    def test_nearest_interpolation_keeps_labels(self, projector90):
        labels = np.tile(np.arange(256, dtype=np.uint16)[None] // 32, (128, 1))
        faces = projector90.erp_to_faces(labels, interpolation=cv2.INTER_NEAREST)
        assert set(np.unique(faces)) <= set(range(8))

    def test_partial_fov(self):
        fov = [-90.0, 90.0, -60.0, 60.0]
        p = CubemapProjector(CubemapConfig(face_size=64), 96, 128, fov_deg=fov)
        front, back = FACE_NAMES.index("front"), FACE_NAMES.index("back")
        assert p.face_valid[front].all() and not p.face_valid[back].any()
        faces = p.erp_to_faces(erp_texture(96, 128, fov) + 0.25)
        assert (faces[~p.face_valid] == 0).all() and (faces[p.face_valid] > 0).all()
        truth = texture(p.face_rays[front]) + 0.25
        assert psnr(faces[front], truth) > 40.0

    def test_wrong_shapes_raise(self, projector90):
        with pytest.raises(ValueError, match="does not match"):
            projector90.erp_to_faces(np.zeros((64, 128, 3), np.float32))
        with pytest.raises(ValueError, match="do not match"):
            projector90.faces_to_erp(np.zeros((6, 64, 64), np.float32))
