import numpy as np
import pytest

from omnivo.geometry.poses import euler_rig_rotation
from omnivo.geometry.rig import Rig, RigGeometry

H, W = 32, 64
R = euler_rig_rotation(2.0, -1.0, 3.0)
T = np.array([0.01, -0.1997, 0.0])


class TestRig:
    def test_ideal_by_default(self):
        rig = Rig(H, W, 0.2)
        R0, t0 = rig.extrinsics
        assert rig.is_ideal and rig.rectifier is None and not rig.has_masks
        np.testing.assert_array_equal(R0, np.eye(3))
        np.testing.assert_array_equal(t0, [0.0, -0.2, 0.0])
        assert rig.ideal == RigGeometry(H, W, None, 0.2)
        top, bottom = np.zeros((H, W, 3), np.uint8), np.ones((H, W, 3), np.uint8)
        assert all(a is b for a, b in zip(rig.rectify_pair(top, bottom), (top, bottom)))

    def test_explicit_ideal_extrinsics_are_ideal(self):
        assert Rig(H, W, 0.2, None, np.eye(3), [0.0, -0.2, 0.0]).is_ideal

    def test_turned_rig_rectifies(self):
        rig = Rig(H, W, 0.2, None, R, T)
        assert not rig.is_ideal and rig.rectifier is not None and rig.rectifier is rig.rectifier  # built once
        assert rig.ideal.baseline == 0.2 and rig.ideal.fov_deg is None

    def test_unrectify_depth_carries_values(self):
        rig = Rig(H, W, 0.2, None, R, T)
        depth = np.full((H, W), 2.5, np.float32)
        out = rig.unrectify_depth(depth)
        assert out.shape == (H, W) and np.allclose(out[rig.rectifier.valid_unrectified["bottom"]], 2.5)

    def test_masks_carry_into_the_rectified_images(self):
        mask = np.ones((H, W), dtype=bool)
        mask[:, :8] = False
        rig = Rig(H, W, 0.2, None, R, T, mask_bottom=mask)
        valid = rig.rectified_valid
        assert valid["top"].all() and 0.8 < valid["bottom"].mean() < 0.95
        assert Rig(H, W, 0.2, mask_bottom=mask).rectified_valid["bottom"] is not None

    def test_mask_of_the_wrong_size(self):
        with pytest.raises(ValueError, match="mask_top has shape"):
            Rig(H, W, 0.2, mask_top=np.ones((H, W + 1), dtype=bool))
