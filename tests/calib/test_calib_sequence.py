import dataclasses

import numpy as np
import pytest

from omnivo.calib.sequence import CalibrateConfig, calibrate_pairs, frame_indices, write_rig_block
from omnivo.geometry.poses import euler_rig_rotation, rotation_angle
from omnivo.geometry.rig_calibration import RigCalibrationError, direction_error_deg
from omnivo.io.calib import CALIB_FILE, Calib, load_calib, save_calib

from sphere_world import sphere_image

H, W = 128, 256
R_TURNED = euler_rig_rotation(0.8, -1.2, 1.5)
T_OFF = np.array([0.01, -0.1995, -0.012])
IDEAL = Calib(0.2, width=W, height=H)


@pytest.fixture(scope="module")
def turned_pairs():
    """Two frames of the sphere world from a rig with a turned and offset top camera."""
    moves = [np.zeros(3), np.array([0.3, 0.1, -0.2])]
    return [(sphere_image(H, W, R_TURNED, T_OFF + m), sphere_image(H, W, np.eye(3), m)) for m in moves]


class TestCalibratePairs:
    def test_recovers_the_turned_rig(self, turned_pairs):
        result = calibrate_pairs(turned_pairs, IDEAL)
        est = result.estimate
        assert np.degrees(rotation_angle(est.R_bottom_top.T @ R_TURNED)) < 0.03
        assert direction_error_deg(est.t_direction, T_OFF) < 0.5
        assert result.misalignment_before_px > 1.0 and result.misalignment_after_px < 0.05
        np.testing.assert_allclose(np.linalg.norm(result.extrinsics.t_bottom_top), 0.2)

    def test_rectify_and_match_again_beats_one_pass(self, turned_pairs):
        one = calibrate_pairs(turned_pairs, IDEAL, CalibrateConfig(iterations=1)).estimate
        three = calibrate_pairs(turned_pairs, IDEAL).estimate
        error = [np.degrees(rotation_angle(e.R_bottom_top.T @ R_TURNED)) for e in (one, three)]
        assert error[1] < error[0] / 2

    def test_blank_images_are_refused(self):
        blank = np.full((H, W, 3), 128, dtype=np.uint8)
        with pytest.raises(RigCalibrationError, match="too few matches"):
            calibrate_pairs([(blank, blank)], IDEAL)


class TestWriteRigBlock:
    def test_keeps_the_other_keys_and_a_backup(self, tmp_path, turned_pairs):
        calib = Calib(0.2, fps=30.0, name="rig", notes="two cameras")
        save_calib(tmp_path / CALIB_FILE, calib)
        before = (tmp_path / CALIB_FILE).read_text()
        result = calibrate_pairs(turned_pairs, dataclasses.replace(calib, width=W, height=H))
        backup = write_rig_block(tmp_path, dataclasses.replace(calib, width=W, height=H), result.extrinsics)
        assert backup.read_text() == before
        written = load_calib(tmp_path)
        assert dataclasses.replace(written, rig=None) == calib
        np.testing.assert_allclose(written.extrinsics()[0], result.estimate.R_bottom_top, atol=1e-12)


def test_frame_indices_spread_over_the_sequence():
    assert frame_indices(100, 5) == (0, 25, 50, 74, 99)
    assert frame_indices(3, 30) == (0, 1, 2)
