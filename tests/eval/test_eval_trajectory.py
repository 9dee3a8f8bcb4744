"""omnivo.eval.trajectory on synthetic trajectories with known errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eval_synthetic import T0, stamps, timed, untimed, wavy_poses, with_step_error
from omnivo.errors import InputError
from omnivo.eval.trajectory import ErrorStats, TrajectoryMetrics, associate, evaluate
from omnivo.geometry.poses import exp_so3, make_pose

N = 60
STEP_ANGLE_DEG = 0.7
STEP_OFFSET = np.array([0.003, -0.004, 0.0])  # |.| = 5 mm


@pytest.fixture
def gt_poses():
    return wavy_poses(N)


def rigid(angle_deg=25.0, t=(0.4, -1.2, 2.0)):
    return make_pose(exp_so3(np.deg2rad(angle_deg) * np.array([0.36, 0.48, 0.8])), np.array(t))


class TestErrorStats:
    def test_known_values(self):
        s = ErrorStats.from_values(np.array([3.0, 4.0, 0.0, 5.0]))
        assert s.rmse == pytest.approx(np.sqrt(50.0 / 4.0))
        assert (s.mean, s.median, s.max, s.count) == (3.0, 3.5, 5.0, 4)


class TestEvaluate:
    def test_perfect_estimate_has_zero_errors(self, gt_poses):
        m = evaluate(timed(gt_poses), timed(gt_poses))
        assert m.matched_poses == N
        for series in (m.rte, m.rre, m.rpe_full, m.ate):
            assert series.stats.max < 1e-9

    def test_known_constant_step_error(self, gt_poses):
        # Every estimated step is the true step followed by E: each RPE pair (delta 1) equals E.
        axis = np.array([0.0, 0.6, 0.8])
        E = make_pose(exp_so3(np.deg2rad(STEP_ANGLE_DEG) * axis), STEP_OFFSET)
        m = evaluate(timed(gt_poses), timed(with_step_error(gt_poses, E)))
        assert m.rte.values.shape == (N - 1,)
        np.testing.assert_allclose(m.rte.values, np.linalg.norm(STEP_OFFSET), rtol=1e-9)
        np.testing.assert_allclose(m.rre.values, STEP_ANGLE_DEG, rtol=1e-9)
        assert m.rte.stats.rmse == pytest.approx(0.005, rel=1e-9)
        assert m.rre.stats.median == pytest.approx(STEP_ANGLE_DEG, rel=1e-9)
        # ‖E − I‖_F² = ‖t‖² + ‖R − I‖_F² = ‖t‖² + 4 (1 − cos θ): the paper's "RPE" column.
        theta = np.deg2rad(STEP_ANGLE_DEG)
        np.testing.assert_allclose(m.rpe_full.values, np.sqrt(0.005**2 + 4 * (1 - np.cos(theta))), rtol=1e-9)
        # Errors are stamped with the later pose of each pair.
        np.testing.assert_array_equal(m.rte.stamps, stamps(N)[1:])

    def test_rigid_world_change_is_removed_by_se3(self, gt_poses):
        est = rigid() @ gt_poses
        m = evaluate(timed(gt_poses), timed(est), align="se3")
        assert m.ate.stats.max < 1e-9 and m.rte.stats.max < 1e-9 and m.rre.stats.max < 1e-7
        np.testing.assert_allclose(m.T_ref_est, np.linalg.inv(rigid()), atol=1e-9)
        np.testing.assert_allclose(m.est_xyz, m.ref_xyz, atol=1e-9)
        assert m.scale == 1.0

    def test_translation_offset_without_alignment(self, gt_poses):
        offset = np.array([0.3, 0.0, -0.4])
        est = make_pose(np.eye(3), offset) @ gt_poses
        m = evaluate(timed(gt_poses), timed(est), align="none")
        np.testing.assert_allclose(m.ate.values, 0.5, rtol=1e-12)
        assert m.rte.stats.max < 1e-12
        np.testing.assert_array_equal(m.T_ref_est, np.eye(4))

    def test_sim3_recovers_scale(self, gt_poses):
        scale = 0.5
        est = gt_poses.copy()
        est[:, :3, 3] *= scale
        est = rigid() @ est
        sim3 = evaluate(timed(gt_poses), timed(est), align="sim3")
        se3 = evaluate(timed(gt_poses), timed(est), align="se3")
        assert sim3.scale == pytest.approx(1.0 / scale, rel=1e-9)
        assert sim3.ate.stats.max < 1e-9 and sim3.rte.stats.max < 1e-9
        assert se3.ate.stats.rmse > 0.1 and se3.rte.stats.rmse > 1e-3

    def test_does_not_modify_inputs(self, gt_poses):
        ref, est = timed(gt_poses), timed(rigid() @ with_step_error(gt_poses, rigid(1.0, (0.01, 0, 0))))
        before = [np.array(t.poses_se3) for t in (ref, est)]
        for align in ("se3", "sim3", "none"):
            evaluate(ref, est, align=align)
        np.testing.assert_array_equal(np.array(ref.poses_se3), before[0])
        np.testing.assert_array_equal(np.array(est.poses_se3), before[1])

    def test_delta_frames(self, gt_poses):
        m = evaluate(timed(gt_poses), timed(gt_poses), delta=3)
        assert m.rte.stats.count == (N - 1) // 3 and m.delta == 3 and isinstance(m.delta, int)
        np.testing.assert_array_equal(m.rre.stamps, stamps(N)[3::3])

    def test_delta_metres_cuts_the_estimate_path(self):
        # Straight line, 0.25 m a step; the estimate drifts 2 mm sideways per step, so 2 steps ≥ 0.5 m.
        n, step, drift = 21, 0.25, 0.002
        gt = make_pose(np.eye(3), np.stack([np.arange(n) * step, np.zeros(n), np.zeros(n)], -1))
        E = make_pose(np.eye(3), np.array([0.0, drift, 0.0]))
        m = evaluate(timed(gt), timed(with_step_error(gt, E)), delta=0.5, delta_unit="m", align="none")
        assert m.rte.stats.count == (n - 1) // 2 and m.delta_unit == "m"
        np.testing.assert_allclose(m.rte.values, 2 * drift, rtol=1e-9)
        assert m.rre.stats.max < 1e-9

    def test_association_by_timestamp(self, gt_poses):
        # Estimate at every other ground-truth time (+3 ms jitter) plus two times far from any.
        t_est = np.concatenate([stamps(N)[::2] + 0.003, [T0 - 5.0, T0 + 99.0]])
        order = np.argsort(t_est)
        est_poses = np.concatenate([gt_poses[::2], gt_poses[:2]])[order]
        m = evaluate(timed(gt_poses), timed(est_poses, t_est[order]))
        assert m.matched_poses == N // 2 and m.timed
        assert m.ate.stats.max < 1e-9
        np.testing.assert_allclose(m.stamps, stamps(N)[::2] + 0.003)
        with pytest.raises(InputError, match="match"):
            evaluate(timed(gt_poses), timed(gt_poses, stamps(N) + 0.05))

    def test_association_by_index(self, gt_poses):
        ref, est, times, is_timed = associate(untimed(gt_poses), untimed(gt_poses))
        np.testing.assert_array_equal(times, np.arange(N))
        assert not is_timed and ref is not est
        # With one timed side its timestamps are used.
        assert associate(timed(gt_poses), untimed(gt_poses))[3]
        with pytest.raises(InputError, match="by index.*60.*59"):
            evaluate(untimed(gt_poses, name="gt.kitti"), untimed(gt_poses[:-1], name="est.kitti"))

    @pytest.mark.parametrize(
        "kwargs, message",
        [
            ({"align": "affine"}, "align"),
            ({"delta_unit": "d"}, "delta_unit"),
            ({"delta": 1.5}, "integer"),
            ({"delta": 0}, "delta must be > 0"),
            ({"max_diff": -1.0}, "max_diff"),
            ({"delta": 100}, "delta 100"),
        ],
    )
    def test_bad_arguments(self, gt_poses, kwargs, message):
        with pytest.raises(InputError, match=message):
            evaluate(timed(gt_poses), timed(gt_poses), **kwargs)

    def test_degenerate_alignment(self):
        same = np.repeat(np.eye(4)[None], 5, axis=0)
        with pytest.raises(InputError, match="se3-align"):
            evaluate(timed(same), timed(same))


class TestRpeFull:
    """RPE (full) = evo's ``metrics.RPE`` with ``PoseRelation.full_transformation``: ‖E − I‖, unitless."""

    @pytest.mark.parametrize("align, delta, unit", [("se3", 1, "f"), ("sim3", 2, "f"), ("none", 0.5, "m")])
    def test_equal_to_evo_api(self, gt_poses, align, delta, unit):
        from evo.core import metrics, sync
        from evo.core.units import Unit

        E = make_pose(exp_so3(np.array([0.004, -0.01, 0.02])), np.array([0.01, 0.003, -0.02]))
        ref, est = timed(gt_poses), timed(with_step_error(gt_poses, E))
        est.scale(0.9)
        m = evaluate(ref, est, delta=delta, delta_unit=unit, align=align)
        evo_ref, evo_est = sync.associate_trajectories(ref, est)
        if align == "sim3":
            evo_est.align(evo_ref, correct_scale=True)
        rpe = metrics.RPE(metrics.PoseRelation.full_transformation, delta, {"f": Unit.frames, "m": Unit.meters}[unit])
        rpe.process_data((evo_ref, evo_est))
        np.testing.assert_array_equal(m.rpe_full.values, rpe.error)
        stats = rpe.get_all_statistics()
        for name in ("rmse", "mean", "median", "max"):
            assert getattr(m.rpe_full.stats, name) == pytest.approx(stats[name], rel=1e-12)
        assert m.rpe_full.stats.count == m.rte.stats.count
        np.testing.assert_array_equal(m.rpe_full.stamps, m.rte.stamps)

    def test_close_to_the_papers_approximation(self, gt_poses):
        # sqrt(RTE² + 2 θ²) for small angles: the paper's RPE 1.30e-2 from RTE 1.24e-2 and ROE 0.127°.
        E = make_pose(exp_so3(np.deg2rad(0.127) * np.array([0.0, 1.0, 0.0])), np.array([0.0124, 0.0, 0.0]))
        m = evaluate(timed(gt_poses), timed(with_step_error(gt_poses, E)))
        assert m.rpe_full.stats.rmse == pytest.approx(np.hypot(0.0124, np.sqrt(2) * np.deg2rad(0.127)), rel=1e-6)
        assert f"{m.rpe_full.stats.rmse:.2e}" == "1.28e-02"


class TestToDict:
    def test_documented_keys_json_ready(self, gt_poses):
        m = evaluate(timed(gt_poses), timed(rigid() @ gt_poses), align="sim3")
        d = json.loads(json.dumps(m.to_dict()))
        assert list(d) == ["rte_m", "rre_deg", "rpe_full", "ate_m", "matched_poses", "align", "scale", "delta",
                           "delta_unit"]  # no "segments": the path is far shorter than 100 m
        for key in ("rte_m", "rre_deg", "rpe_full", "ate_m"):
            assert list(d[key]) == ["rmse", "mean", "median", "max", "count"]
        assert d["rte_m"]["count"] == N - 1 and d["ate_m"]["count"] == N == d["matched_poses"]
        assert (d["align"], d["delta"], d["delta_unit"]) == ("sim3", 1, "f")
        assert d["ate_m"]["rmse"] == m.ate.stats.rmse

    def test_is_frozen(self, gt_poses):
        m = evaluate(timed(gt_poses), timed(gt_poses))
        assert isinstance(m, TrajectoryMetrics)
        with pytest.raises(AttributeError):
            m.align = "none"
