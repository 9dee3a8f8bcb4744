import numpy as np
import pytest

from omnivo.geometry.poses import exp_so3, invert, log_so3, make_pose, rotation_angle, transform_points
from omnivo.vo.alignment import (align, gauss_newton_se3, influence_slope, inv_sym3, kabsch, mahalanobis_sq,
                                 refine_se3, residual_information, robust_weights, rotate_covariances,
                                 sandwich_covariance, solve, variance_factor)
from omnivo.vo.config import AlignmentConfig

from vo_synthetic import matched_points, random_motion


def pose_error(T_est, T_true):
    """δ with T_true = T_est · Exp(δ), first order, (ω, v) order."""
    D = invert(T_est) @ T_true
    return np.concatenate([log_so3(D[:3, :3]), D[:3, 3]])


class TestKabsch:
    def test_exact_recovery_batched(self):
        rng = np.random.default_rng(1)
        Ts = np.stack([random_motion(rng, np.pi, 3.0) for _ in range(5)])
        p = rng.normal(size=(5, 10, 3))
        q = np.stack([transform_points(T, x) for T, x in zip(Ts, p)])
        np.testing.assert_allclose(kabsch(p, q), Ts, atol=1e-9)

    def test_reflection_is_not_returned(self):
        rng = np.random.default_rng(2)
        p = rng.normal(size=(20, 3))
        q = p * np.array([-1.0, 1.0, 1.0])  # a mirror image: best proper rotation, det +1
        assert np.isclose(np.linalg.det(kabsch(p, q)[:3, :3]), 1.0)

    def test_weights_ignore_zero_weight_points(self):
        rng = np.random.default_rng(3)
        T = random_motion(rng)
        p = rng.normal(size=(12, 3))
        q = transform_points(T, p)
        q[:4] += 5.0
        w = np.r_[np.zeros(4), np.ones(8)]
        np.testing.assert_allclose(kabsch(p, q, w), T, atol=1e-9)


class TestRobustWeights:
    def test_huber_and_cauchy_known_values(self):
        s = np.array([0.5, 2.0, 4.0])
        np.testing.assert_allclose(robust_weights(s, "huber", 2.0), [1.0, 1.0, 0.5])
        np.testing.assert_allclose(robust_weights(s, "cauchy", 2.0), [1 / 1.0625, 0.5, 0.2])

    def test_unknown_loss(self):
        with pytest.raises(ValueError):
            robust_weights(np.ones(2), "tukey2", 1.0)


class TestInvSym3:
    def test_matches_numpy(self):
        rng = np.random.default_rng(7)
        A = rng.normal(size=(20, 3, 3))
        C = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
        np.testing.assert_allclose(inv_sym3(C), np.linalg.inv(C), rtol=1e-9, atol=1e-12)


class TestRotateCovariances:
    def test_matches_the_stacked_product(self):
        rng = np.random.default_rng(9)
        A = rng.normal(size=(11, 3, 3))
        C = A @ np.swapaxes(A, 1, 2)
        R = exp_so3(rng.normal(size=3))
        np.testing.assert_allclose(rotate_covariances(R, C), R @ C @ R.T, rtol=1e-13, atol=1e-14)


class TestSolve:
    def test_matches_numpy_and_refuses_a_singular_matrix(self):
        rng = np.random.default_rng(10)
        A = rng.normal(size=(12, 6))
        H, g = A.T @ A, rng.normal(size=6)
        np.testing.assert_array_equal(solve(H, g), np.linalg.solve(H, g))
        with pytest.raises(np.linalg.LinAlgError):
            solve(np.zeros((6, 6)), g)


class TestGaussNewton:
    def test_is_the_pose_of_refine_se3(self):
        rng = np.random.default_rng(11)
        T_true = random_motion(rng)
        p, q, cp, cq = matched_points(rng, T_true, 60)[:4]
        cfg = AlignmentConfig()
        T0 = T_true @ make_pose(exp_so3([0.01, -0.02, 0.01]), [0.02, 0.0, -0.01])
        T = gauss_newton_se3(p, q, cp, cq, T0, cfg)
        np.testing.assert_array_equal(T, refine_se3(p, q, cp, cq, T0, cfg)[0])
        assert rotation_angle(invert(T) @ T_true) < 1e-3


class TestVarianceFactor:
    def test_is_one_for_unit_gaussian_residuals(self):
        rng = np.random.default_rng(8)
        s = np.linalg.norm(rng.normal(size=(5000, 3)), axis=1)  # Mahalanobis norms of 3-d unit residuals
        assert variance_factor(s, AlignmentConfig(robust_loss="none")) == pytest.approx(1.0, abs=0.05)
        assert variance_factor(2 * s, AlignmentConfig(robust_loss="none")) == pytest.approx(4.0, rel=0.05)


class TestMahalanobis:
    def test_identity_covariance_is_squared_distance(self):
        rng = np.random.default_rng(4)
        p = rng.normal(size=(7, 3))
        q = p + np.array([0.1, 0.0, 0.0])
        info = residual_information(np.eye(3)[None].repeat(7, 0) * 0.5, np.eye(3)[None].repeat(7, 0) * 0.5,
                                    np.eye(3))
        np.testing.assert_allclose(mahalanobis_sq(np.eye(4), p, q, info), 0.01)


