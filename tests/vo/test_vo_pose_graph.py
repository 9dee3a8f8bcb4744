import numpy as np

from omnivo.geometry.poses import exp_so3, invert, make_pose, relative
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
