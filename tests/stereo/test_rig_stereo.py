"""Stereo of real rigs (``stereo.rig_stereo.match_rig``): rectification, masks, original-frame outputs."""

import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.geometry.poses import euler_rig_rotation
from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import ddepth_ddisparity_px
from omnivo.io.calib import Calib, RigExtrinsics
from omnivo.io.sequence import SequenceWriter
from omnivo.stereo import load
from omnivo.stereo.rig_stereo import match_rig
from sphere_world import sphere_depth, sphere_image

H, W = 128, 256
R_TURNED = euler_rig_rotation(1.5, -2.0, 2.5)
T_OFF = np.array([0.015, -0.1989, -0.012])


@pytest.fixture(scope="module")
def sgbm():
    return load("sgbm")


@pytest.fixture(scope="module")
def turned_pair():
    return sphere_image(H, W, R_TURNED, T_OFF), sphere_image(H, W)


def _median_relative_error(result, truth):
    ok = result.valid & (np.abs(np.arange(H) - H / 2) < H / 3)[:, None]  # away from the poles
    return float(np.median(np.abs(result.depth[ok] - truth[ok]) / truth[ok])), ok.mean()


class TestMatchRig:
    def test_ideal_rig_is_the_plain_matcher(self, sgbm):
        top, bottom = sphere_image(H, W, np.eye(3), np.array([0.0, -0.2, 0.0])), sphere_image(H, W)
        rig = Rig(H, W, 0.2)
        a, b = match_rig(sgbm, top, bottom, rig), sgbm(top, bottom, rig.ideal)
        np.testing.assert_array_equal(a.depth, b.depth)
        assert a.disparity_rectified is None

    def test_rectified_depth_is_for_the_original_bottom_camera(self, sgbm, turned_pair):
        truth = sphere_depth(H, W)
        with_rig = match_rig(sgbm, *turned_pair, Rig(H, W, 0.2, None, R_TURNED, T_OFF))
        as_ideal = match_rig(sgbm, *turned_pair, Rig(H, W, 0.2))
        err_rig, coverage = _median_relative_error(with_rig, truth)
        err_ideal, _ = _median_relative_error(as_ideal, truth)
        assert err_rig < 0.03 and coverage > 0.5
        assert err_ideal > 2 * err_rig
        assert with_rig.disparity_rectified is not None and with_rig.disparity_rectified.shape == (H, W)

    def test_uncertainty_keeps_its_depth_meaning(self, sgbm, turned_pair):
        """σ_d in the original frame describes the same depth σ as the matcher's σ in the rectified one."""
        res = match_rig(sgbm, *turned_pair, Rig(H, W, 0.2, None, R_TURNED, T_OFF))
        sigma_r = np.abs(ddepth_ddisparity_px(res.disparity, 0.2)) * res.uncertainty
        ok = res.valid
        assert np.isfinite(sigma_r[ok]).all() and np.median(sigma_r[ok] / res.depth[ok]) < 0.2

    def test_masked_pixels_get_no_depth(self, sgbm, turned_pair):
        mask_bottom = np.ones((H, W), dtype=bool)
        mask_bottom[:, 40:80] = False
        mask_top = np.ones((H, W), dtype=bool)
        mask_top[:, 150:190] = False
        rig = Rig(H, W, 0.2, None, R_TURNED, T_OFF, mask_top=mask_top, mask_bottom=mask_bottom)
        res = match_rig(sgbm, *turned_pair, rig)
        free = match_rig(sgbm, *turned_pair, Rig(H, W, 0.2, None, R_TURNED, T_OFF))
        band = slice(H // 3, 2 * H // 3)
        assert not res.valid[band, 42:78].any() and free.valid[band, 42:78].mean() > 0.5
        assert res.valid[band, 155:185].mean() < 0.05 and free.valid[band, 155:185].mean() > 0.5
        assert res.valid[band, 100:140].mean() == pytest.approx(free.valid[band, 100:140].mean(), abs=0.02)


def test_omnivo_stereo_on_a_turned_rig(tmp_path, turned_pair):
    """`omnivo stereo` rectifies with calib.yaml's rig: block; depth is the original bottom camera's."""
    root = tmp_path / "seq"
    calib = Calib(0.2, rig=RigExtrinsics(R_TURNED.tolist(), T_OFF.tolist()))
    with SequenceWriter(root, calib) as writer:
        writer.add(*turned_pair)
    assert main(["stereo", str(root), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    frame = tmp_path / "out" / "000000"
    assert (frame / "disparity_rectified.npy").is_file() and not (frame / "disparity.npy").exists()
    depth, truth = np.load(frame / "depth.npy"), sphere_depth(H, W)
    ok = (depth > 0) & (np.abs(np.arange(H) - H / 2) < H / 3)[:, None]
    assert np.median(np.abs(depth[ok] - truth[ok]) / truth[ok]) < 0.03
