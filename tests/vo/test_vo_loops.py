"""Loop closure: the χ² gate, the odometry chain's covariance, the bounded database, the yaw-initialised
verification, and end to end a two-lap walk (closes loops, lowers the error) and a corridor of repeated
structure (perceptual aliasing: no loop may be accepted)."""

import math
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from omnivo.geometry.poses import euler_rig_rotation, invert, log_so3, make_pose, retract, rotation_angle
from omnivo.geometry.rig import Rig
from omnivo.stereo.gt_depth import GroundTruthConfig, GroundTruthDepth
from omnivo.vo.config import LoopConfig, OdometryConfig
from omnivo.vo.loops import (LoopClosure, LoopDatabase, LoopKeyframe, LoopResult, Verifier, chi2_threshold, gate,
                             translation_sigma)
from omnivo.vo.odometry import Odometry, compound
from omnivo.vo.place_recognition import describe

from vo_scene import BoxRoom, render_frames

H, W = 128, 256
RIG = Rig(H, W, 0.2)


def loop_at(T, cov=None):
    """A verified loop with measurement T (4, 4)."""
    return LoopResult(query=50, match=0, similarity=0.95, yaw_deg=0.0, T_match_query=T,
                      covariance=np.diag([1e-6] * 3 + [1e-6] * 3) if cov is None else cov)


class TestGate:
    T_PRED = make_pose(euler_rig_rotation(0.0, 0.0, 30.0), np.array([0.4, 0.0, 1.2]))
    COV = np.diag([math.radians(0.5) ** 2] * 3 + [0.01 ** 2] * 3)   # the chain: 0.5°, 1 cm

    def test_a_loop_that_agrees_with_the_prediction_passes(self):
        T = retract(self.T_PRED, np.array([0.002, -0.003, 0.001, 0.004, -0.005, 0.003]))
        r = gate(loop_at(T), self.T_PRED, self.COV, LoopConfig(gate_covariance_scale=1.0))
        assert r.accepted and r.reason == ""
        assert r.chi2 < chi2_threshold(0.999)

    def test_a_deliberately_wrong_loop_is_rejected(self):
        wrong = retract(self.T_PRED, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5]))   # half a metre off
        r = gate(loop_at(wrong), self.T_PRED, self.COV, LoopConfig())
        assert not r.accepted and r.reason.startswith("chi2 gate")
        # with 4 × the chain's variance, 50 cm against σ = 2 cm: χ² = 625
        assert r.chi2 == pytest.approx(0.5 ** 2 / (4 * 0.01 ** 2 + 1e-6), rel=1e-3)

    def test_a_rotation_beyond_the_gate_is_rejected(self):
        wrong = retract(self.T_PRED, np.array([0.0, math.radians(5.0), 0.0, 0.0, 0.0, 0.0]))
        assert not gate(loop_at(wrong), self.T_PRED, self.COV, LoopConfig()).accepted

    def test_an_unverified_loop_stays_rejected(self):
        r = loop_at(self.T_PRED)
        r.reason = "12 inliers of 80 matches"
        assert not gate(r, self.T_PRED, self.COV, LoopConfig()).accepted

    def test_the_threshold_is_the_chi2_quantile_with_6_dof(self):
        assert chi2_threshold(0.999) == pytest.approx(22.458, abs=1e-3)

    @pytest.mark.parametrize("dof", [1, 2, 3, 6, 7])
    def test_the_threshold_is_scipy_stats_quantile(self, dof):
        from scipy.stats import chi2

        for p in (0.5, 0.9, 0.95, 0.99, 0.999, 0.9999):
            assert chi2_threshold(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-9)

    def test_the_gate_does_not_import_scipy_stats(self):
        """Its 0.47 s import, at the first verified loop, stalled the tracker."""
        code = ("import sys, numpy as np; from omnivo.vo.loops import gate, LoopResult; from omnivo.vo.config import "
                "LoopConfig; r = LoopResult(0, 1, 1.0, 0.0, T_match_query=np.eye(4), covariance=np.eye(6) * 1e-4); "
                "gate(r, np.eye(4), np.eye(6) * 1e-4, LoopConfig()); assert r.accepted; "
                "assert 'scipy.stats' not in sys.modules")
        subprocess.run([sys.executable, "-c", code], check=True)


