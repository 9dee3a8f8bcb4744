"""omnivo.eval.segments: the KITTI odometry benchmark's segment drift (t_rel %, r_rel deg / 100 m).

Known drifts on hand-made paths, segment ends on paths with pauses, and equality with a literal,
loop-by-loop transcription of the devkit's ``calcSequenceErrors`` / ``saveStats``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval_synthetic import chain, timed, wavy_poses, with_step_error
from omnivo.errors import InputError
from omnivo.eval.segments import (
    DEFAULT_SEGMENT_LENGTHS_M, SEGMENT_STEP, check_lengths, format_lengths, parse_lengths, path_distances,
    segment_drift, segment_ends,
)
from omnivo.eval.trajectory import evaluate
from omnivo.geometry.poses import exp_so3, make_pose

H = 0.5
"""Step of the straight test paths (m): a power of two, so every path distance is exact."""


def straight(n: int, h: float = H) -> np.ndarray:
    """(n, 4, 4) camera moving along +z, h metres a pose, no rotation."""
    return make_pose(np.eye(3), np.stack([np.zeros(n), np.zeros(n), h * np.arange(n)], axis=-1))


def yaw(angle: float) -> np.ndarray:
    """Rotation about the vertical (y) axis of our y-down world."""
    return exp_so3(np.array([0.0, angle, 0.0]))


def devkit_errors(Q: np.ndarray, P: np.ndarray, lengths, step: int = 10):
    """The devkit's calcSequenceErrors, loop for loop: [(first, last, len, t_err/len, r_err/len)]."""
    dist = [0.0]
    for i in range(1, len(Q)):
        dx, dy, dz = (Q[i - 1][k, 3] - Q[i][k, 3] for k in range(3))
        dist.append(dist[i - 1] + math.sqrt(dx * dx + dy * dy + dz * dz))
    err = []
    for first in range(0, len(Q), step):
        for length in lengths:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), -1)
            if last == -1:
                continue
            E = np.linalg.inv(np.linalg.inv(P[first]) @ P[last]) @ (np.linalg.inv(Q[first]) @ Q[last])
            d = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
            r_err = math.acos(max(min(d, 1.0), -1.0))
            t_err = math.sqrt(E[0, 3] ** 2 + E[1, 3] ** 2 + E[2, 3] ** 2)
            err.append((first, last, length, t_err / length, r_err / length))
    return err


class TestKnownDrift:
    def test_constant_scale_error(self):
        # The estimate travels 2 % too far.  A segment ends one step PAST L (the first pose with
        # dist > dist[first] + L), so its chord is L + H and t_err = 0.02 · (L + H) / L.
        n, scale, lengths = 101, 1.02, (5.0, 10.0)  # a 50 m line
        gt = straight(n)
        est = gt.copy()
        est[:, :3, 3] *= scale
        d = segment_drift(gt, est, lengths)
        # Starts 0, 10, …, 100; a segment needs dist[first] + L < 50 m: 9 starts for 5 m, 8 for 10 m.
        per_length = d.per_length()
        assert [(p.length_m, p.count) for p in per_length] == [(5.0, 9), (10.0, 8)]
        assert per_length[0].t_rel_pct == pytest.approx(2.0 * 5.5 / 5.0, rel=1e-9)
        assert per_length[1].t_rel_pct == pytest.approx(2.0 * 10.5 / 10.0, rel=1e-9)
        assert d.t_rel_pct == pytest.approx((9 * 2.2 + 8 * 2.1) / 17, rel=1e-9)  # pooled over segments
        assert d.r_rel_deg_per_100m == 0.0
        np.testing.assert_array_equal(d.last - d.first, np.tile([11, 21], 9)[:17])

    def test_constant_yaw_rate_error(self):
        # 0.03 deg of extra yaw per metre = 3 deg / 100 m; a segment of k steps has k · 0.015 deg.
        n, rate_deg_per_m, lengths = 201, 0.03, (10.0, 20.0, 40.0)
        gt = straight(n)
        est = with_step_error(gt, make_pose(yaw(np.deg2rad(rate_deg_per_m * H)), np.zeros(3)))
        d = segment_drift(gt, est, lengths)
        for p in d.per_length():
            assert p.r_rel_deg_per_100m == pytest.approx(100 * rate_deg_per_m * (p.length_m + H) / p.length_m,
                                                         rel=1e-6)
        # A 100 m line, starts every 5 m: dist[first] + L < 100 m leaves 18, 16 and 12 starts.
        assert [p.count for p in d.per_length()] == [18, 16, 12]
        expected = 100 * rate_deg_per_m * (18 * 10.5 / 10 + 16 * 20.5 / 20 + 12 * 40.5 / 40) / 46
        assert d.r_rel_deg_per_100m == pytest.approx(expected, rel=1e-6)
        assert d.t_rel_pct > 0  # the estimate curves away, too

    def test_yaw_rate_error_on_a_turning_path(self):
        # Ground truth turning 1 deg a step (yaw only), 0.5 m steps; every estimated step turns 0.02 deg
        # more.  Yaw rotations commute, so a k-step segment is off by k · 0.02 deg.  L = 2.3 m is no
        # multiple of the step: every segment has ceil(2.3 / 0.5) = 5 steps.
        n, extra = 120, np.deg2rad(0.02)
        gt = chain(np.eye(4), np.repeat(make_pose(yaw(np.deg2rad(1.0)), np.array([0.0, 0.0, H]))[None], n - 1, 0))
        est = with_step_error(gt, make_pose(yaw(extra), np.zeros(3)))
        d = segment_drift(gt, est, (2.3,))
        np.testing.assert_array_equal(d.last - d.first, 5)
        assert d.r_rel_deg_per_100m == pytest.approx(100 * np.rad2deg(5 * extra) / 2.3, rel=1e-6)

    def test_perfect_and_rigidly_moved_estimates(self):
        gt = wavy_poses(300)
        lengths = (1.0, 3.0)
        rigid = make_pose(exp_so3(np.array([0.3, -1.0, 0.2])), np.array([5.0, -2.0, 1.0]))
        for est in (gt, rigid @ gt):  # a rigid change of the world frame leaves every segment unchanged
            d = segment_drift(gt, est, lengths)
            assert d.available and d.t_rel_pct < 1e-9 and d.r_rel_deg_per_100m < 1e-4


