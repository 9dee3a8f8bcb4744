import cv2
import numpy as np
import open3d as o3d
import pytest

from omnivo.geometry.erp import ray_grid
from omnivo.geometry.normals import cam_to_heading_aligned, cam_to_heading_aligned_map
from omnivo.geometry.poses import euler_rig_rotation, make_pose
from omnivo.geometry.spherical_stereo import depth_to_disparity_px, disparity_px_to_depth, top_to_bottom_grid
from omnivo.synth.render import RenderConfig, render_rig, render_view, render_views, view_edges
from omnivo.synth.rig import RigConfig, sample_rig

from synth_helpers import NO_EFFECTS, box_room, scene, small

GT_RATIO = 0.3
"""Warping the top image with the GT disparity must leave ≤ this share of the zero-disparity error."""


def _pose(roll=10.0, pitch=-20.0, yaw=35.0, t=(0.3, -0.2, 0.5)):
    return make_pose(euler_rig_rotation(roll, pitch, yaw), np.asarray(t, dtype=np.float64))


def _rig(kind, seed=0):
    return sample_rig(scene(kind), np.random.default_rng(seed), RigConfig())


class TestDepth:
    def test_depth_is_analytic_distance_in_a_box_room(self):
        """Radial depth equals the ray-plane distance to the room's walls (independent of the mesh)."""
        half = np.array([2.0, 1.5, 3.0])
        T = _pose()
        view = render_view(box_room(half), T, small(64))
        d = ray_grid(32, 64) @ T[:3, :3].T
        c = T[:3, 3]
        with np.errstate(divide="ignore"):
            t = np.where(d > 0, (half - c) / d, (-half - c) / d).min(axis=-1)
        np.testing.assert_allclose(view.depth, t, rtol=1e-4)
        assert view.hit.all()

    def test_normals_of_a_box_room(self):
        view = render_view(box_room(), np.eye(4), small(64))
        n = view.normals
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
        assert np.all(np.abs(n).max(axis=-1) > 0.999)  # axis-aligned walls
        lon = np.pi * np.array([-1.0, 1.0]) / 64  # the two centre columns of a 64-wide image
        expected = cam_to_heading_aligned(np.array([[0.0, 0.0, -1.0]] * 2), lon)  # the wall ahead
        np.testing.assert_allclose(cam_to_heading_aligned_map(n)[16, 31:33], expected, atol=1e-5)

    @pytest.mark.parametrize("kind", ["indoor", "outdoor", "chaotic"])
    def test_normals_unit_and_facing_the_camera(self, kind):
        rig = _rig(kind)
        view = render_view(scene(kind), rig.T_world_cam, small(96))
        rays = ray_grid(48, 96)
        n = view.normals[view.hit]
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
        assert np.all(np.sum(n * rays[view.hit], axis=-1) < 0)
        assert np.all(view.normals[~view.hit] == 0) and np.all(view.depth[~view.hit] == 0)