class TestCompound:
    def test_identity_steps_add_the_covariances(self):
        A, B = np.diag(np.arange(1.0, 7.0)), np.eye(6) * 0.5
        T, cov = compound(np.eye(4), A, np.eye(4), B)
        np.testing.assert_allclose(T, np.eye(4))
        np.testing.assert_allclose(cov, A + B)

    def test_a_heading_error_grows_into_translation_along_the_next_step(self):
        """σ_ψ of the first step, then 2 m forward: the end moves sideways by 2 m · σ_ψ."""
        s = 0.01
        cov_ab = np.zeros((6, 6))
        cov_ab[1, 1] = s ** 2                      # yaw about the camera's y axis
        step = make_pose(np.eye(3), np.array([0.0, 0.0, 2.0]))
        _, cov = compound(np.eye(4), cov_ab, step, np.zeros((6, 6)))
        assert cov[3, 3] == pytest.approx((2.0 * s) ** 2)   # x, sideways
        assert cov[1, 1] == pytest.approx(s ** 2)
        assert cov[5, 5] == pytest.approx(0.0, abs=1e-15)

    def test_it_matches_sampled_perturbations(self):
        rng = np.random.default_rng(0)
        T_ab = make_pose(euler_rig_rotation(3.0, -2.0, 40.0), np.array([0.3, 0.1, 0.8]))
        T_bc = make_pose(euler_rig_rotation(-1.0, 4.0, -25.0), np.array([-0.5, 0.0, 1.1]))
        cov_ab, cov_bc = np.diag([1e-4, 2e-4, 1e-4, 1e-4, 4e-4, 1e-4]), np.diag([2e-4] * 6)
        T_ac, cov = compound(T_ab, cov_ab, T_bc, cov_bc)
        samples = []
        for _ in range(1500):
            a = retract(T_ab, rng.multivariate_normal(np.zeros(6), cov_ab))
            c = retract(a @ T_bc, rng.multivariate_normal(np.zeros(6), cov_bc))
            D = invert(T_ac) @ c
            samples.append(np.r_[log_so3(D[:3, :3]), D[:3, 3]])
        np.testing.assert_allclose(np.cov(np.array(samples).T), cov, atol=6e-5)


def keyframe(index, place, heading_deg=0.0, room=None, disparity_sigma_px=GroundTruthConfig.uncertainty_px):
    """A LoopKeyframe of the room seen from ``place`` (gt depth of that disparity σ), and what made it."""
    room = room or BoxRoom(half_size=(3.0, 1.5, 4.0), seed=2)
    T = make_pose(euler_rig_rotation(0.0, 0.0, heading_deg), np.asarray(place, float))
    frame = render_frames(room, [T], H, W)[0]
    cfg = OdometryConfig(stereo="gt")
    vo = Odometry(cfg, GroundTruthDepth(GroundTruthConfig(uncertainty_px=disparity_sigma_px)), RIG)
    vo.track(frame)
    return LoopKeyframe.of(vo.keyframes.current, describe(frame.bottom[..., 0])), frame, vo, T


class TestLoopDatabase:
    def test_capacity_bounds_it_and_the_oldest_go_first(self):
        kf, *_ = keyframe(0, [0.0, 0.3, 0.0])
        db = LoopDatabase(capacity=3)
        for i in range(5):
            db.add(LoopKeyframe(i, kf.descriptor, kf.view, kf.lifted, kf.photo))
        assert len(db) == 3 and [k.index for k in db.keyframes] == [2, 3, 4]
        assert db.nbytes() == 3 * kf.nbytes() > 0

    def test_query_skips_newer_keyframes_and_dissimilar_ones(self):
        kf, *_ = keyframe(0, [0.0, 0.3, 0.0])
        db = LoopDatabase(capacity=10)
        for i in (0, 10, 20):
            db.add(LoopKeyframe(i, kf.descriptor, kf.view, kf.lifted, kf.photo))
        assert [k.index for k in db.query(kf.descriptor, before=15, top=5, min_similarity=0.9)] == [0, 10]
        assert db.query(kf.descriptor, before=15, top=5, min_similarity=1.01) == []


