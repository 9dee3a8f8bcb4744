import numpy as np
import pytest

import omnivo.stereo
from omnivo.errors import InputError, SequenceError
from omnivo.geometry.spherical_stereo import disparity_px_to_depth
from omnivo.io.calib import Calib
from omnivo.io.sequence import Frame
from omnivo.geometry.rig import Rig
from omnivo.stereo import frame_stereo
from omnivo.stereo.gt_depth import GroundTruthDepth


def frame(depth):
    img = np.zeros((32, 64, 3), np.uint8)
    return Frame(index=0, name="000000", timestamp=0.0, top=img, bottom=img, depth_gt=depth)


class TestGroundTruthDepth:
    def test_registered_and_returns_the_depth(self):
        matcher = omnivo.stereo.load("gt", uncertainty_px=0.2)
        assert isinstance(matcher, GroundTruthDepth) and "gt" in omnivo.stereo.available()
        depth = np.full((32, 64), 3.0, np.float32)
        depth[5, 7] = 0.0
        res = frame_stereo(matcher, frame(depth), Rig(32, 64, 0.2))
        assert res.valid.sum() == depth.size - 1 and not res.valid[5, 7]
        np.testing.assert_allclose(res.depth[res.valid], 3.0)
        np.testing.assert_allclose(disparity_px_to_depth(res.disparity, 0.2)[res.valid], 3.0, rtol=1e-4)
        assert np.all(res.uncertainty[res.valid] == np.float32(0.2)) and np.isinf(res.uncertainty[5, 7])

    def test_needs_the_frame_and_its_depth(self):
        matcher = GroundTruthDepth()
        img = np.zeros((32, 64, 3), np.uint8)
        with pytest.raises(InputError, match="needs the frame"):
            matcher(img, img, Calib(baseline=0.2))
        with pytest.raises(SequenceError, match="ground-truth depth"):
            matcher.from_frame(frame(None), Calib(baseline=0.2))