class TestSegmentEnds:
    def test_pauses_do_not_end_a_segment(self):
        # Poses 1–3 and 5–7 are repeated (the camera stood still): the path does not grow there.
        dist = np.array([0.0, 1.0, 1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 4.0])
        first = np.arange(dist.size)
        # From pose 0, poses 1–3 are exactly 1 m on, not beyond: the 1 m segment ends at pose 4.
        np.testing.assert_array_equal(segment_ends(dist, first, 1.0), [4, 5, 5, 5, 8, -1, -1, -1, -1])
        np.testing.assert_array_equal(segment_ends(dist, first, 0.5), [1, 4, 4, 4, 5, 8, 8, 8, -1])
        # Exactly L further is not enough: the end must be strictly beyond.
        np.testing.assert_array_equal(segment_ends(dist, np.array([0]), 4.0), [-1])
        np.testing.assert_array_equal(segment_ends(dist, np.array([0]), 3.5), [8])

    def test_path_with_pauses_as_the_devkit(self):
        # A straight 0.5 m-step path that stops for a while at three places.
        moving = straight(40)
        poses = np.concatenate([moving[:7], np.repeat(moving[7:8], 6, 0), moving[8:20],
                                np.repeat(moving[20:21], 13, 0), moving[21:], np.repeat(moving[-1:], 4, 0)])
        dist = path_distances(poses[:, :3, 3])
        assert dist[-1] == 39 * H and np.all(np.diff(dist) >= 0)
        est = with_step_error(poses, make_pose(yaw(1e-3), np.array([1e-3, 0.0, 0.0])))
        d = segment_drift(poses, est, (1.0, 4.0, 10.0))
        ref = devkit_errors(poses, est, (1.0, 4.0, 10.0))
        np.testing.assert_array_equal(np.c_[d.first, d.last], [(f, last) for f, last, *_ in ref])
        # From start 0 the 4 m segment ends at the first pose past 4 m, moving[9] (4.5 m), which comes
        # after the six copies of moving[7]: pose 14.  Start 20 is moving[15] (7.5 m); its 4 m segment
        # ends at moving[24] (12 m), after the 13 copies of moving[20]: pose 41.
        assert d.last[(d.first == 0) & (d.length_m == 4.0)][0] == 14
        assert d.last[(d.first == 20) & (d.length_m == 4.0)][0] == 41


