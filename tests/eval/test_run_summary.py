"""``omnivo run``'s printed summary: the paper's three columns and, on a long enough path, the segment drift."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from eval_synthetic import timed, wavy_poses, with_step_error
from omnivo.cli.run import format_summary
from omnivo.eval.trajectory import evaluate
from omnivo.geometry.poses import exp_so3, make_pose


def summary(metrics: dict) -> SimpleNamespace:
    return SimpleNamespace(frames=40, lost=0, keyframes=5, tracking_fps=20.0, end_to_end_fps=10.0,
                           metrics=metrics, map_metrics=None, out_dir="OUT")


def test_summary_lines():
    gt = wavy_poses(40)
    E = make_pose(exp_so3(np.array([0.0, 0.01, 0.0])), np.array([0.002, 0.0, 0.001]))
    short = evaluate(timed(gt), timed(with_step_error(gt, E))).to_dict()
    text = format_summary(summary(short))
    assert f"RPE {short['rpe_full']['rmse']:.4f}   ATE" in text and "segment drift" not in text
    long = evaluate(timed(gt), timed(with_step_error(gt, E)), segment_lengths=(1.0, 2.0)).to_dict()
    seg = long["segments"]
    assert (f"segment drift t_rel {seg['t_rel_pct']:.4f} %   r_rel {seg['r_rel_deg_per_100m']:.4f} deg/100 m   "
            f"(KITTI: {seg['count']} segments of 1,2 m)") in format_summary(summary(long))
