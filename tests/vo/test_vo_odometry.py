"""The streaming tracker on short rendered sequences with ground-truth depth (the ``gt`` oracle)."""

import numpy as np
import pytest

from omnivo.geometry.poses import invert, relative, rotation_angle
from omnivo.geometry.rig import Rig
from omnivo.stereo.gt_depth import GroundTruthDepth
from omnivo.vo.config import AlignmentConfig, KeyframeConfig, OdometryConfig, PhotometricConfig
from omnivo.vo.odometry import FrameStatus, Odometry

from vo_scene import BoxRoom, render_frames, smooth_trajectory

pytestmark = pytest.mark.slow  # end to end: the tracker on rendered sequences (skipped by `pytest -m "not slow"`)

H, W, N = 128, 256, 30
BLACK = (12, 13, 14)
RIG = Rig(H, W, 0.2)


def rpe(est, gt, pairs=None):
    """(RTE m, RRE deg) RMSE over consecutive frame pairs; ``gt`` in its own world."""
    gtw = invert(gt[0]) @ gt
    pairs = range(len(est) - 1) if pairs is None else pairs
    E = [invert(relative(gtw[i], gtw[i + 1])) @ relative(est[i], est[i + 1]) for i in pairs]
    rte = np.sqrt(np.mean([e[:3, 3] @ e[:3, 3] for e in E]))
    rre = np.degrees(np.sqrt(np.mean([rotation_angle(e[:3, :3]) ** 2 for e in E])))
    return rte, rre


def position_error(est, gt):
    return float(np.mean(np.linalg.norm(est[:, :3, 3] - (invert(gt[0]) @ gt)[:, :3, 3], axis=1)))


def track(frames, cfg=None):
    vo = Odometry(cfg or OdometryConfig(), GroundTruthDepth(), RIG)
    results = [vo.track(f) for f in frames]
    return results, vo.finish()


@pytest.fixture(scope="module")
def room():
    return BoxRoom(half_size=(4.0, 1.5, 5.0))


@pytest.fixture(scope="module")
def sequence(room):
    gt = smooth_trajectory(N, speed=0.03)
    return gt, render_frames(room, gt, H, W)


@pytest.fixture(scope="module")
def tracked(sequence):
    return track(sequence[1])


class TestOdometryWithGroundTruthDepth:
    def test_relative_errors_are_small(self, sequence, tracked):
        gt, _ = sequence
        results, run = tracked
        assert [r.status for r in results] == [FrameStatus.INIT] + [FrameStatus.TRACKED] * (N - 1)
        rte, rre = rpe(run.poses, gt)
        assert rte < 0.0015 and rre < 0.06, (rte, rre)
        assert position_error(run.poses, gt) < 0.01
        np.testing.assert_allclose(run.poses[0], np.eye(4), atol=1e-6)  # world = first camera

    def test_pose_graph_is_no_worse_than_chained_odometry(self, sequence, tracked):
        gt, frames = sequence
        chain_cfg = OdometryConfig(keyframes=KeyframeConfig(min_inlier_ratio=2.0, extra_edges=0,
                                                            consecutive_edge=False))  # every frame a keyframe
        _, chain = track(frames, chain_cfg)
        assert len(chain.keyframes) == N and chain.num_edges == N - 1
        _, graph = tracked
        assert len(graph.keyframes) < N / 3 and graph.num_edges > N
        assert position_error(graph.poses, gt) <= position_error(chain.poses, gt)
        assert rpe(graph.poses, gt)[0] <= 1.1 * rpe(chain.poses, gt)[0]

    def test_frame_results_carry_what_a_viewer_shows(self, tracked):
        results, _ = tracked
        r = results[5]
        assert r.matches is not None and len(r.match_inliers) == len(r.matches)
        assert 0 < r.match_inliers.sum() <= len(r.matches)
        assert r.counts["inliers"] == r.match_inliers.sum()
        assert r.faces.shape[0] == 6 and r.keyframe_faces.shape == r.faces.shape
        assert r.stereo.depth.shape == (H, W) and r.bottom.shape == (H, W, 3)
        assert r.keyframe_points.shape[1] == 3 and len(r.keyframe_points) > 50
        assert set(r.timings) >= {"stereo", "keypoints", "flow", "align", "graph", "track"}
        line = r.to_json()
        assert line["status"] == "tracked" and "timings_ms" in line and "dropped_border" in line


