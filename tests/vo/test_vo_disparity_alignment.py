"""omnivo.vo.disparity_alignment: the pose refined in disparities and directions, depths estimated alongside."""

import numpy as np

from omnivo.geometry.erp import lat_range, ray_to_lonlat
from omnivo.geometry.poses import invert, make_pose
from omnivo.geometry.spherical_stereo import disparity_to_depth, point_disparity
from omnivo.vo.alignment import AlignmentResult
from omnivo.vo.config import AlignmentConfig
from omnivo.vo.disparity_alignment import (StereoObservations, disparity_covariance, refine_alignment, refine_disparity,
                                            tangent_bases)
from omnivo.vo.lifting import depth_sigma

B, H = 0.2, 256
PX = lat_range(None) / H
T_TRUE = make_pose(np.array([[0.9998, -0.02, 0.0], [0.02, 0.9998, 0.0], [0.0, 0.0, 1.0]]), np.array([0.05, -0.01, 0.3]))


def _orthonormal(T):
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = U @ Vt
    return out


T_TRUE = _orthonormal(T_TRUE)


def scene(rng, n=300):
    """Points in the dst (keyframe) frame, 2–20 m away, none near the poles."""
    dirs = rng.standard_normal((n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    dirs = dirs[np.abs(dirs[:, 1]) < 0.9]
    return dirs * rng.uniform(2.0, 20.0, len(dirs))[:, None]


def observe(points, sigma_px, rng, direction_sigma=0.0):
    """Observations of points (N, 3) in one frame: disparity noise σ px, optional ray-direction noise (rad)."""
    d, _ = point_disparity(points, B)
    d_meas = d + sigma_px * PX * rng.standard_normal(len(d))
    rays = points / np.linalg.norm(points, axis=1)[:, None]
    if direction_sigma:
        rays = rays + direction_sigma * np.einsum("nki,nk->ni", tangent_bases(rays), rng.standard_normal((len(d), 2)))
        rays /= np.linalg.norm(rays, axis=1)[:, None]
    theta = np.pi / 2 - ray_to_lonlat(rays)[1]
    r = disparity_to_depth(d_meas, theta, B)
    return rays, r, np.full(len(d), sigma_px * PX), d_meas


def frames(rng, sigma_px, direction_sigma=0.0):
    X = scene(rng)
    Y = (X - T_TRUE[:3, 3]) @ T_TRUE[:3, :3]  # src frame: X = R Y + t
    ru, rr, rs, rd = observe(X, sigma_px, rng)
    su, sr, ss, sd = observe(Y, sigma_px, rng, direction_sigma)
    ok = (rd > 0) & (sd > 0) & (rr > 0) & (sr > 0)
    dst = StereoObservations(ru[ok], rr[ok], rd[ok], rs[ok])
    src = StereoObservations(su[ok], sr[ok], sd[ok], ss[ok])
    return dst, src


class TestStereoObservations:
    def test_from_points_recovers_the_disparity_and_its_sigma(self):
        rng = np.random.default_rng(0)
        X = scene(rng, 50)
        r = np.linalg.norm(X, axis=1)
        s_r = depth_sigma(X / r[:, None], r, np.full(len(r), 0.4), B, H)
        obs = StereoObservations.from_points(X, s_r, B)
        np.testing.assert_allclose(obs.disparity, point_disparity(X, B)[0], rtol=1e-12)
        np.testing.assert_allclose(obs.disparity_sigma, 0.4 * PX, rtol=1e-9)
        np.testing.assert_allclose(obs.depth, r)


class TestTangentBases:
    def test_orthonormal_and_across_the_ray(self):
        rays = np.random.default_rng(1).standard_normal((40, 3))
        rays[0] = [1.0, 0, 0]
        rays /= np.linalg.norm(rays, axis=1)[:, None]
        P = tangent_bases(rays)
        np.testing.assert_allclose(P @ P.transpose(0, 2, 1), np.broadcast_to(np.eye(2), (40, 2, 2)), atol=1e-12)
        np.testing.assert_allclose(np.einsum("nki,ni->nk", P, rays), 0.0, atol=1e-12)


class TestRefineDisparity:
    def test_exact_measurements_give_the_exact_pose_from_a_perturbed_start(self):
        dst, src = frames(np.random.default_rng(2), 0.0)
        dst.disparity_sigma = src.disparity_sigma = np.full(len(dst.depth), 0.3 * PX)  # exact data, a nominal σ
        start = T_TRUE @ make_pose(np.eye(3), np.array([0.02, 0.01, -0.03]))
        T, s, r = refine_disparity(start, dst, src, np.full(len(dst.depth), 0.2 * PX), B, "cauchy", 2.0, 10)
        np.testing.assert_allclose(T, T_TRUE, atol=1e-7)
        np.testing.assert_allclose(r, dst.depth, rtol=1e-6)
        assert s.max() < 1e-4

    def test_noisy_disparities_do_not_shorten_the_step(self):
        """The 3D–3D alignment shortens a 0.3 m step by 4.8 % at 0.6 px (tools/alignment_scale_bias.py);
        here 40 scenes at 0.6 px disparity noise and 0.2 px ray noise keep |t̂| / |t| within 1 %."""
        rng = np.random.default_rng(3)
        ratios = []
        for _ in range(40):
            dst, src = frames(rng, 0.6, 0.2 * PX)
            T, *_ = refine_disparity(T_TRUE, dst, src, np.full(len(dst.depth), 0.2 * PX), B, "cauchy", 2.0, 10)
            ratios.append(np.linalg.norm(T[:3, 3]) / np.linalg.norm(T_TRUE[:3, 3]))
        assert abs(np.mean(ratios) - 1.0) < 0.01, np.mean(ratios)

    def test_covariance_matches_the_scatter_of_the_estimates(self):
        rng = np.random.default_rng(4)
        errors, covs = [], []
        for _ in range(60):
            dst, src = frames(rng, 0.5, 0.2 * PX)
            sigma_dir = np.full(len(dst.depth), 0.2 * PX)
            T, _, depth = refine_disparity(T_TRUE, dst, src, sigma_dir, B, "none", 2.0, 10)
            cov = disparity_covariance(T, depth, dst, src, sigma_dir, B, "none", 2.0)
            errors.append((invert(T_TRUE) @ T)[:3, 3])
            covs.append(cov[3:, 3:])
        spread = np.std(np.array(errors), axis=0)
        predicted = np.sqrt(np.mean([np.diag(c) for c in covs], axis=0))
        assert np.all(predicted / spread > 0.6) and np.all(predicted / spread < 1.6), (predicted, spread)


class TestRefineAlignment:
    def test_replaces_the_pose_on_the_inliers_only_and_keeps_the_covariance(self):
        rng = np.random.default_rng(5)
        dst, src = frames(rng, 0.3)
        pd, ps = dst.rays * dst.depth[:, None], src.rays * src.depth[:, None]
        sd = depth_sigma(dst.rays, dst.depth, np.full(len(pd), 0.3), B, H)
        ss = depth_sigma(src.rays, src.depth, np.full(len(ps), 0.3), B, H)
        inliers = np.ones(len(pd), bool)
        inliers[:5] = False
        ps[:5] += 3.0  # outliers that would spoil the pose if they were used
        start = AlignmentResult(T_TRUE @ make_pose(np.eye(3), np.array([0.01, 0, 0.01])), np.eye(6), inliers, True)
        out = refine_alignment(start, pd, sd, ps, ss, 0.2 * PX, B, AlignmentConfig(robust_loss="none"))
        assert out.success and np.array_equal(out.inliers, inliers)
        assert np.linalg.norm(out.T_dst_src[:3, 3] - T_TRUE[:3, 3]) < 0.01
        np.testing.assert_array_equal(out.covariance, start.covariance)

    def test_a_failed_alignment_is_returned_as_it_is(self):
        fail = AlignmentResult(np.eye(4), np.full((6, 6), np.nan), np.zeros(4, bool), False, reason="few")
        assert refine_alignment(fail, *(np.zeros((4, 3)), np.ones(4)) * 2, 0.01, B, AlignmentConfig()) is fail


class TestAutoResiduals:
    """``alignment.residuals: auto``: the refinement on an alignment whose inliers' median σ_r / r
    exceeds ``auto_relative_sigma`` (``Odometry._in_disparities``)."""

    @staticmethod
    def decide(mode, threshold, success=True):
        from types import SimpleNamespace

        from omnivo.vo.config import OdometryConfig
        from omnivo.vo.odometry import Odometry

        cfg = OdometryConfig(alignment=AlignmentConfig(residuals=mode, auto_relative_sigma=threshold))
        tgt = SimpleNamespace(depth=np.array([2.0, 2.0, 4.0, 1.0, 1.0]), depth_sigma=np.array([0.2, 0.6, 1.2, 5.0, 0.1]))
        res = SimpleNamespace(success=success, inliers=np.array([True, True, True, False]))
        src_i = np.array([0, 1, 2, 3])  # the inliers' σ_r / r: 0.1, 0.3, 0.3 (median 0.3); the outlier's 5
        return Odometry._in_disparities(SimpleNamespace(cfg=cfg), res, tgt, src_i)

    def test_the_median_over_the_inliers_decides(self):
        assert self.decide("auto", 0.29) and not self.decide("auto", 0.31)

    def test_fixed_modes_and_failed_alignments(self):
        assert self.decide("disparity", 10.0) and not self.decide("points", 0.0)
        assert not self.decide("auto", 0.0, success=False)
