import numpy as np
import pytest

from omnivo.geometry.erp import lat_range, ray_grid
from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import ddepth_ddisparity_px, depth_to_disparity_px
from omnivo.vo.config import LiftingConfig
from omnivo.vo.lifting import depth_sigma, lift, ray_covariances, sample_depth

H, W, B = 64, 128, 0.2
RIG = Rig(H, W, B)


def sphere(radius):
    return np.full((H, W), radius, np.float32)


def some_rays(rng, n=50, max_abs_lat=1.2):
    lon = rng.uniform(-np.pi, np.pi, n)
    lat = rng.uniform(-max_abs_lat, max_abs_lat, n)
    return np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], -1)


class TestSampleDepth:
    def test_constant_depth_anywhere_including_the_seam(self):
        rng = np.random.default_rng(0)
        rays = some_rays(rng)
        rays[0] = [-1e-3, 0.0, -1.0]  # just left of the ±180° seam
        rays[0] /= np.linalg.norm(rays[0])
        d, s, ok = sample_depth(rays, sphere(3.0), np.full((H, W), 0.5), None)
        assert ok.all()
        np.testing.assert_allclose(d, 3.0, rtol=1e-6)
        np.testing.assert_allclose(s, 0.5)

    def test_edges_and_holes_are_rejected(self):
        depth = sphere(3.0)
        depth[:, W // 2:] = 6.0   # a depth edge at the centre column (longitude 0)
        depth[10, 10] = 0.0       # a hole
        ray_edge = np.array([[0.0, 0.0, 1.0]])
        from omnivo.geometry.erp import pixel_to_ray
        ray_hole = pixel_to_ray(np.array([10.3]), np.array([10.4]), W, H)
        _, _, ok = sample_depth(np.concatenate([ray_edge, ray_hole]), depth, np.ones((H, W)), None)
        assert not ok.any()

    def test_stereo_noise_of_far_points_is_not_an_edge(self):
        """A 40 % step between neighbours at 12 m is an edge for the geometry alone (a plane at 80°
        changes by tan 80° · π / H = 28 % per pixel at H = 64), but not when σ_d = 0.5 px makes the
        relative depth σ 1.5 there; with a certain depth (σ_d = 1e-4 px) it stays an edge."""
        depth = sphere(12.0)
        depth[:, W // 2:] = 12.0 * 1.4
        ray = np.array([[0.0, 0.0, 1.0]])
        _, _, geometric = sample_depth(ray, depth, np.full((H, W), 0.5), None)
        _, _, noisy = sample_depth(ray, depth, np.full((H, W), 0.5), None, baseline=B, noise_sigmas=3.0)
        _, _, certain = sample_depth(ray, depth, np.full((H, W), 1e-4), None, baseline=B, noise_sigmas=3.0)
        assert not geometric[0] and noisy[0] and not certain[0]


class TestDepthSigma:
    def test_matches_the_map_derivative(self):
        rays = ray_grid(H, W)
        depth = sphere(4.0)
        disp = depth_to_disparity_px(depth, B)
        expected = np.abs(ddepth_ddisparity_px(disp, B)) * 0.3
        got = depth_sigma(rays.reshape(-1, 3), depth.reshape(-1).astype(np.float64), 0.3, B, H).reshape(H, W)
        rows = slice(4, H - 4)  # away from the poles where both are ill-conditioned
        np.testing.assert_allclose(got[rows], expected[rows], rtol=1e-6)

    def test_grows_with_depth_squared(self):
        ray = np.array([[1.0, 0.0, 0.0]])
        s1 = depth_sigma(ray, np.array([2.0]), 0.5, B, H)
        s2 = depth_sigma(ray, np.array([4.0]), 0.5, B, H)
        assert s2[0] / s1[0] == pytest.approx(4.0, rel=0.1)


class TestRayCovariances:
    def test_eigen_structure(self):
        rng = np.random.default_rng(1)
        rays = some_rays(rng, 5)
        C = ray_covariances(rays, np.full(5, 0.3), np.full(5, 0.01))
        np.testing.assert_allclose(np.einsum("ni,nij,nj->n", rays, C, rays), 0.09)
        perp = np.cross(rays, [0.0, 0.0, 1.0])
        perp /= np.linalg.norm(perp, axis=1, keepdims=True)
        np.testing.assert_allclose(np.einsum("ni,nij,nj->n", perp, C, perp), 1e-4)


class TestLift:
    def test_points_and_the_uncertainty_filter(self):
        rng = np.random.default_rng(2)
        rays = some_rays(rng, 200, max_abs_lat=0.8)
        depth = sphere(1.0)
        depth[:, : W // 2] = 12.0  # the far half of the sphere (x < 0)
        sigma = np.full((H, W), 0.05, np.float32)
        on = lift(rays, depth, sigma, RIG, LiftingConfig(filter=True))
        off = lift(rays, depth, sigma, RIG, LiftingConfig(filter=False))
        near = rays[:, 0] > 0.05
        far = rays[:, 0] < -0.05
        np.testing.assert_allclose(on.points[near & on.valid], rays[near & on.valid] * 1.0, rtol=1e-6)
        assert on.valid[near].mean() > 0.95 and not on.valid[far].any()
        assert off.valid[far].mean() > 0.95
        assert on.filtered >= far.sum() and off.filtered == 0
        assert np.all(on.depth_sigma[far] > LiftingConfig().max_relative_depth_sigma * 12.0)

    def test_range_limits_apply_without_the_filter(self):
        rays = some_rays(np.random.default_rng(3), 20, 0.5)
        res = lift(rays, sphere(0.05), np.full((H, W), 0.1), RIG, LiftingConfig(filter=False, min_depth_m=0.1))
        assert not res.valid.any() and res.invalid == 20

    def test_across_ray_sigma_is_the_match_angle(self):
        rays = np.array([[1.0, 0.0, 0.0]])
        cfg = LiftingConfig(match_sigma_px=0.5)
        res = lift(rays, sphere(3.0), np.full((H, W), 0.2), RIG, cfg)
        across = 3.0 * 0.5 * lat_range(None) / H
        assert res.covariances[0, 1, 1] == pytest.approx(across ** 2)
        assert res.covariances[0, 0, 0] == pytest.approx(res.depth_sigma[0] ** 2)
