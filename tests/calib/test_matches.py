import numpy as np
import pytest

from omnivo.calib.matches import match_top_bottom, normalise_locally, side_face_projector
from omnivo.geometry.poses import euler_rig_rotation, rotation_angle
from omnivo.geometry.rig_calibration import calibrate_rig, epipolar_residuals

from sphere_world import sphere_image

H, W = 128, 256
PX_PER_RAD = H / np.pi


@pytest.fixture(scope="module")
def projector():
    return side_face_projector(H, W)


R_TURNED = euler_rig_rotation(0.8, -1.2, 1.5)
T_OFF = np.array([0.01, -0.1995, -0.012])


def _pair(R=np.eye(3), t=(0.0, -0.2, 0.0), gain=1.0):
    return sphere_image(H, W, R, np.array(t), gain), sphere_image(H, W)


class TestMatchTopBottom:
    def test_ideal_rig_matches_lie_on_their_columns(self, projector):
        top, bottom = _pair()
        rays_top, rays_bottom = match_top_bottom(top, bottom, projector)
        assert len(rays_top) > 500
        r = epipolar_residuals(np.eye(3), [0.0, -1.0, 0.0], rays_top, rays_bottom) * PX_PER_RAD
        assert np.median(np.abs(r)) < 0.05
        # the matches really moved by their disparity (top sees a point further down)
        assert np.median(rays_top[:, 1] - rays_bottom[:, 1]) > 0.01

    def test_camera_gain_does_not_shift_matches(self, projector):
        top, bottom = _pair(gain=0.85)
        rays_top, rays_bottom = match_top_bottom(top, bottom, projector)
        r = epipolar_residuals(np.eye(3), [0.0, -1.0, 0.0], rays_top, rays_bottom) * PX_PER_RAD
        assert abs(np.median(r)) < 0.02 and np.median(np.abs(r)) < 0.05

    def test_turned_rig_biases_one_pass_matching(self, projector):
        """Why calib.sequence rectifies and matches again: between a turned top view and the
        bottom view, translational flow is biased by a tenth of a degree."""
        rays_top, rays_bottom = match_top_bottom(*_pair(R_TURNED, T_OFF), projector)
        est = calibrate_rig(rays_top, rays_bottom)
        assert 0.03 < np.degrees(rotation_angle(est.R_bottom_top.T @ R_TURNED)) < 0.5

    def test_mask_removes_matches(self, projector):
        top, bottom = _pair()
        valid = np.ones((H, W), dtype=bool)
        valid[:, : W // 2] = False
        rays_top, rays_bottom = match_top_bottom(top, bottom, projector, valid_bottom=valid)
        lon = np.arctan2(rays_bottom[:, 0], rays_bottom[:, 2])
        assert len(lon) > 300 and lon.min() > -0.02  # left half (longitude < 0) masked


class TestNormaliseLocally:
    def test_gain_and_offset_invariant(self):
        grey = sphere_image(64, 128)[..., 0].astype(np.float32)
        a = normalise_locally(grey, 6.0).astype(int)
        b = normalise_locally(0.8 * grey + 20, 6.0).astype(int)
        assert np.abs(a - b).max() <= 6
        assert a.std() > 20