class TestAlign:
    @pytest.mark.parametrize("seed", range(5))
    def test_recovers_motion_with_noise_and_40_percent_outliers(self, seed):
        rng = np.random.default_rng(seed)
        T = random_motion(rng)
        p, q, cp, cq, outl = matched_points(rng, T, n=400, outlier_fraction=0.4)
        res = align(p, q, cp, cq, AlignmentConfig(seed=seed))
        assert res.success
        assert np.degrees(rotation_angle(res.T_dst_src[:3, :3].T @ T[:3, :3])) < 0.1
        assert np.linalg.norm(res.T_dst_src[:3, 3] - T[:3, 3]) < 0.01
        # outliers rejected, inliers kept
        assert (res.inliers & outl).sum() <= 3
        assert (res.inliers & ~outl).sum() >= 0.95 * (~outl).sum()

    @staticmethod
    def _mean_nees(seed: int, trials: int, outliers: float, **cfg) -> float:
        """Mean NEES / 6 of ``trials`` random alignments (150 points each) with AlignmentConfig(**cfg)."""
        rng = np.random.default_rng(seed)
        nees = []
        for trial in range(trials):
            T = random_motion(rng)
            p, q, cp, cq, _ = matched_points(rng, T, n=150, outlier_fraction=outliers)
            res = align(p, q, cp, cq, AlignmentConfig(seed=trial, **cfg))
            d = pose_error(res.T_dst_src, T)
            nees.append(d @ np.linalg.solve(res.covariance, d) / 6.0)
        return float(np.mean(nees))

    @pytest.mark.parametrize("outliers, upper", [(0.0, 1.2), (0.2, 1.35)])
    def test_covariance_is_consistent_nees(self, outliers, upper):
        """Normalised estimation error squared / dof ≈ 1 over many trials (χ²₆ mean is 6)."""
        mean = self._mean_nees(10, 150, outliers)
        # 150 trials: the mean of χ²₆/6 has sd ≈ 0.047.  The sandwich covariance is estimated from the
        # residuals of each trial, which adds ≈ 5 % in expectation (N / (N − 7) for a 6 × 6 scatter);
        # outliers that pass the wide inlier gate add a little more
        assert 0.85 < mean < upper, mean

    def test_hessian_covariance_of_a_narrow_kernel_is_conservative(self):
        """H⁻¹ of the weighted normal equations overstates the error of a Cauchy at 2σ (NEES < 1):
        the reason the sandwich is the default."""
        assert 0.5 < self._mean_nees(11, 60, 0.0, covariance="hessian") < 0.85

    def test_too_few_points_fails_cleanly(self):
        rng = np.random.default_rng(5)
        T = random_motion(rng)
        p, q, cp, cq, _ = matched_points(rng, T, n=10)
        res = align(p, q, cp, cq, AlignmentConfig(min_inliers=20))
        assert not res.success and "matches" in res.reason
        np.testing.assert_array_equal(res.T_dst_src, np.eye(4))

    def test_pure_outliers_fail(self):
        rng = np.random.default_rng(6)
        p = rng.normal(size=(200, 3)) * 4
        q = rng.normal(size=(200, 3)) * 4
        cov = np.eye(3)[None].repeat(200, 0) * 1e-4
        res = align(p, q, cov, cov, AlignmentConfig())
        assert not res.success


class TestUniformWeighting:
    def test_recovers_motion_and_rejects_outliers(self):
        rng = np.random.default_rng(11)
        T = random_motion(rng)
        p, q, cp, cq, outl = matched_points(rng, T, n=300, outlier_fraction=0.3)
        res = align(p, q, cp, cq, AlignmentConfig(weighting="uniform", uniform_sigma_m=0.2))
        assert res.success and np.linalg.norm(res.T_dst_src[:3, 3] - T[:3, 3]) < 0.05
        assert (res.inliers & outl).sum() <= 0.05 * outl.sum()

    def test_unknown_weighting(self):
        rng = np.random.default_rng(12)
        p, q, cp, cq, _ = matched_points(rng, np.eye(4), n=30)
        with pytest.raises(ValueError, match="weighting"):
            align(p, q, cp, cq, AlignmentConfig(weighting="equal"))


class TestInfluenceSlope:
    @pytest.mark.parametrize("loss", ["huber", "cauchy", "none"])
    def test_is_the_derivative_of_the_influence(self, loss):
        """ψ(s) = w(s)·s; ψ'(s) by central differences (away from Huber's kink at the scale)."""
        s = np.array([0.1, 0.7, 1.3, 2.9, 5.0, 11.0])
        h = 1e-6
        psi = lambda x: robust_weights(x, loss, 2.0) * x  # noqa: E731
        numeric = (psi(s + h) - psi(s - h)) / (2 * h)
        np.testing.assert_allclose(influence_slope(s, loss, 2.0), numeric, rtol=1e-5, atol=1e-8)

    def test_unknown_loss(self):
        with pytest.raises(ValueError, match="unknown robust loss"):
            influence_slope(np.ones(3), "tukey", 1.0)


class TestSandwichCovariance:
    def _problem(self, seed=3):
        rng = np.random.default_rng(seed)
        T = random_motion(rng)
        p, q, cp, cq, _ = matched_points(rng, T, n=200)
        return T, p, q, cp, cq

    def test_least_squares_scales_with_the_residuals(self):
        """Without a robust loss A = H, so doubling every residual at the same pose quadruples A⁻¹BA⁻¹."""
        T, p, q, cp, cq = self._problem()
        q_true = transform_points(T, p)
        c1 = sandwich_covariance(T, p, q, cp, cq, "none", 1.0)
        c2 = sandwich_covariance(T, p, q_true + 2 * (q - q_true), cp, cq, "none", 1.0)
        np.testing.assert_allclose(c2, 4 * c1, rtol=1e-9)

    def test_symmetric_positive_definite(self):
        T, p, q, cp, cq = self._problem(4)
        for loss in ("huber", "cauchy"):
            c = sandwich_covariance(T, p, q, cp, cq, loss, 2.0)
            np.testing.assert_allclose(c, c.T, atol=1e-12 * np.abs(c).max())
            assert np.linalg.eigvalsh(c)[0] > 0