class TestDevkitEquality:
    @pytest.mark.parametrize("seed", [0, 1])
    def test_equal_to_the_devkit_loops(self, seed):
        rng = np.random.default_rng(seed)
        gt = wavy_poses(400, seed=seed)
        gt = np.concatenate([gt[:150], np.repeat(gt[150:151], 25, 0), gt[150:]])  # a pause
        steps = make_pose(exp_so3(rng.normal(0, 2e-3, (len(gt) - 1, 3))), rng.normal(0, 3e-3, (len(gt) - 1, 3)))
        est = chain(gt[0], (np.linalg.inv(gt[:-1]) @ gt[1:]) @ steps)
        lengths = (0.7, 2.0, 5.0, 11.0)
        d = segment_drift(gt, est, lengths)
        ref = np.array(devkit_errors(gt, est, lengths))
        assert d.first.size == len(ref) > 100
        np.testing.assert_array_equal(np.c_[d.first, d.last], ref[:, :2])
        np.testing.assert_array_equal(d.length_m, ref[:, 2])
        np.testing.assert_allclose(d.t_err, ref[:, 3], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(d.r_err, ref[:, 4], rtol=1e-6, atol=1e-12)
        # saveStats / kitti-odom-eval: plain means over all segments, t in %, r in deg / 100 m.
        assert d.t_rel_pct == pytest.approx(100 * ref[:, 3].mean(), rel=1e-9)
        assert d.r_rel_deg_per_100m == pytest.approx(ref[:, 4].mean() / np.pi * 180 * 100, rel=1e-6)
        for p in d.per_length():
            sel = ref[:, 2] == p.length_m
            assert p.count == sel.sum()
            assert p.t_rel_pct == pytest.approx(100 * ref[sel, 3].mean(), rel=1e-9)


class TestOmitted:
    def test_path_not_longer_than_the_shortest_length(self):
        gt = straight(21)  # 10 m
        for lengths in ((10.0, 20.0), (100.0,)):  # equal to the shortest: still no segment (strict >)
            d = segment_drift(gt, gt, lengths)
            assert not d.available and d.path_length_m == 10.0
            assert math.isnan(d.t_rel_pct) and d.per_length() == []
        assert segment_drift(gt, gt, (9.9, 20.0)).available

    def test_metrics_dict_has_segments_only_when_there_are_some(self):
        gt = straight(61)  # 30 m
        est = with_step_error(gt, make_pose(yaw(1e-3), np.array([0.0, 0.0, 1e-3])))
        assert "segments" not in evaluate(timed(gt), timed(est), align="none").to_dict()  # KITTI's 100–800 m
        m = evaluate(timed(gt), timed(est), align="none", segment_lengths=(5.0, 10.0, 50.0))
        seg = m.to_dict()["segments"]
        assert list(seg) == ["lengths_m", "step", "path_length_m", "count", "t_rel_pct", "r_rel_deg_per_100m",
                             "per_length"]
        assert seg["lengths_m"] == [5.0, 10.0, 50.0] and seg["step"] == SEGMENT_STEP
        assert seg["path_length_m"] == 30.0
        assert [p["length_m"] for p in seg["per_length"]] == [5.0, 10.0]  # no 50 m segment on 30 m
        assert seg["count"] == sum(p["count"] for p in seg["per_length"])
        assert seg["t_rel_pct"] == m.segments.t_rel_pct


class TestSimilarityAlignment:
    def test_sim3_removes_a_scale_error(self):
        gt = wavy_poses(200)
        est = gt.copy()
        est[:, :3, 3] *= 0.5
        lengths = (1.0, 2.0)
        assert evaluate(timed(gt), timed(est), segment_lengths=lengths).segments.t_rel_pct > 10
        assert evaluate(timed(gt), timed(est), segment_lengths=lengths, align="sim3").segments.t_rel_pct < 1e-9


class TestLengths:
    def test_defaults_are_kittis(self):
        assert DEFAULT_SEGMENT_LENGTHS_M == tuple(100.0 * k for k in range(1, 9)) and SEGMENT_STEP == 10

    def test_parse_and_format(self):
        assert parse_lengths("4, 1,2.5") == (1.0, 2.5, 4.0)
        assert format_lengths((1.0, 2.5, 100.0)) == "1,2.5,100"
        assert parse_lengths(format_lengths(DEFAULT_SEGMENT_LENGTHS_M)) == DEFAULT_SEGMENT_LENGTHS_M

    @pytest.mark.parametrize("text, message", [
        ("1,x", "comma-separated"), ("", "at least one"), ("0,1", "> 0"), ("1,nan", "> 0"), ("2,2", "distinct"),
    ])
    def test_bad_lengths(self, text, message):
        with pytest.raises(InputError, match=message):
            parse_lengths(text)

    def test_bad_step_and_shapes(self):
        gt = straight(5)
        with pytest.raises(InputError, match="step"):
            segment_drift(gt, gt, (1.0,), step=0)
        with pytest.raises(InputError, match="equal N"):
            segment_drift(gt, gt[:-1], (1.0,))
        assert check_lengths([3, 1]) == (1.0, 3.0)