class TestPair:
    @pytest.fixture(scope="class", params=["indoor", "outdoor", "chaotic"])
    @classmethod
    def pair(cls, request):
        kind = request.param
        rig = _rig(kind, 1)
        cfg = small(256, effects=NO_EFFECTS)
        sample = render_rig(scene(kind), rig, cfg, np.random.default_rng(0))
        bottom, top = render_views(scene(kind), rig, cfg)
        return kind, rig, cfg, sample, bottom, top

    def test_disparity_matches_depth(self, pair):
        _, rig, _, s, _, _ = pair
        np.testing.assert_allclose(s.disparity, depth_to_disparity_px(s.depth, rig.baseline), rtol=1e-6)
        back = disparity_px_to_depth(s.disparity, rig.baseline)
        ok = s.valid & (s.disparity > 0.05)
        np.testing.assert_allclose(back[ok], s.depth[ok], rtol=2e-3)
        assert np.array_equal(s.valid, s.depth > 0) and np.all(s.disparity[~s.valid] == 0)
        assert np.all(s.visible <= s.valid)

    def test_visibility_against_independent_casts(self, pair):
        kind, rig, cfg, s, bottom, _ = pair
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(o3d.core.Tensor(scene(kind).mesh.vertices.astype(np.float32)),
                         o3d.core.Tensor(scene(kind).mesh.triangles.astype(np.uint32)))
        pts = bottom.points[s.valid]
        seg = pts - rig.top_center
        dist = np.linalg.norm(seg, axis=1)
        rays = np.concatenate([np.broadcast_to(rig.top_center, seg.shape), seg / dist[:, None]], 1)
        t = rc.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        vis = s.visible[s.valid]
        tol = 0.01 + 0.005 * dist
        assert np.mean(t[vis] >= dist[vis] - tol[vis]) > 0.999
        assert np.mean(t[~vis] < dist[~vis] - 0.5 * tol[~vis]) > 0.99

    def test_heading_aligned_normals_agree_between_cameras(self, pair):
        """Where the top camera sees the same triangle at (u, v + d), its HA normal is the bottom's."""
        _, _, cfg, s, bottom, top = pair
        v, u = np.nonzero(s.visible)
        vt = np.rint(v + s.disparity[v, u]).astype(int)
        inside = vt < cfg.height
        v, u, vt = v[inside], u[inside], vt[inside]
        same = top.triangle[vt, u] == bottom.triangle[v, u]
        assert same.mean() > 0.6
        ha_top = cam_to_heading_aligned_map(top.normals)[vt[same], u[same]]
        np.testing.assert_allclose(ha_top, s.normals_ha[v[same], u[same]], atol=1e-4)

    def test_warping_top_with_gt_disparity_explains_the_bottom(self, pair):
        """Photometric GT consistency on textured, non-occluded pixels away from edges.

        The images are rendered at twice the size and area-averaged (a sensor integrating its
        pixel), so the test measures the ground truth rather than 1-sample-per-pixel aliasing.
        """
        kind, rig, cfg, s, bottom, _ = pair
        big = render_rig(scene(kind), rig, small(2 * cfg.width, effects=NO_EFFECTS), np.random.default_rng(0))
        size = (cfg.width, cfg.height)
        top = cv2.resize(big.top, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        bot = cv2.resize(big.bottom, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        warped = cv2.remap(top, *top_to_bottom_grid(s.disparity), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        grey = cv2.cvtColor(bot.astype(np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
        textured = np.abs(cv2.Laplacian(grey, cv2.CV_32F)) > 2
        interior = cv2.erode((s.visible & ~view_edges(bottom))
                             .astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        mask = interior & textured & (s.disparity > 0.5)
        mask[:2] = mask[-2:] = False
        assert mask.sum() > 300
        err_gt = np.abs(warped - bot).mean(-1)[mask].mean()
        err_zero = np.abs(top - bot).mean(-1)[mask].mean()
        assert err_gt <= GT_RATIO * err_zero, (kind, err_gt, err_zero)


class TestCameraModel:
    def test_top_and_bottom_never_identical(self):
        s = render_rig(scene("indoor"), _rig("indoor"), small(64), np.random.default_rng(0))
        assert not np.array_equal(s.top, s.bottom)

    def test_noise_and_gain_differ_per_draw(self):
        a = render_rig(scene("indoor"), _rig("indoor"), small(64), np.random.default_rng(0))
        b = render_rig(scene("indoor"), _rig("indoor"), small(64), np.random.default_rng(1))
        assert np.abs(a.bottom.astype(int) - b.bottom.astype(int)).mean() > 0.3
        np.testing.assert_array_equal(a.depth, b.depth)

    def test_exposure_is_not_flat_or_clipped(self):
        for kind in ("indoor", "outdoor", "chaotic"):
            s = render_rig(scene(kind), _rig(kind), small(128), np.random.default_rng(0))
            assert 40 < s.bottom.mean() < 200
            assert (s.bottom >= 254).mean() < 0.1 and s.bottom.std() > 10

    def test_antialiasing_changes_only_edge_pixels(self):
        kind, rig = "chaotic", _rig("chaotic")
        cfg = small(128)
        aa = render_view(scene(kind), rig.T_world_cam, cfg)
        plain = render_view(scene(kind), rig.T_world_cam, RenderConfig(128, 64, antialias=False))
        changed = np.any(aa.radiance != plain.radiance, axis=-1)
        assert changed.any()
        assert not (changed & ~view_edges(plain)).any()
        np.testing.assert_array_equal(aa.depth, plain.depth)
