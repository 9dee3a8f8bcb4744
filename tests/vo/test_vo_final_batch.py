"""vo.final_batch: every pose and edge of a run's graph log optimised at once."""

import json

import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.geometry.poses import exp_so3, make_pose, relative
from omnivo.vo.config import PoseGraphConfig
from omnivo.vo.final_batch import optimise_log
from omnivo.vo.graph_log import LoggedPoseGraph
from omnivo.vo.pose_graph import PoseGraph

from test_vo_pose_graph import KF_EVERY, tracker_like, trajectory

N = 60
LOOP_AT = N - KF_EVERY


def logged_run(tmp_path, lag, loop_offset=(0.3, 0.0, 0.0)):
    """A tracker-like graph of N frames with a loop edge (``loop_offset`` m off the odometry) from
    keyframe 10 at LOOP_AT, logged; returns (ground truth, graph, log path)."""
    gt = trajectory(np.random.default_rng(3), N)
    T_loop = relative(gt[10], gt[LOOP_AT]) @ make_pose(exp_so3([0.0, 0.02, 0.0]), loop_offset)
    g = LoggedPoseGraph(PoseGraphConfig(marginalise_after_keyframes=lag), tmp_path / f"graph_{lag}.jsonl")
    g.start_log()
    tracker_like(g, np.random.default_rng(4), gt, loop=(10, LOOP_AT, T_loop), blend=True)
    g.close()
    return gt, g, g.log_path


def current(graph):
    return dict(zip(range(N), graph.poses(range(N))))


class TestOptimiseLog:
    def test_the_batch_of_a_bounded_graph_is_the_optimum_of_every_edge(self, tmp_path):
        """From the bounded (marginalised, blended) estimate and from that of a graph keeping every pose,
        the batch reaches the same optimum of the logged edges, below both incremental estimates."""
        _, bounded, log = logged_run(tmp_path, lag=2)
        _, kept, log_kept = logged_run(tmp_path, lag=None)
        assert bounded.num_marginalised > 0 and kept.num_marginalised == 0
        batch = optimise_log(log, bounded, current(bounded), max_iterations=100)
        again = optimise_log(log_kept, kept, current(kept), max_iterations=100)  # the same edges, logged twice
        assert sorted(batch.poses) == list(range(N))
        a, b = (np.stack([r.poses[k] for k in range(N)]) for r in (batch, again))
        np.testing.assert_allclose(a, b, atol=1e-6)
        assert batch.error_after == pytest.approx(again.error_after, rel=1e-9)
        assert batch.error_after < again.error_before < batch.error_before  # kept is nearer the optimum
        off = np.abs(bounded.poses(range(N))[:, :3, 3] - a[:, :3, 3]).max()
        assert off > np.abs(kept.poses(range(N))[:, :3, 3] - a[:, :3, 3]).max()
        assert batch.factors == 1 + bounded.num_edges and batch.iterations >= 1

    def test_consistent_edges_give_back_the_true_poses_from_a_perturbed_start(self, tmp_path):
        gt = trajectory(np.random.default_rng(5), 20)
        g = LoggedPoseGraph(PoseGraphConfig(), tmp_path / "g.jsonl")
        g.start_log()
        cov = np.diag([1e-4] * 3 + [1e-2] * 3)
        for k in range(20):
            g.add_pose(k, gt[k], prior=k == 0)
            if k:
                g.add_edge(k - 1, k, relative(gt[k - 1], gt[k]), cov)
            if k >= 4:
                g.add_edge(k - 4, k, relative(gt[k - 4], gt[k]), cov)
        g.close()
        rng = np.random.default_rng(6)
        start = {k: gt[k] @ make_pose(exp_so3(rng.normal(size=3) * 0.02), rng.normal(size=3) * 0.1) for k in range(1, 20)}
        batch = optimise_log(g.log_path, g, start, max_iterations=100)  # key 0 starts at its logged guess
        for k in range(20):
            np.testing.assert_allclose(batch.poses[k], gt[k], atol=1e-6)
        assert batch.error_after < 1e-9 < batch.error_before
        doc = batch.to_json()
        assert doc["poses"] == 20 and doc["factors"] == 1 + 19 + 16 and json.dumps(doc)

    def test_a_bad_log_line_names_the_file_and_line(self, tmp_path):
        log = tmp_path / "g.jsonl"
        log.write_text('{"op": "pose", "key": 0, "T": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "prior": true}\n'
                       '{"op": "edge", "a": 0}\n')
        with pytest.raises(InputError, match=r"g\.jsonl: line 2: not a pose-graph log line"):
            optimise_log(log, PoseGraph(), {}, max_iterations=5)
        with pytest.raises(InputError, match="cannot read the pose-graph log"):
            optimise_log(tmp_path / "missing.jsonl", PoseGraph(), {}, max_iterations=5)
