import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.poses import (
    adjoint,
    compose,
    euler_rig_rotation,
    exp_so3,
    invert,
    log_so3,
    make_pose,
    opencv_to_opengl_camera,
    pose_from_quat,
    pose_to_quat,
    relative,
    retract,
    rotation_angle,
    skew,
    transform_points,
)

from .synthetic import FEW_EXAMPLES

seeds = st.integers(0, 2 ** 16)


def _random_poses(seed, n=5):
    rng = np.random.default_rng(seed)
    omega = rng.normal(size=(n, 3))
    omega *= rng.uniform(0, 3.0, (n, 1)) / np.linalg.norm(omega, axis=1, keepdims=True)   # angles < π
    return make_pose(exp_so3(omega), rng.normal(size=(n, 3)) * 5)


class TestMakePose:
    def test_layout(self):
        T = make_pose(np.eye(3) * 2, [1.0, 2.0, 3.0])
        np.testing.assert_array_equal(T, [[2, 0, 0, 1], [0, 2, 0, 2], [0, 0, 2, 3], [0, 0, 0, 1]])

    def test_broadcasts(self):
        assert make_pose(np.eye(3), np.zeros((4, 3))).shape == (4, 4, 4)


class TestInvert:
    @FEW_EXAMPLES
    @given(seed=seeds)
    def test_round_trip_and_identity(self, seed):
        T = _random_poses(seed)
        np.testing.assert_allclose(invert(invert(T)), T, atol=1e-12)
        np.testing.assert_allclose(T @ invert(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-12)

    def test_known_value(self):
        T = make_pose(exp_so3([0.0, 0.0, math.pi / 2]), [1.0, 0.0, 0.0])   # x → y, then +1 x
        np.testing.assert_allclose(invert(T) @ [1.0, 1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0], atol=1e-15)


class TestCompose:
    @FEW_EXAMPLES
    @given(seed=seeds)
    def test_associative_and_matches_matmul(self, seed):
        a, b, c = _random_poses(seed, 3)
        np.testing.assert_allclose(compose(a, b, c), a @ b @ c, atol=1e-12)
        np.testing.assert_allclose(compose(compose(a, b), c), compose(a, compose(b, c)), atol=1e-12)


class TestRelative:
    @FEW_EXAMPLES
    @given(seed=seeds)
    def test_chains(self, seed):
        T_w_a, T_w_b = _random_poses(seed, 2)
        T_a_b = relative(T_w_a, T_w_b)
        np.testing.assert_allclose(T_w_a @ T_a_b, T_w_b, atol=1e-12)


class TestTransformPoints:
    def test_matches_homogeneous_product(self):
        T = _random_poses(1, 2)
        p = np.random.default_rng(2).normal(size=(2, 7, 3))
        expected = np.einsum("bij,bnj->bni", T, np.concatenate([p, np.ones((2, 7, 1))], -1))[..., :3]
        np.testing.assert_allclose(transform_points(T, p), expected, atol=1e-12)

    def test_single_transform(self):
        T = make_pose(np.eye(3), [0.0, -0.3, 0.0])
        np.testing.assert_allclose(transform_points(T, np.zeros((1, 3))), [[0.0, -0.3, 0.0]])


class TestQuaternions:
    @FEW_EXAMPLES
    @given(seed=seeds)
    def test_round_trip(self, seed):
        T = _random_poses(seed)
        t, q = pose_to_quat(T)
        assert (q[:, 3] >= 0).all()
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(pose_from_quat(t, q), T, atol=1e-12)

    def test_hamilton_xyzw_known_value(self):
        s = math.sqrt(0.5)
        T = pose_from_quat([1.0, 2.0, 3.0], [0.0, 0.0, s, s])          # 90° about +z
        np.testing.assert_allclose(T[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 3.0])

    def test_negative_w_is_flipped(self):
        _, q = pose_to_quat(pose_from_quat(np.zeros(3), [0.1, 0.2, 0.3, -0.927]))
        assert q[3] > 0


class TestSo3:
    @FEW_EXAMPLES
    @given(seed=seeds)
    def test_exp_log_round_trip_and_angle(self, seed):
        R = _random_poses(seed)[:, :3, :3]
        omega = log_so3(R)
        np.testing.assert_allclose(exp_so3(omega), R, atol=1e-12)
        np.testing.assert_allclose(rotation_angle(R), np.linalg.norm(omega, axis=1), atol=1e-7)

    def test_known_values(self):
        np.testing.assert_allclose(exp_so3([math.pi / 2, 0.0, 0.0]) @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
        assert rotation_angle(np.eye(3)) == pytest.approx(0.0)
        assert rotation_angle(np.diag([1.0, -1.0, -1.0])) == pytest.approx(math.pi)


class TestRetract:
    def test_is_composition_with_the_step(self):
        rng = np.random.default_rng(4)
        T = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
        delta = rng.normal(size=6) * 0.1
        np.testing.assert_allclose(retract(T, delta), T @ make_pose(exp_so3(delta[:3]), delta[3:]), atol=1e-12)
        np.testing.assert_allclose(retract(T, np.zeros(6)), T, atol=1e-15)

    @pytest.mark.parametrize("angle", [1e-12, 1e-7, 1e-3, 1.0, 3.0])
    def test_rotation_step_agrees_with_exp_so3_at_every_angle(self, angle):
        axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
        delta = np.r_[angle * axis, 0.1, 0.2, 0.3]
        np.testing.assert_allclose(retract(np.eye(4), delta)[:3, :3], exp_so3(delta[:3]), atol=1e-15)
        np.testing.assert_array_equal(retract(np.eye(4), delta)[3], [0.0, 0.0, 0.0, 1.0])


class TestAdjoint:
    @given(seeds)
    def test_moves_a_small_right_step_to_the_left(self, seed):
        """T · Exp(δ) · T⁻¹ = Exp(Ad(T) δ), to first order in a small δ."""
        T = _random_poses(seed, 1)[0]
        delta = np.random.default_rng(seed).normal(size=6) * 1e-6
        D = T @ retract(np.eye(4), delta) @ invert(T)
        np.testing.assert_allclose(np.r_[log_so3(D[:3, :3]), D[:3, 3]], adjoint(T) @ delta, atol=1e-10)

    def test_of_the_identity_and_of_the_inverse(self):
        T = _random_poses(7, 3)
        np.testing.assert_allclose(adjoint(np.eye(4)), np.eye(6))
        np.testing.assert_allclose(adjoint(invert(T)) @ adjoint(T), np.broadcast_to(np.eye(6), (3, 6, 6)), atol=1e-9)


class TestSkew:
    def test_is_the_cross_product_batched(self):
        rng = np.random.default_rng(3)
        a, b = rng.normal(size=(2, 4, 5, 3))
        np.testing.assert_allclose(np.einsum("...ij,...j->...i", skew(a), b), np.cross(a, b), atol=1e-12)
        np.testing.assert_allclose(skew(a), -np.swapaxes(skew(a), -1, -2))


class TestEulerRigRotation:
    def test_yaw_turns_forward_to_the_right(self):
        # y is down: a positive yaw about +y turns +z towards +x (the ERP longitude direction)
        np.testing.assert_allclose(euler_rig_rotation(0, 0, 90) @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-15)

    def test_composition_order(self):
        roll, pitch, yaw = 10.0, -20.0, 35.0
        Rz = exp_so3([0.0, 0.0, math.radians(roll)])
        Rx = exp_so3([math.radians(pitch), 0.0, 0.0])
        Ry = exp_so3([0.0, math.radians(yaw), 0.0])
        np.testing.assert_allclose(euler_rig_rotation(roll, pitch, yaw), Ry @ Rx @ Rz, atol=1e-15)


class TestOpencvToOpenglCamera:
    def test_identity_known_value(self):
        np.testing.assert_array_equal(opencv_to_opengl_camera(np.eye(4)), np.diag([1.0, -1.0, -1.0, 1.0]))

    @given(seeds)
    def test_own_inverse_and_batched(self, seed):
        T = _random_poses(seed)
        np.testing.assert_allclose(opencv_to_opengl_camera(opencv_to_opengl_camera(T)), T, atol=1e-12)
        np.testing.assert_allclose(opencv_to_opengl_camera(T)[2], opencv_to_opengl_camera(T[2]), atol=1e-12)

    @given(seeds)
    def test_centre_kept_and_proper_rotation(self, seed):
        T_gl = opencv_to_opengl_camera(_random_poses(seed))
        np.testing.assert_allclose(T_gl[:, :3, 3], _random_poses(seed)[:, :3, 3], atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(T_gl[:, :3, :3]), 1.0, atol=1e-9)

    @given(seeds)
    def test_axes_convention(self, seed):
        """A world point 2 m in front of and 1 m below an OpenCV camera (z forward, y down) is at
        OpenGL camera coordinates (0, −1, −2): looking along −z, y up."""
        T_cv = _random_poses(seed, n=1)[0]
        p_world = transform_points(T_cv, np.array([[0.0, 1.0, 2.0]]))
        p_gl = transform_points(invert(opencv_to_opengl_camera(T_cv)), p_world)
        np.testing.assert_allclose(p_gl, [[0.0, -1.0, -2.0]], atol=1e-9)

    @given(seeds)
    def test_relative_poses_conjugated(self, seed):
        """Relative poses between two cameras change only by the axis flip on both sides."""
        T = _random_poses(seed, n=2)
        rel_gl = relative(*opencv_to_opengl_camera(T))
        flip = np.diag([1.0, -1.0, -1.0, 1.0])
        np.testing.assert_allclose(flip @ rel_gl @ flip, relative(T[0], T[1]), atol=1e-9)
