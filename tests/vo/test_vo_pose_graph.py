import numpy as np
import pytest

from omnivo.geometry.poses import exp_so3, invert, log_so3, make_pose, relative
from omnivo.vo.config import PoseGraphConfig
from omnivo.vo.pose_graph import PoseGraph

from vo_synthetic import random_motion

SIG_R, SIG_T = 0.002, 0.01
COV = np.diag([SIG_R ** 2] * 3 + [SIG_T ** 2] * 3)


def noisy(rng, T):
    d = rng.normal(size=6) * np.r_[[SIG_R] * 3, [SIG_T] * 3]
    return T @ make_pose(exp_so3(d[:3]), d[3:])


def trajectory(rng, n):
    poses = [np.eye(4)]
    for _ in range(n - 1):
        poses.append(poses[-1] @ random_motion(rng, 0.05, 0.3))
    return np.stack(poses)


class TestPoseGraph:
    def test_chain_reproduces_odometry(self):
        rng = np.random.default_rng(0)
        gt = trajectory(rng, 20)
        g = PoseGraph(PoseGraphConfig(robust_kernel="none"))
        g.add_pose(0, np.eye(4), prior=True)
        g.update()
        chained = [np.eye(4)]
        for k in range(1, 20):
            T = noisy(rng, relative(gt[k - 1], gt[k]))
            chained.append(chained[-1] @ T)
            g.add_pose(k, chained[-1])
            g.add_edge(k - 1, k, T, COV)
            g.update()
        np.testing.assert_allclose(g.poses(range(20)), np.stack(chained), atol=1e-6)
        np.testing.assert_allclose(g.pose(19), chained[-1], atol=1e-6)

    def test_extra_edges_beat_chained_odometry_and_reject_an_outlier_edge(self):
        errs_graph, errs_chain = [], []
        for seed in range(5):
            rng = np.random.default_rng(seed)
            n = 30
            gt = trajectory(rng, n)
            g = PoseGraph(PoseGraphConfig(robust_kernel="huber", robust_scale=3.0))
            g.add_pose(0, np.eye(4), prior=True)
            chained = [np.eye(4)]
            for k in range(1, n):
                T = noisy(rng, relative(gt[k - 1], gt[k]))
                chained.append(chained[-1] @ T)
                g.add_pose(k, chained[-1])
                g.add_edge(k - 1, k, T, COV)
                if k >= 2:
                    g.add_edge(k - 2, k, noisy(rng, relative(gt[k - 2], gt[k])), COV)
                if k == 15:  # a wrong edge (1 m off) must not drag the graph
                    g.add_edge(k - 2, k, relative(gt[k - 2], gt[k]) @ make_pose(np.eye(3), [1.0, 0, 0]), COV)
                g.update()
            est = g.poses(range(n))
            errs_graph.append(np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1).mean())
            errs_chain.append(np.linalg.norm(np.stack(chained)[:, :3, 3] - gt[:, :3, 3], axis=1).mean())
        assert np.mean(errs_graph) < 0.8 * np.mean(errs_chain)
        assert np.mean(errs_graph) < 0.05

    def test_prior_pins_first_pose(self):
        g = PoseGraph()
        T0 = make_pose(exp_so3(np.array([0.1, 0.2, 0.3])), [1.0, 2.0, 3.0])
        g.add_pose(0, T0, prior=True)
        g.add_pose(1, T0)
        g.add_edge(0, 1, make_pose(np.eye(3), [0, 0, 1.0]), COV)
        g.update()
        np.testing.assert_allclose(g.pose(0), T0, atol=1e-6)
        np.testing.assert_allclose(invert(g.pose(0)) @ g.pose(1), make_pose(np.eye(3), [0, 0, 1.0]), atol=1e-6)
        assert 0 in g and 2 not in g


KF_EVERY = 5


