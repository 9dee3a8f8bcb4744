import numpy as np
import pytest

from omnivo.geometry.poses import euler_rig_rotation, rotation_angle
from omnivo.geometry.rig_calibration import (
    RigCalibrationConfig, RigCalibrationError, axis_angle_deg, calibrate_rig, column_misalignment_px,
    decompose_essential, direction_error_deg, epipolar_residuals, essential_from_rays, refine_rig,
    tangent_basis,
)

BASELINE = 0.2
R_TRUE = euler_rig_rotation(1.2, -2.1, 0.8)
"""A top camera turned by about 2.5°."""
T_TRUE = np.array([0.012, -0.1990, -0.015])
"""A top camera 1.2 cm / 1.5 cm off the vertical (|t| ≈ BASELINE)."""


def _matches(n, rng, near=1.0, far=8.0, noise=0.0, R=R_TRUE, t=T_TRUE):
    """Rays (n, 3) of random scene points at near…far metres, seen from the bottom and top cameras
    (angular noise of ``noise`` rad added to the top rays)."""
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    points = directions * rng.uniform(near, far, size=(n, 1))
    rays_bottom = points / np.linalg.norm(points, axis=-1, keepdims=True)
    top = (points - t) @ R  # R^T (p - t), row-wise
    rays_top = top / np.linalg.norm(top, axis=-1, keepdims=True) + noise * rng.normal(size=(n, 3))
    return rays_top / np.linalg.norm(rays_top, axis=-1, keepdims=True), rays_bottom


class TestEpipolarResiduals:
    def test_zero_for_the_true_rig(self):
        top, bottom = _matches(500, np.random.default_rng(0))
        r = epipolar_residuals(R_TRUE, T_TRUE / np.linalg.norm(T_TRUE), top, bottom)
        assert np.abs(r).max() < 1e-12

    def test_angle_from_the_plane(self):
        # bottom ray tilted by a known angle out of the plane spanned by t = -y and the top ray z
        angle = 0.01
        bottom = np.array([[np.sin(angle), 0.0, np.cos(angle)]])
        r = epipolar_residuals(np.eye(3), [0.0, -1.0, 0.0], np.array([[0.0, 0.0, 1.0]]), bottom)
        assert abs(r[0]) == pytest.approx(np.sin(angle), rel=1e-12)

    def test_far_points_fit_any_baseline_direction(self):
        top, bottom = _matches(200, np.random.default_rng(1), near=1e7, far=2e7)
        for t in ([0.0, -1.0, 0.0], [0.3, -0.9, 0.1], [1.0, 0.0, 0.0]):
            assert np.abs(epipolar_residuals(R_TRUE, t, top, bottom)).max() < 1e-7


class TestEssential:
    def test_eight_exact_matches_give_the_rig(self):
        top, bottom = _matches(8, np.random.default_rng(2))
        candidates = decompose_essential(essential_from_rays(top, bottom))
        t_dir = T_TRUE / np.linalg.norm(T_TRUE)
        errors = [rotation_angle(R.T @ R_TRUE) + np.linalg.norm(t - t_dir) for R, t in candidates]
        assert min(errors) < 1e-8

    def test_four_decompositions_are_proper_rotations(self):
        top, bottom = _matches(50, np.random.default_rng(3))
        for R, t in decompose_essential(essential_from_rays(top, bottom)):
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0)
            assert np.linalg.norm(t) == pytest.approx(1.0)


class TestCalibrateRig:
    def test_recovers_rotation_and_direction_with_noise_and_outliers(self):
        rng = np.random.default_rng(4)
        top, bottom = _matches(4000, rng, noise=1e-3)
        outliers = rng.choice(4000, 800, replace=False)
        top[outliers] = _matches(800, rng)[0][rng.permutation(800)]
        est = calibrate_rig(top, bottom)
        rotation_error = np.degrees(rotation_angle(est.R_bottom_top.T @ R_TRUE))
        direction_error = direction_error_deg(est.t_direction, T_TRUE)
        assert rotation_error < 0.01 and direction_error < 0.1
        assert est.rotation_deg == pytest.approx(np.degrees(rotation_angle(R_TRUE)), abs=0.01)
        # the outliers are found (a few happen to lie near their epipolar plane)
        assert est.inliers[outliers].mean() < 0.1
        # the covariance matches the actual error (a few σ at most) and is not huge
        assert rotation_error < 4 * est.rotation_std_deg < 0.02
        assert direction_error < 4 * est.direction_std_deg < 0.1

    def test_is_reproducible(self):
        top, bottom = _matches(600, np.random.default_rng(5), noise=1e-3)
        a, b = calibrate_rig(top, bottom), calibrate_rig(top, bottom)
        np.testing.assert_array_equal(a.R_bottom_top, b.R_bottom_top)

    def test_refuses_too_few_matches(self):
        top, bottom = _matches(50, np.random.default_rng(6))
        with pytest.raises(RigCalibrationError, match="too few matches: 50"):
            calibrate_rig(top, bottom)

    def test_refuses_a_far_scene_naming_the_baseline_direction(self):
        top, bottom = _matches(2000, np.random.default_rng(7), near=5e3, far=1e4, noise=1e-3)
        with pytest.raises(RigCalibrationError, match="baseline direction is not determined"):
            calibrate_rig(top, bottom)

    def test_refine_from_the_ideal_rig_converges(self):
        top, bottom = _matches(1000, np.random.default_rng(8))
        est = refine_rig(np.eye(3), [0.0, -1.0, 0.0], top, bottom, np.ones(1000, dtype=bool),
                         RigCalibrationConfig(kernel_scale=1.0))
        assert np.degrees(rotation_angle(est.R_bottom_top.T @ R_TRUE)) < 1e-6
        assert np.abs(est.residuals).max() < 1e-9


class TestColumnMisalignment:
    def test_zero_after_the_true_rectification(self):
        top, bottom = _matches(300, np.random.default_rng(9), near=2.0)
        assert np.abs(column_misalignment_px(R_TRUE, T_TRUE, top, bottom, 512)).max() < 1e-9

    def test_ideal_assumption_sees_the_yaw(self):
        # a top camera turned by 1° about the vertical shifts every column by 1° = W / 360 px
        R = euler_rig_rotation(0.0, 0.0, 1.0)
        top, bottom = _matches(300, np.random.default_rng(10), near=1e6, far=2e6, R=R, t=np.array([0, -BASELINE, 0]))
        keep = np.abs(bottom[:, 1]) < 0.5
        shift = column_misalignment_px(np.eye(3), [0.0, -1.0, 0.0], top[keep], bottom[keep], 360)
        np.testing.assert_allclose(np.abs(shift), 1.0, atol=1e-5)


class TestHelpers:
    def test_tangent_basis_is_orthonormal(self):
        for d in ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]):
            B = tangent_basis(np.array(d))
            np.testing.assert_allclose(B @ B.T, np.eye(2), atol=1e-12)
            np.testing.assert_allclose(B @ np.array(d), 0.0, atol=1e-12)

    def test_axis_angle(self):
        axis, angle = axis_angle_deg(euler_rig_rotation(0.0, 0.0, 3.0))
        assert angle == pytest.approx(3.0)
        np.testing.assert_allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-12)
