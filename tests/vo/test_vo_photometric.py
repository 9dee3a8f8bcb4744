import math

import numpy as np
import pytest

from omnivo.geometry.erp import ray_to_pixel
from omnivo.geometry.poses import euler_rig_rotation, invert, make_pose, rotation_angle
from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import depth_to_disparity_px
from omnivo.stereo import StereoResult
from omnivo.vo.config import PhotometricConfig
from omnivo.vo.photometric import PixelTables, _best_per_cell, image_stack, prepare_frame, refine

from vo_scene import BoxRoom

H, W, B = 256, 512, 0.2
RIG = Rig(H, W, B)


def stereo_of(depth, sigma_px=0.05):
    valid = depth > 0
    disp = depth_to_disparity_px(np.where(valid, depth, 0.0), B)
    return StereoResult(disparity=disp.astype(np.float32), depth=depth.astype(np.float32),
                        uncertainty=np.where(valid, sigma_px, np.inf).astype(np.float32), valid=valid)


def pose_error(T_est, T_true):
    D = invert(T_true) @ T_est
    return float(np.linalg.norm(D[:3, 3])), math.degrees(float(rotation_angle(D[:3, :3])))


@pytest.fixture(scope="module")
def room_pair():
    """A textured box room seen from two poses 6 cm and 1.2° apart; exact depth."""
    room = BoxRoom(seed=5)
    T_w0 = make_pose(euler_rig_rotation(1.0, -0.5, 10.0), np.array([0.2, 0.3, -0.5]))
    T_01 = make_pose(euler_rig_rotation(0.4, 0.3, 1.0), np.array([0.04, -0.01, 0.045]))
    img0, _, d0 = room.render(T_w0, H, W)
    img1, _, d1 = room.render(T_w0 @ T_01, H, W)
    return img0, d0, img1, d1, T_01


class TestImageStack:
    def test_gradients_of_a_ramp_and_the_seam(self):
        u = np.arange(W, dtype=np.float64)
        grey = np.tile(np.round(u / 4.0), (H, 1)).astype(np.uint8)   # slope ¼ grey level per column
        s = image_stack(grey, 0.0, wrap=True)
        assert s.shape == (H, W, 3) and s.dtype == np.float32
        np.testing.assert_allclose(s[:, 8:-8, 1].mean(), 0.25, atol=0.01)
        np.testing.assert_allclose(s[..., 2], 0.0)
        # the full sphere wraps: column 0's left neighbour is column W - 1 (a step down of 128)
        assert s[0, 0, 1] == pytest.approx(0.5 * (grey[0, 1] - float(grey[0, -1])))
        assert image_stack(grey, 0.0, wrap=False)[0, 0, 1] == pytest.approx(float(grey[0, 1]) - grey[0, 0])