class TestVerifier:
    def test_a_revisit_facing_another_way_is_aligned(self):
        """The same place, 100° turned and 12 cm away: the descriptor's yaw initialises the alignment."""
        match, _, _, T_m = keyframe(0, [0.5, 0.3, 0.2])
        q, frame, vo, T_q = keyframe(1, [0.6, 0.3, 0.27], heading_deg=100.0)
        ver = Verifier(OdometryConfig(stereo="gt"), RIG)
        r = ver.verify_one(1, q.descriptor, frame.bottom, vo.keyframes.current.stereo, match)
        assert r.reason == "" and r.inliers >= LoopConfig().min_inliers
        E = invert(invert(T_m) @ T_q) @ r.T_match_query
        assert np.linalg.norm(E[:3, 3]) < 0.005 and math.degrees(rotation_angle(E[:3, :3])) < 0.2
        assert abs(r.yaw_deg + 100.0) < 2.0     # b(λ) = a(λ + ψ): the shift is −ψ

    def test_another_room_is_not_verified(self):
        match, *_ = keyframe(0, [0.5, 0.3, 0.2])
        q, frame, vo, _ = keyframe(1, [0.5, 0.3, 0.2], 30.0, room=BoxRoom(half_size=(3.0, 1.5, 4.0), seed=7))
        r = Verifier(OdometryConfig(stereo="gt"), RIG).verify_one(1, q.descriptor, frame.bottom,
                                                                 vo.keyframes.current.stereo, match)
        assert "inliers" in r.reason and not r.accepted

    def test_a_wrong_verification_far_across_the_room_is_stopped_by_the_gate(self):
        """6 m apart in the same smoothly textured box the inliers agree on a wrong pose (measured: 5.7 m
        off): the inlier tests alone are not enough; against the odometry's prediction the gate rejects it."""
        match, _, _, T_m = keyframe(0, [-1.5, 0.3, -2.5])
        q, frame, vo, T_q = keyframe(1, [1.5, 0.3, 2.5], heading_deg=30.0)
        r = Verifier(OdometryConfig(stereo="gt"), RIG).verify_one(1, q.descriptor, frame.bottom,
                                                                 vo.keyframes.current.stereo, match)
        T_true = invert(T_m) @ T_q
        if r.reason == "":
            assert np.linalg.norm((invert(T_true) @ r.T_match_query)[:3, 3]) > 1.0
        chain = np.diag([math.radians(1.0) ** 2] * 3 + [0.05 ** 2] * 3)   # a drifting chain: 1°, 5 cm
        assert not gate(r, T_true, chain, LoopConfig()).accepted


    def test_a_deliberately_imprecise_loop_is_rejected_whatever_the_graph_predicts(self):
        """Far walls (a 20 × 24 m hall) and disparity σ 0.5 px: the verified loop is 20 cm / 1.5° off
        (measured) with a translation σ of 2.9 cm; the precision rule rejects it before any gate."""
        hall = BoxRoom(half_size=(10.0, 6.0, 12.0), seed=2)
        match, _, _, T_m = keyframe(0, [0.5, 0.3, 0.2], room=hall, disparity_sigma_px=0.5)
        q, frame, vo, T_q = keyframe(1, [0.6, 0.3, 0.27], 100.0, room=hall, disparity_sigma_px=0.5)
        stereo = vo.keyframes.current.stereo
        cfg = OdometryConfig(stereo="gt")
        r = Verifier(cfg, RIG).verify_one(1, q.descriptor, frame.bottom, stereo, match)
        assert r.reason.startswith("imprecise: translation σ") and not r.accepted
        unbounded = replace(cfg, loops=replace(cfg.loops, max_sigma_trans_m=math.inf))
        r = Verifier(unbounded, RIG).verify_one(1, q.descriptor, frame.bottom, stereo, match)
        assert r.reason == "" and translation_sigma(r.covariance) > LoopConfig().max_sigma_trans_m
        assert np.linalg.norm((invert(invert(T_m) @ T_q) @ r.T_match_query)[:3, 3]) > 0.1


class TestTranslationSigma:
    def test_the_largest_translation_sigma_of_a_rotated_covariance(self):
        R = euler_rig_rotation(10.0, 20.0, 30.0)
        cov = np.zeros((6, 6))
        cov[:3, :3] = np.eye(3) * 1e-2                      # the rotation block does not count
        cov[3:, 3:] = R @ np.diag([0.01 ** 2, 0.03 ** 2, 0.02 ** 2]) @ R.T
        assert translation_sigma(cov) == pytest.approx(0.03, rel=1e-9)

    def test_a_non_finite_covariance_has_no_sigma_and_is_never_precise(self):
        sigma = translation_sigma(np.full((6, 6), np.nan))
        assert math.isnan(sigma) and not sigma <= LoopConfig().max_sigma_trans_m


