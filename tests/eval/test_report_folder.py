"""omnivo.viz.report: the report folder (metrics.json, figures, report.md) and the metrics table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eval_synthetic import timed, untimed, wavy_poses, with_step_error
from omnivo.viz.report import FIGURES, format_metrics_table, write_report
from omnivo.eval.trajectory import evaluate
from omnivo.geometry.poses import exp_so3, make_pose

N = 40


@pytest.fixture(scope="module")
def metrics():
    gt = wavy_poses(N)
    E = make_pose(exp_so3(np.array([0.0, 0.01, 0.0])), np.array([0.002, 0.0, 0.001]))
    return evaluate(timed(gt), timed(with_step_error(gt, E)), align="sim3")


def test_report_folder(tmp_path, metrics):
    report = write_report(metrics, tmp_path / "out", gt_name="gt.tum", est_name="est.tum")
    summary = json.loads(report.metrics_json.read_text())
    assert summary == {**json.loads(json.dumps(metrics.to_dict())), "files": {"gt": "gt.tum", "estimate": "est.tum"}}
    assert sorted(p.name for p in report.folder.iterdir()) == sorted(
        ["metrics.json", "report.md", *(name for name, _ in FIGURES.values())]
    )
    md = report.report_md.read_text()
    for name, caption in FIGURES.values():
        assert (report.folder / name).stat().st_size > 0
        assert f"![{caption}]({name})" in md
    assert "`gt.tum`" in md and "`est.tum`" in md and "alignment sim3, scale" in md
    assert f"| RRE (deg) | {metrics.rre.stats.rmse:.6f} |" in md


def test_text_table_has_every_statistic(metrics):
    lines = format_metrics_table(metrics).splitlines()
    assert lines[0].split() == ["metric", "rmse", "mean", "median", "max", "count"]
    ate = lines[3].split()
    assert ate[:2] == ["ATE", "(m)"]
    assert [float(x) for x in ate[2:6]] == pytest.approx(
        [metrics.ate.stats.rmse, metrics.ate.stats.mean, metrics.ate.stats.median, metrics.ate.stats.max], abs=1e-6
    )
    assert int(ate[6]) == N


def test_untimed_report_uses_pose_index(tmp_path):
    gt = wavy_poses(N)
    m = evaluate(untimed(gt), untimed(gt))
    report = write_report(m, tmp_path, est_name="est.kitti")
    assert "by index" in report.report_md.read_text()
