"""vo.graph_log: a pose graph that logs its calls, and the replay that rebuilds it exactly."""

import json

import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.geometry.poses import relative
from omnivo.vo.config import PoseGraphConfig
from omnivo.vo.graph_log import LoggedPoseGraph, replay
from omnivo.vo.pose_graph import PoseGraph

from test_vo_pose_graph import COV, noisy, tracker_like, trajectory


def fill(graph, rng, gt, start, stop):
    """Chain edges and a skip edge every third frame, an update per frame."""
    for k in range(start, stop):
        if k == 0:
            graph.add_pose(0, np.eye(4), prior=True)
        else:
            graph.add_pose(k, graph.pose(k - 1) @ relative(gt[k - 1], gt[k]))
            graph.add_edge(k - 1, k, noisy(rng, relative(gt[k - 1], gt[k])), COV)
            if k >= 3 and k % 3 == 0:
                graph.add_edge(k - 3, k, noisy(rng, relative(gt[k - 3], gt[k])), COV, robust=False)
        graph.update()


class TestReplay:
    def test_replayed_graph_has_the_same_estimates(self, tmp_path):
        rng = np.random.default_rng(0)
        gt = trajectory(rng, 15)
        logged = LoggedPoseGraph(PoseGraphConfig(), tmp_path / "g.jsonl")
        logged.start_log()
        fill(logged, rng, gt, 0, 15)
        size = logged.flush()
        logged.close()
        again = PoseGraph(PoseGraphConfig())
        replay(again, tmp_path / "g.jsonl", size)
        np.testing.assert_allclose(again.poses(range(15)), logged.poses(range(15)), rtol=0, atol=1e-12)
        assert again.num_edges == logged.num_edges == 14 + 4

    def test_replay_up_to_an_offset_then_go_on(self, tmp_path):
        """What a resumed run does: cut the log at the saved size, replay, log on; the result is
        the graph of an uninterrupted run."""
        gt = trajectory(np.random.default_rng(1), 12)
        path = tmp_path / "g.jsonl"
        straight = PoseGraph(PoseGraphConfig())
        fill(straight, np.random.default_rng(2), gt, 0, 12)

        rng = np.random.default_rng(2)
        first = LoggedPoseGraph(PoseGraphConfig(), path)
        first.start_log()
        fill(first, rng, gt, 0, 7)
        size = first.flush()
        first.add_pose(7, np.eye(4))  # written after the saved state: must be dropped
        first.close()
        assert path.stat().st_size > size
        resumed = LoggedPoseGraph(PoseGraphConfig(), path)
        replay(resumed, path, size)
        resumed.start_log()
        fill(resumed, rng, gt, 7, 12)
        resumed.close()
        np.testing.assert_allclose(resumed.poses(range(12)), straight.poses(range(12)), rtol=0, atol=1e-12)
        ops = [json.loads(line)["op"] for line in path.read_text().splitlines()]
        assert ops.count("pose") == 12 and ops.count("update") == 12

    def test_retired_poses_are_replayed(self, tmp_path):
        """The retirements are in the log: the replay marginalises the same poses at the same
        updates, and a resumed graph goes on as the uninterrupted one."""
        cfg = PoseGraphConfig(marginalise_after_keyframes=2)
        gt = trajectory(np.random.default_rng(5), 60)
        straight = PoseGraph(cfg)
        tracker_like(straight, np.random.default_rng(6), gt, keep_keyframes=3)
        rng = np.random.default_rng(6)
        first = LoggedPoseGraph(cfg, tmp_path / "g.jsonl")
        first.start_log()
        tracker_like(first, rng, gt, 0, 33, keep_keyframes=3)
        size = first.flush()
        first.close()
        resumed = LoggedPoseGraph(cfg, tmp_path / "g.jsonl")
        replay(resumed, tmp_path / "g.jsonl", size)
        assert resumed.num_marginalised == first.num_marginalised > 0
        resumed.start_log()
        tracker_like(resumed, rng, gt, 33, 60, keep_keyframes=3)
        resumed.close()
        assert resumed.num_variables == straight.num_variables < 60
        np.testing.assert_allclose(resumed.poses(range(60)), straight.poses(range(60)), rtol=0, atol=1e-12)

    def test_short_or_foreign_log(self, tmp_path):
        path = tmp_path / "g.jsonl"
        path.write_text('{"op": "pose"}\n')
        with pytest.raises(InputError, match="shorter"):
            replay(PoseGraph(), path, 1000)
        with pytest.raises(InputError, match="line 1"):
            replay(PoseGraph(), path, path.stat().st_size)