def circle(n, laps, radius, seed=0):
    """n poses walking ``laps`` times round a circle (facing along it, small wobble)."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 2)
    poses = []
    for k in range(n):
        a = 2 * np.pi * laps * k / n
        R = euler_rig_rotation(2.0 * np.sin(0.1 * k + phase[0]), 1.5 * np.sin(0.07 * k + phase[1]), np.degrees(a) + 90)
        poses.append(make_pose(R, np.array([radius * np.sin(a) - radius, 0.3, radius * np.cos(a)])))
    return np.stack(poses)


def run(frames, cfg, stereo, threaded=False):
    """Track with loop closure (verified in this thread or the worker) → (run result, loop closure)."""
    vo = Odometry(cfg, stereo, RIG)
    loops = LoopClosure(cfg, RIG, threaded=threaded)
    vo.relocaliser = loops.relocalise
    for f in frames:
        r = vo.track(f)
        loops.on_frame(r, vo)
    loops.finish(vo)
    return vo.finish(), loops


def ate(est, gt):
    """RMSE of positions after aligning the first poses (both start at their world's origin)."""
    g = invert(gt[0]) @ gt
    return float(np.sqrt(np.mean(np.sum((est[:, :3, 3] - g[:, :3, 3]) ** 2, axis=1))))


@pytest.mark.slow
class TestEndToEnd:
    def test_a_two_lap_walk_closes_loops_and_lowers_the_error(self):
        """80 frames, two laps of 2.5 m, ground-truth depth (measured: 9 loops, ATE 1.9 → 1.1 mm)."""
        room = BoxRoom(half_size=(3.0, 1.5, 4.0), seed=4)
        gt = circle(80, 2, 0.4)
        frames = render_frames(room, gt, H, W)
        cfg = OdometryConfig(stereo="gt", loops=LoopConfig(enabled=True, skip_recent_frames=20))
        stereo = GroundTruthDepth()
        with_loops, loops = run(frames, cfg, stereo)
        vo = Odometry(cfg, stereo, RIG)
        for f in frames:
            vo.track(f)
        alone = vo.finish()
        assert len(loops.accepted) >= 1
        assert ate(with_loops.poses, gt) < 0.8 * ate(alone.poses, gt), (ate(with_loops.poses, gt), ate(alone.poses, gt))
        threaded, _ = run(frames, cfg, stereo, threaded=True)      # the worker: the same loops at the same frames
        np.testing.assert_allclose(threaded.poses, with_loops.poses, atol=1e-9)

    def test_after_30_black_frames_the_next_good_frame_is_relocalised(self):
        """40 frames round a circle, 30 black ones, then a jump: from frame 70 on the rig walks the
        path of frames 5–24 again, turned by 120°, where constant velocity cannot put it; place
        recognition against every keyframe finds it (the descriptor's yaw initialises the alignment)."""
        room = BoxRoom(half_size=(3.0, 1.5, 4.0), seed=4)
        path = circle(90, 1.5, 0.4)
        turn = make_pose(euler_rig_rotation(0.0, 0.0, 120.0), np.zeros(3))
        black = tuple(range(40, 70))
        gt = np.concatenate([path[:40], np.repeat(path[39:40], 30, axis=0), path[5:25] @ turn])
        frames = render_frames(room, gt, H, W, black=black)
        cfg = OdometryConfig(stereo="gt", loops=LoopConfig(enabled=True))
        vo = Odometry(cfg, GroundTruthDepth(), RIG)
        loops = LoopClosure(cfg, RIG, threaded=False)
        vo.relocaliser = loops.relocalise
        results = []
        for f in frames:
            results.append(vo.track(f))
            loops.on_frame(results[-1], vo)
        assert [r.index for r in results if r.status == "lost"] == list(black)
        assert "relocalised" in results[70].reason and results[70].loops[0].match < 40
        run_result = vo.finish()
        E = invert(invert(gt[0]) @ gt[70]) @ run_result.poses[70]
        assert np.linalg.norm(E[:3, 3]) < 0.02 and math.degrees(rotation_angle(E[:3, :3])) < 0.5
        without = Odometry(OdometryConfig(stereo="gt", loops=LoopConfig(enabled=False)), GroundTruthDepth(), RIG)
        poses = [without.track(f).T_world_cam for f in frames]
        assert np.linalg.norm((invert(invert(gt[0]) @ gt[70]) @ poses[70])[:3, 3]) > 0.1   # today's recovery

    def test_repeated_structure_accepts_no_loop(self):
        """A corridor whose texture repeats every 2 m: places 2 m apart look alike (the verification
        aligns them), but the odometry knows they are 2 m apart: the gate rejects them all."""
        room = PeriodicCorridor(period_m=2.0)
        n = 160
        gt = np.stack([make_pose(euler_rig_rotation(0.0, 0.0, 0.0), np.array([0.0, 0.3, -4.0 + 0.05 * k]))
                       for k in range(n)])
        frames = render_frames(room, gt, H, W)
        cfg = OdometryConfig(stereo="gt", loops=LoopConfig(enabled=True, skip_recent_frames=30))
        _, loops = run(frames, cfg, GroundTruthDepth())
        assert loops.accepted == []
        assert any(r.reason.startswith("chi2 gate") for r in loops.rejected)   # aliasing was there


class PeriodicCorridor(BoxRoom):
    """A long corridor (z from −30 to 30 m) whose wall texture repeats every ``period_m`` along z."""

    def __init__(self, period_m: float, seed=0):
        super().__init__(half_size=(1.5, 1.5, 30.0), seed=seed)
        kz = 2 * np.pi / period_m * np.round(self.k[:, 2] / (2 * np.pi / period_m))
        self.k = np.column_stack([self.k[:, :2], kz])


class TestBackgroundWorker:
    def test_results_arrive_when_due_in_order_whatever_the_timing(self):
        import threading

        from omnivo.vo.stream import BackgroundWorker

        slow = threading.Event()
        w = BackgroundWorker()
        w.submit(3, lambda: slow.wait(5) and "a")
        w.submit(4, lambda: "b")
        w.submit(9, lambda: "c")
        assert w.due(2) == []                    # nothing due yet (b may be done: it still waits)
        threading.Timer(0.05, slow.set).start()
        assert w.due(4) == ["a", "b"]            # waits for a, which is due
        assert w.close() == ["c"]

    def test_cancel_drops_what_has_not_started(self):
        import threading

        from omnivo.vo.stream import BackgroundWorker

        started, ran = threading.Event(), []
        w = BackgroundWorker()
        w.submit(1, lambda: started.set() or time.sleep(0.05) or ran.append("a"))
        w.submit(2, lambda: ran.append("b"))
        started.wait(5)
        w.cancel()
        assert ran == ["a"]


class TestLoopSpacing:
    def _closure(self, gap, accepted_queries, latency=5):
        cfg = OdometryConfig(loops=LoopConfig(enabled=True, min_frames_between_loops=gap, latency_frames=latency))
        loops = LoopClosure(cfg, RIG, threaded=False)
        loops.accepted = [LoopResult(q, 0, 0.95, 0.0, accepted=True) for q in accepted_queries]
        return loops

    def test_off_by_default_every_keyframe_is_queried(self):
        assert LoopConfig().min_frames_between_loops == 0
        loops = self._closure(0, [100, 110])
        assert not any(loops.recently_looped(k) for k in range(100, 200))

    def test_a_keyframe_within_the_gap_of_a_gated_loop_is_skipped(self):
        """A loop of query 100 is gated at frame 105 (latency 5): keyframes 105 … 149 are not queried
        with a 50-frame gap; 150 is; before 105 the loop was not gated yet, so 101 … 104 are queried
        (what the run knew then: a resumed run decides the same)."""
        loops = self._closure(50, [100])
        assert [k for k in range(95, 160) if loops.recently_looped(k)] == list(range(105, 150))

    def test_the_latest_loop_in_the_gap_counts(self):
        loops = self._closure(50, [10, 100, 120])
        assert loops.recently_looped(160) and not loops.recently_looped(170)
        assert not loops.recently_looped(60) and loops.recently_looped(50)
