"""Cubemap flow matching on a rendered pair, checked against ground-truth depth and pose."""

import cv2
import numpy as np
import pytest

from omnivo.geometry.cubemap import NUM_FACES, ray_to_face_pixel
from omnivo.geometry.poses import exp_so3, invert, make_pose, transform_points
from omnivo.vo.config import FlowConfig, MatchingConfig
from omnivo.vo.flow import make_flow
from omnivo.vo.matching import GREY_SCALE, CubemapMatcher, auto_face_size

from vo_scene import BoxRoom

H, W = 128, 256
ERP_PX_DEG = 360.0 / W
SHARP = MatchingConfig(blur_sigma_px=0.0)
"""The ray-cast room has no sensor noise: no smoothing, so the matches can be checked to 0.15 px."""


@pytest.fixture(scope="module")
def pair():
    room = BoxRoom(half_size=(4.0, 1.5, 5.0), seed=3)
    T0 = make_pose(np.eye(3), [0.2, 0.3, -0.5])
    # yaw 6° + translation: many matches move from one face's core into its neighbour's
    T1 = T0 @ make_pose(exp_so3(np.array([0.01, np.radians(6.0), 0.0])), [0.06, 0.01, 0.04])
    b0, _, _ = room.render(T0, H, W)
    b1, _, _ = room.render(T1, H, W)
    return room, T0, T1, b0, b1


def true_target_rays(room, T0, T1, rays_ref):
    depth = room.intersect(T0[:3, 3], rays_ref @ T0[:3, :3].T)
    p1 = transform_points(invert(T1) @ T0, rays_ref * depth[:, None])
    return p1 / np.linalg.norm(p1, axis=1, keepdims=True)


def angle_px(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1))) / ERP_PX_DEG


class TestAutoFaceSize:
    def test_centre_pixel_matches_erp_resolution(self):
        n = auto_face_size(512, 90.0)
        assert n == round(512 / np.pi)
        assert auto_face_size(512, 110.0) > n


class TestKeypoints:
    def test_every_face_contributes_inside_its_core(self, pair):
        _, _, _, b0, _ = pair
        m = CubemapMatcher(MatchingConfig(grid_cells=6, blur_sigma_px=0.0), H, W, None, make_flow(FlowConfig()))
        v = m.view(b0)
        assert set(np.unique(v.kp_face)) == set(range(NUM_FACES))
        assert v.num_keypoints > 0.9 * NUM_FACES * 36
        face, _, _, _ = ray_to_face_pixel(v.kp_rays, m.cube)  # the most aligned face of each keypoint ray
        np.testing.assert_array_equal(face, v.kp_face)
        np.testing.assert_allclose(np.linalg.norm(v.kp_rays, axis=1), 1.0)


    def test_scores_on_the_grid_window_equal_the_whole_face_scores(self, pair):
        m = CubemapMatcher(SHARP, H, W, None, make_flow(FlowConfig()))
        faces = m.grey_faces(pair[3])
        face, xy = m.keypoints(faces)
        whole = np.stack([cv2.cornerMinEigenVal(f.astype(np.float32) * GREY_SCALE, SHARP.corner_block_size)
                          for f in faces])
        g, c, lo = SHARP.grid_cells, m._cell, m._core.start
        cells = whole[:, lo:lo + g * c, lo:lo + g * c].reshape(NUM_FACES, g, c, g, c)
        best = cells.transpose(0, 1, 3, 2, 4).reshape(NUM_FACES, g, g, c * c).argmax(-1)
        gy, gx = (xy[:, 1].astype(int) - lo) // c, (xy[:, 0].astype(int) - lo) // c
        b = best[face, gy, gx]
        np.testing.assert_array_equal(xy, np.stack([lo + gx * c + b % c, lo + gy * c + b // c], -1))
        assert len(face) > 0.9 * NUM_FACES * g * g


class TestFlowResolution:
    def test_large_flow_faces_are_halved_and_dis_keeps_its_resolution(self):
        flow = make_flow(FlowConfig())
        full = CubemapMatcher(MatchingConfig(flow_max_size=0), H, W, None, flow)
        capped = CubemapMatcher(MatchingConfig(flow_max_size=full._flow_size // 2), H, W, None, flow)
        assert capped._flow_size == round(full.face_size * 0.25)
        assert capped.flow.coarser_levels == flow.coarser_levels - 1
        assert full.flow is flow

    def test_halved_flow_matches_as_well(self, pair):
        room, T0, T1, b0, b1 = pair
        m = CubemapMatcher(MatchingConfig(blur_sigma_px=0.0, flow_max_size=24), H, W, None, make_flow(FlowConfig()))
        v0 = m.view(b0)
        res = m.match(v0, m.view(b1))
        assert len(res) > 0.8 * v0.num_keypoints
        err = angle_px(res.rays_tgt, true_target_rays(room, T0, T1, res.rays_ref))
        assert np.median(err) < 0.15 and np.percentile(err, 95) < 0.6


class TestMatch:
    def test_matches_are_correct_also_across_face_borders(self, pair):
        room, T0, T1, b0, b1 = pair
        m = CubemapMatcher(SHARP, H, W, None, make_flow(FlowConfig()))
        v0, v1 = m.view(b0), m.view(b1)
        res = m.match(v0, v1)
        assert len(res) > 0.8 * v0.num_keypoints
        assert res.keypoints == v0.num_keypoints
        assert len(res) + res.dropped_border + res.fb_rejected == res.keypoints
        err = angle_px(res.rays_tgt, true_target_rays(room, T0, T1, res.rays_ref))
        assert np.median(err) < 0.15 and np.percentile(err, 95) < 0.6
        crossed = ray_to_face_pixel(res.rays_tgt, m.cube)[0] != res.face
        assert crossed.sum() >= 10  # end points beyond the keypoint face's core, on the overlap
        assert np.percentile(err[crossed], 90) < 0.6

    def test_leaving_the_face_is_counted_not_hidden(self, pair):
        room, T0, _, b0, _ = pair
        T2 = T0 @ make_pose(exp_so3(np.array([0.0, np.radians(8.0), 0.0])), [0.0, 0.0, 0.0])
        b2, _, _ = room.render(T2, H, W)
        m = CubemapMatcher(MatchingConfig(face_fov_deg=100.0, blur_sigma_px=0.0), H, W, None, make_flow(FlowConfig()))
        v0 = m.view(b0)
        res = m.match(v0, m.view(b2))
        truth = true_target_rays(room, T0, T2, v0.kp_rays)
        leaves = ~ray_to_face_pixel(truth, m.cube, face=v0.kp_face)[3]  # true end point off the face
        assert leaves.sum() >= 8
        # those are re-tracked on the neighbouring face, and correct there
        assert (np.isin(np.nonzero(leaves)[0], res.index)).sum() >= 0.7 * leaves.sum()
        assert res.reprojected >= 0.7 * leaves.sum()
        err = angle_px(res.rays_tgt, truth[res.index])
        assert np.percentile(err[leaves[res.index]], 90) < 0.6
        assert len(res) + res.dropped_border + res.fb_rejected == res.keypoints

    def test_no_keypoints_no_matches(self, pair):
        m = CubemapMatcher(MatchingConfig(), H, W, None, make_flow(FlowConfig()))
        black = m.view(np.zeros((H, W, 3), np.uint8))
        assert black.num_keypoints == 0
        assert len(m.match(black, m.view(pair[3]))) == 0