def tracker_like(graph, rng, gt, start=0, stop=None, loop=None, keep_keyframes=None, blend=False):
    """Fill ``graph`` as the tracker does: a keyframe every KF_EVERY frames; each frame an edge from
    its keyframe and one from the previous frame; a keyframe also edges from the two keyframes before;
    the frames between two keyframes retired at the later one (``blend``: with it as their ``end``,
    as the tracker does), and with ``keep_keyframes`` the keyframe that many keyframes back too.
    loop: (a, b, T_a_b) added at frame b."""
    stop = len(gt) if stop is None else stop
    for k in range(start, stop):
        kf = KF_EVERY * (k // KF_EVERY) if k % KF_EVERY else k - KF_EVERY
        if k == 0:
            graph.add_pose(0, np.eye(4), prior=True)
        else:
            graph.add_pose(k, graph.pose(k - 1) @ relative(gt[k - 1], gt[k]))
            graph.add_edge(kf, k, noisy(rng, relative(gt[kf], gt[k])), COV)
            if k - 1 != kf:
                graph.add_edge(k - 1, k, noisy(rng, relative(gt[k - 1], gt[k])), COV)
            if k % KF_EVERY == 0:
                for old in (kf - KF_EVERY, kf - 2 * KF_EVERY):
                    if old >= 0:
                        graph.add_edge(old, k, noisy(rng, relative(gt[old], gt[k])), COV)
                graph.retire(list(range(kf + 1, k)), kf, k if blend else None)
                if keep_keyframes is not None and k - keep_keyframes * KF_EVERY >= 0:
                    graph.retire([k - keep_keyframes * KF_EVERY], None)
            if loop is not None and k == loop[1]:
                graph.add_edge(loop[0], loop[1], loop[2], COV)
        graph.update()


class TestRetire:
    N = 120

    def graphs(self, lag, loop=None, keep_keyframes=None, blend=False):
        gt = trajectory(np.random.default_rng(3), self.N)
        g = PoseGraph(PoseGraphConfig(marginalise_after_keyframes=lag))
        tracker_like(g, np.random.default_rng(4), gt, loop=loop, keep_keyframes=keep_keyframes, blend=blend)
        return gt, g

    def test_no_loop_trajectory_as_with_every_frame_kept(self):
        lag = PoseGraphConfig().marginalise_after_keyframes
        _, kept = self.graphs(None)
        _, bounded = self.graphs(lag)
        assert kept.num_variables == self.N and kept.num_marginalised == 0
        # every keyframe stays; of the others only those of the last lag + 1 retirements and the open one
        assert bounded.num_variables == self.N // KF_EVERY + (lag + 1) * (KF_EVERY - 1) < self.N
        assert bounded.num_marginalised == self.N - bounded.num_variables
        a, b = kept.poses(range(self.N)), bounded.poses(range(self.N))
        # measured 0.11 mm / 2.6e-5 against edges of σ 10 mm / 0.002 rad
        assert np.abs(a[:, :3, 3] - b[:, :3, 3]).max() < 0.02 * SIG_T
        assert np.abs(a[:, :3, :3] - b[:, :3, :3]).max() < 0.02 * SIG_R
        assert all(k in bounded for k in range(self.N)) and self.N not in bounded
        with pytest.raises(KeyError):
            bounded.pose(self.N)

    def test_retired_frames_follow_their_keyframe_after_a_loop(self):
        loop_at = self.N - KF_EVERY
        gt = trajectory(np.random.default_rng(3), self.N)
        # a loop edge from keyframe 10, 0.3 m off the odometry: the whole path bends
        T_loop = relative(gt[10], gt[loop_at]) @ make_pose(np.eye(3), [0.3, 0.0, 0.0])
        _, kept = self.graphs(None, loop=(10, loop_at, T_loop))
        _, bounded = self.graphs(2, loop=(10, loop_at, T_loop))
        _, no_loop = self.graphs(2)
        a, b, c = (g.poses(range(self.N)) for g in (kept, bounded, no_loop))
        moved = np.linalg.norm(b[:, :3, 3] - c[:, :3, 3], axis=1)
        k = loop_at - 3 * KF_EVERY + 1  # between two keyframes, marginalised before the loop came (lag 2)
        assert moved[k] > 0.03  # … and yet moved with its keyframe
        assert np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1).max() < 0.1 * moved.max()
        # a retired pose is its keyframe's times the relative pose it left with
        kf = KF_EVERY * (k // KF_EVERY)
        np.testing.assert_allclose(invert(b[kf]) @ b[k], invert(c[kf]) @ c[k], atol=1e-3)

    def test_frames_between_keyframes_blend_both_keyframes_corrections(self):
        """With the later keyframe as ``end``, a retired frame takes its share of both keyframes' later
        corrections (w = its place between them), and the bounded graph stays near the graph with every
        pose kept. (That it helps is measured on renders, not here: with these edges, the kept graph's
        frames follow their keyframe about as closely as the blend — README, Long runs.)"""
        loop_at = self.N - KF_EVERY
        gt = trajectory(np.random.default_rng(3), self.N)
        T_loop = relative(gt[10], gt[loop_at]) @ make_pose(exp_so3([0.0, 0.05, 0.0]), [0.3, 0.0, 0.0])
        _, kept = self.graphs(None, loop=(10, loop_at, T_loop))
        _, rigid = self.graphs(2, loop=(10, loop_at, T_loop))
        _, blended = self.graphs(2, loop=(10, loop_at, T_loop), blend=True)
        _, no_loop = self.graphs(2, blend=True)
        a, r, b, c = (g.poses(range(self.N)) for g in (kept, rigid, blended, no_loop))
        moved = np.linalg.norm(b[:, :3, 3] - c[:, :3, 3], axis=1)
        assert np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1).max() < 0.1 * moved.max()
        assert not np.allclose(b, r, atol=1e-3)  # the blend is not the rigid following
        # the correction of a retired frame between keyframes kf and kf + KF_EVERY is theirs, blended
        kf = loop_at - 4 * KF_EVERY
        corr = [invert(c[i]) @ b[i] for i in range(kf, kf + KF_EVERY + 1)]
        for j in range(1, KF_EVERY):
            w = j / KF_EVERY
            expected = (1 - w) * (b[kf][:3, 3] - c[kf][:3, 3]) + w * (b[kf + KF_EVERY][:3, 3] - c[kf + KF_EVERY][:3, 3])
            # the frame's own motion rotated by the blended correction: within 3 mm of the linear blend
            assert np.linalg.norm((b[kf + j][:3, 3] - c[kf + j][:3, 3]) - expected) < 3e-3
            angle = np.linalg.norm(log_so3(corr[j][:3, :3]))
            ends = [np.linalg.norm(log_so3(corr[0][:3, :3])), np.linalg.norm(log_so3(corr[-1][:3, :3]))]
            assert min(ends) - 1e-4 <= angle <= max(ends) + 1e-4
        # without a loop, at the default lag, as with every frame kept (measured 0.12 mm, as rigidly)
        _, kept_no_loop = self.graphs(None)
        _, default = self.graphs(PoseGraphConfig().marginalise_after_keyframes, blend=True)
        d = kept_no_loop.poses(range(self.N))[:, :3, 3] - default.poses(range(self.N))[:, :3, 3]
        assert np.abs(d).max() < 0.02 * SIG_T

    def test_poses_after_an_update_that_marginalised_are_current(self):
        """``poses`` right after an update that marginalised a group has the update's new pose and the
        same estimates as ``pose`` (the retirement reads the estimate before the update)."""
        gt = trajectory(np.random.default_rng(3), 40)
        g = PoseGraph(PoseGraphConfig(marginalise_after_keyframes=1))
        marginalised = 0
        for stop in range(1, 40):
            tracker_like(g, np.random.default_rng(stop), gt, start=stop - 1, stop=stop, blend=True)
            if g.num_marginalised > marginalised:
                marginalised = g.num_marginalised
                np.testing.assert_allclose(g.poses(range(stop)), np.stack([g.pose(k) for k in range(stop)]), atol=1e-9)
        assert marginalised > 0

    def test_end_must_follow_the_retired_poses(self):
        g = PoseGraph(PoseGraphConfig())
        with pytest.raises(ValueError, match="not between 5 and 3"):
            g.retire([6, 7], 5, 3)
        with pytest.raises(ValueError, match="not between None and 9"):
            g.retire([6, 7], None, 9)

    def test_retired_keyframes_bound_the_graph_and_stay_where_they_were(self):
        lag = PoseGraphConfig().marginalise_after_keyframes
        _, kept = self.graphs(None)
        _, bounded = self.graphs(lag, keep_keyframes=3)
        # the frames of the open segment and of the last lag retirements, 3 keyframes and lag retired ones
        assert bounded.num_variables == (lag + 1) * (KF_EVERY - 1) + 3 + lag < self.N // 2
        a, b = kept.poses(range(self.N)), bounded.poses(range(self.N))
        assert np.abs(a[:, :3, 3] - b[:, :3, 3]).max() < 0.05 * SIG_T
        assert np.abs(a[:, :3, :3] - b[:, :3, :3]).max() < 0.05 * SIG_R