class TestSelection:
    def test_one_pixel_per_cell_strongest_gradient(self):
        score = np.zeros((12, 12))
        score[1, 2], score[4, 4], score[7, 11] = 1.0, 2.0, 3.0
        rows, cols = _best_per_cell(score, 6)
        assert sorted(zip(rows.tolist(), cols.tolist())) == [(4, 4), (7, 11)]

    def test_pixels_avoid_depth_edges_and_poles(self, room_pair):
        img0, d0, *_ = room_pair
        depth = d0.copy()
        depth[:, W // 2:] *= 2.0     # an occluding edge at the centre column
        cfg = PhotometricConfig()
        f = prepare_frame(img0, stereo_of(depth), RIG, cfg)
        u, v = ray_to_pixel(f.rays, W, H)
        assert f.num_points > 1000
        assert np.all(np.abs(u - (W // 2 - 0.5)) > 1.0)
        lat = np.degrees(np.arcsin(f.rays[:, 1]))
        assert np.abs(lat).max() <= cfg.max_abs_lat_deg
        np.testing.assert_allclose(np.linalg.norm(f.points, axis=1),
                                   depth[np.rint(v).astype(int), np.rint(u).astype(int)], rtol=1e-5)

    def test_at_most_max_points_the_strongest(self, room_pair):
        img0, d0, *_ = room_pair

        def pixels_and_gradients(f):
            u, v = ray_to_pixel(f.rays, W, H)
            r, c = np.rint(v).astype(int), np.rint(u).astype(int)
            return r * W + c, np.hypot(f.stack[r, c, 1], f.stack[r, c, 2])

        full = prepare_frame(img0, stereo_of(d0), RIG, PhotometricConfig(max_points=0))
        capped = prepare_frame(img0, stereo_of(d0), RIG, PhotometricConfig(max_points=300))
        assert full.num_points > 600 and capped.num_points == 300
        pix_full, grad_full = pixels_and_gradients(full)
        pix_capped, grad_capped = pixels_and_gradients(capped)
        kept = np.isin(pix_full, pix_capped)
        assert kept.sum() == 300                       # a subset of the cells' best pixels …
        assert grad_capped.min() >= grad_full[~kept].max() - 1e-4   # … with the strongest gradients

    def test_tables_are_optional(self, room_pair):
        img0, d0, *_ = room_pair
        cfg = PhotometricConfig()
        a = prepare_frame(img0, stereo_of(d0), RIG, cfg)
        b = prepare_frame(img0, stereo_of(d0), RIG, cfg, tables=PixelTables(H, W, None, cfg.max_abs_lat_deg))
        np.testing.assert_array_equal(a.points, b.points)


class TestRefine:
    def frames(self, room_pair, gain=1.0, bias=0.0):
        img0, d0, img1, d1, T_01 = room_pair
        img1 = np.clip(gain * img1.astype(np.float64) + bias, 0, 255).astype(np.uint8)
        cfg = PhotometricConfig()
        return prepare_frame(img0, stereo_of(d0), RIG, cfg), prepare_frame(img1, stereo_of(d1), RIG, cfg), T_01

    def perturbed(self, T):
        return T @ make_pose(euler_rig_rotation(0.2, -0.2, 0.3), np.array([0.01, -0.006, 0.008]))

    def test_recovers_a_known_motion_from_a_perturbed_start(self, room_pair):
        ref, cur, T_01 = self.frames(room_pair)
        T_init = self.perturbed(T_01)
        assert pose_error(T_init, T_01)[0] > 0.01
        r = refine(ref, cur, T_init, PhotometricConfig())
        assert r.success, r.reason
        dt, dr = pose_error(r.T_dst_src, T_01)
        assert dt < 0.5e-3 and dr < 0.01
        assert r.num_points > 1000
        assert abs(r.gain - 1.0) < 0.02
        sig = np.sqrt(np.diag(r.covariance))
        assert np.all(sig[:3] < math.radians(0.01)) and np.all(sig[3:] < 1e-3)

    def test_brightness_change_is_absorbed(self, room_pair):
        ref, cur, T_01 = self.frames(room_pair, gain=0.85, bias=12.0)
        r = refine(ref, cur, self.perturbed(T_01), PhotometricConfig())
        assert r.success
        assert r.gain == pytest.approx(0.85, abs=0.02) and r.bias == pytest.approx(12.0, abs=3.0)
        dt, dr = pose_error(r.T_dst_src, T_01)
        assert dt < 0.5e-3 and dr < 0.01

    def test_a_prior_is_fused(self, room_pair):
        ref, cur, T_01 = self.frames(room_pair)
        alone = refine(ref, cur, T_01, PhotometricConfig())
        prior = alone.covariance.copy()
        fused = refine(ref, cur, T_01, PhotometricConfig(), prior_covariance=prior)
        # two equal, independent measurements: the fused covariance is half of either
        np.testing.assert_allclose(fused.covariance, 0.5 * prior, rtol=0.05, atol=0.01 * np.abs(prior).max())
        # a very tight prior pins the pose to the start
        T_start = self.perturbed(T_01)
        pinned = refine(ref, cur, T_start, PhotometricConfig(), prior_covariance=np.eye(6) * 1e-14)
        assert pose_error(pinned.T_dst_src, T_start)[0] < 1e-5

    def test_a_start_too_far_away_is_refused(self, room_pair):
        ref, cur, T_01 = self.frames(room_pair)
        cfg = PhotometricConfig(max_correction_m=0.002)
        r = refine(ref, cur, self.perturbed(T_01), cfg)
        assert not r.success and "moved" in r.reason
        np.testing.assert_array_equal(r.T_dst_src, self.perturbed(T_01))

    def test_too_few_pixels_is_a_failure_not_an_error(self, room_pair):
        ref, cur, T_01 = self.frames(room_pair)
        r = refine(ref, cur, T_01, PhotometricConfig(min_points=10 ** 6))
        assert not r.success and "pixels" in r.reason
