"""The constant-velocity motion model and its gate (no images: poses only)."""

import numpy as np
import pytest

from omnivo.geometry.poses import exp_so3, make_pose
from omnivo.vo.config import KeyframeConfig, TrackingConfig
from omnivo.vo.motion_model import CV_GATE_FACTOR, MotionModel


def step(dx: float, yaw_deg: float = 0.0) -> np.ndarray:
    return make_pose(exp_so3(np.array([0.0, np.radians(yaw_deg), 0.0])), np.array([dx, 0.0, 0.0]))


@pytest.fixture
def model():
    return MotionModel(TrackingConfig(gate_translation_m=0.1, gate_rotation_deg=3.0),
                       KeyframeConfig(max_translation_m=0.5, max_rotation_deg=15.0))


def test_unknown_velocity_predicts_the_last_pose_with_no_gate(model):
    np.testing.assert_array_equal(model.predict(), np.eye(4))
    assert model.gate_scale() == np.inf
    model.update(step(0.3), tracked=False)  # a lost frame: the pose moves, the velocity stays unknown
    np.testing.assert_allclose(model.predict(), step(0.3))
    assert model.gate_scale() == np.inf


def test_constant_velocity_and_a_gate_that_widens_after_losses(model):
    model.update(step(0.1, 2.0), tracked=True)
    model.update(step(0.1, 2.0) @ step(0.1, 2.0), tracked=True)
    np.testing.assert_allclose(model.predict(), step(0.1, 2.0) @ step(0.1, 2.0) @ step(0.1, 2.0), atol=1e-12)
    assert model.gate_scale() == CV_GATE_FACTOR
    model.update(model.predict(), tracked=False)
    model.update(model.predict(), tracked=False)
    assert model.gate_scale() == 3 * CV_GATE_FACTOR
    np.testing.assert_allclose(model.velocity, step(0.1, 2.0), atol=1e-12)  # a lost frame keeps the velocity


def test_an_implausible_step_makes_the_velocity_unknown(model):
    model.update(step(0.6), tracked=True)  # more than a keyframe's translation (0.5 m) in one frame
    assert not model.velocity_known and model.gate_scale() == np.inf
    np.testing.assert_allclose(model.predict(), step(0.6))
    model.update(step(0.6) @ step(0.1, 16.0), tracked=True)  # more than 15 degrees
    assert not model.velocity_known
    model.update(step(0.6) @ step(0.1, 16.0) @ step(0.2, 10.0), tracked=True)
    assert model.velocity_known and model.gate_scale() == CV_GATE_FACTOR


def test_gate_rejection_in_metres_and_degrees_times_the_scale(model):
    pred = step(0.2)
    assert model.gate_rejection(pred, pred @ step(0.09), 1.0) == ""
    assert model.gate_rejection(pred, pred @ step(0.15), 1.0) == "0.15 m / 0.0 deg away from the predicted motion"
    assert model.gate_rejection(pred, pred @ step(0.15), 2.0) == ""
    assert model.gate_rejection(pred, pred @ step(0.0, 4.0), 1.0) == "0.00 m / 4.0 deg away from the predicted motion"
    assert model.gate_rejection(pred, pred @ step(0.0, 4.0), CV_GATE_FACTOR) == ""
