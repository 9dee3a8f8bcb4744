"""Masks (the rig's own body) in the odometry: no keypoints, no matches, no photometric pixels there."""

import numpy as np

from omnivo.geometry.erp import ray_to_pixel
from omnivo.geometry.poses import euler_rig_rotation, exp_so3, make_pose
from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import depth_to_disparity_px
from omnivo.stereo import StereoResult
from omnivo.vo.config import FlowConfig, MatchingConfig, PhotometricConfig
from omnivo.vo.flow import make_flow
from omnivo.vo.matching import CubemapMatcher
from omnivo.vo.photometric import PixelTables, mask_margin_px, prepare_frame, refine

from vo_scene import BoxRoom

H, W, B = 128, 256, 0.2
RIG = Rig(H, W, B)


def band_mask(lo: int, hi: int) -> np.ndarray:
    """Valid everywhere but the columns lo … hi − 1."""
    valid = np.ones((H, W), dtype=bool)
    valid[:, lo:hi] = False
    return valid


def erp_columns(rays):
    return ray_to_pixel(rays, W, H)[0]


def stereo_of(depth):
    valid = depth > 0
    return StereoResult(disparity=depth_to_disparity_px(np.where(valid, depth, 0.0), B).astype(np.float32),
                        depth=depth.astype(np.float32), uncertainty=np.where(valid, 0.05, np.inf).astype(np.float32),
                        valid=valid)


def test_no_keypoint_and_no_match_end_in_the_mask():
    room = BoxRoom(seed=3)
    T0 = make_pose(np.eye(3), [0.2, 0.3, -0.5])
    T1 = T0 @ make_pose(exp_so3(np.array([0.0, np.radians(8.0), 0.0])), [0.03, 0.0, 0.02])
    b0, b1 = room.render(T0, H, W)[0], room.render(T1, H, W)[0]
    valid = band_mask(100, 140)
    flow = make_flow(FlowConfig())
    free = CubemapMatcher(MatchingConfig(blur_sigma_px=0.0), H, W, None, flow)
    masked = CubemapMatcher(MatchingConfig(blur_sigma_px=0.0), H, W, None, flow, valid)
    kp_free, kp_masked = erp_columns(free.view(b0).kp_rays), erp_columns(masked.view(b0).kp_rays)
    # the mask is resampled onto the cube faces (nearest): its edge may move by up to a pixel
    inside = lambda u: (u > 100.5) & (u < 138.5)  # noqa: E731
    assert inside(kp_free).sum() > 10 and inside(kp_masked).sum() == 0
    m = masked.match(masked.view(b0), masked.view(b1))
    assert len(m) > 100 and not inside(erp_columns(m.rays_tgt)).any()
    # the yaw carries keypoints from beside the band into it: those matches are dropped
    assert inside(erp_columns(free.match(free.view(b0), free.view(b1)).rays_tgt)).sum() > 5


def test_photometric_pixels_avoid_the_mask():
    room = BoxRoom(seed=5)
    T_w0 = make_pose(euler_rig_rotation(1.0, -0.5, 10.0), np.array([0.2, 0.3, -0.5]))
    T_01 = make_pose(euler_rig_rotation(0.4, 0.3, 1.0), np.array([0.04, -0.01, 0.045]))
    img0, _, d0 = room.render(T_w0, H, W)
    img1, _, d1 = room.render(T_w0 @ T_01, H, W)
    cfg = PhotometricConfig()
    tables = PixelTables(H, W, None, cfg.max_abs_lat_deg, band_mask(100, 140), mask_margin_px(cfg.blur_sigma_px))
    ref = prepare_frame(img0, stereo_of(d0), RIG, cfg, tables=tables)
    cur = prepare_frame(img1, stereo_of(d1), RIG, cfg, tables=tables)
    u = erp_columns(ref.rays)
    margin = mask_margin_px(cfg.blur_sigma_px)
    assert len(u) > 300 and not ((u > 99.5 - margin) & (u < 139.5 + margin)).any()
    # masked target pixels are not used: painting the band white in the current image changes nothing
    painted = img1.copy()
    painted[:, 100:140] = 255
    cur_painted = prepare_frame(painted, stereo_of(d1), RIG, cfg, tables=tables)
    a, b = refine(ref, cur, T_01, cfg), refine(ref, cur_painted, T_01, cfg)
    assert a.success and b.success
    np.testing.assert_allclose(a.T_dst_src, b.T_dst_src, atol=1e-9)