class TestDisparityResiduals:
    def test_tracks_as_well_as_the_3d_alignment_with_exact_depth(self, sequence, tracked):
        """``alignment.residuals: disparity`` on the box room with the rendered depth: every frame
        tracked, RTE and RRE within 15 % of the 3D–3D alignment's (measured: RTE 0.292 against
        0.338 mm, RRE 0.0112 against 0.0125°, mean position error 0.64 against 1.13 mm)."""
        gt, frames = sequence
        results, run = track(frames, OdometryConfig(alignment=AlignmentConfig(residuals="disparity")))
        assert all(r.status == FrameStatus.TRACKED for r in results[1:])
        rte, rre = rpe(run.poses, gt)
        rte_points, rre_points = rpe(tracked[1].poses, gt)
        assert rte < 1.15 * rte_points and rre < 1.15 * rre_points, (rte, rte_points, rre, rre_points)
        assert position_error(run.poses, gt) < 0.01
        assert not np.array_equal(run.poses, tracked[1].poses)  # the refinement did move the poses


    def test_auto_is_either_mode_by_its_threshold(self, sequence, tracked):
        """``residuals: auto`` refines every alignment at a threshold of 0 and none at a huge one."""
        _, frames = sequence
        frames = frames[:8]

        def poses(**alignment):
            return track(frames, OdometryConfig(alignment=AlignmentConfig(**alignment)))[1].poses

        disparity, points = poses(residuals="disparity"), poses(residuals="points")
        assert not np.array_equal(disparity, points)
        np.testing.assert_array_equal(poses(residuals="auto", auto_relative_sigma=0.0), disparity)
        np.testing.assert_array_equal(poses(residuals="auto", auto_relative_sigma=1e9), points)


class TestBuildTables:
    def test_tables_built_ahead_track_the_same(self, sequence, tracked):
        _, frames = sequence
        vo = Odometry(OdometryConfig(), GroundTruthDepth(), RIG)
        vo.build_tables(H, W)
        matcher = vo.matcher
        assert matcher is not None and matcher.projector is not None
        vo.build_tables(H, W)  # built once
        for f in frames[:6]:
            vo.track(f)
        assert vo.matcher is matcher
        np.testing.assert_array_equal(vo.finish().poses, track(frames[:6])[1].poses)


class TestPhotometricRefinement:
    def test_refinement_lowers_the_errors(self, sequence, tracked):
        """On the box room (128×256) the refinement lowers RTE 0.59 → 0.34 mm, RRE 0.020 → 0.012°."""
        gt, frames = sequence
        results, with_photo = tracked
        assert all(r.counts["photometric_pixels"] > 300 for r in results[1:])
        _, without = track(frames, OdometryConfig(photometric=PhotometricConfig(enabled=False)))
        rte_on, rre_on = rpe(with_photo.poses, gt)
        rte_off, rre_off = rpe(without.poses, gt)
        assert rte_on < 0.75 * rte_off and rre_on < 0.8 * rre_off, (rte_on, rte_off, rre_on, rre_off)
        assert position_error(with_photo.poses, gt) < position_error(without.poses, gt)


class TestTrackingFailure:
    def test_black_frames_are_marked_and_tracking_recovers(self, room):
        gt = smooth_trajectory(24, speed=0.04, seed=1)
        frames = render_frames(room, gt, H, W, black=BLACK)
        results, run = track(frames)
        lost = [r.index for r in results if r.status == FrameStatus.LOST]
        assert lost == list(BLACK)
        assert all("texture-less" in results[i].reason for i in BLACK)
        assert run.num_lost == len(BLACK) and len(run.poses) == len(frames)
        good = [i for i in range(len(frames) - 1) if i + 1 not in BLACK and i not in BLACK]
        rte, _ = rpe(run.poses, gt, good)
        assert rte < 0.003
        assert position_error(run.poses, gt) < 0.05


class TestPredictionGate:
    def test_alignments_far_from_the_prediction_are_rejected(self, sequence):
        gt, frames = sequence
        cfg = OdometryConfig()
        cfg.tracking.gate_translation_m = 1e-5  # any real alignment differs more from its prediction
        results, run = track(frames[:6], cfg)
        # frame 1 has no prediction (no velocity yet) and is tracked; from frame 2 on all are rejected
        assert results[1].status == FrameStatus.TRACKED
        assert all(r.status == FrameStatus.LOST and "predicted motion" in r.reason for r in results[2:])
        wide = OdometryConfig()
        wide.tracking.gate_translation_m = 0.1
        assert all(r.status != FrameStatus.LOST for r in track(frames[:6], wide)[0])
