"""omnivo.viz.report: the report folder (metrics.json, figures, report.md) and the metrics table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eval_synthetic import timed, untimed, wavy_poses, with_step_error
from omnivo.viz.report import FIGURES, format_metrics_table, format_segment_table, write_report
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
    # The path is far shorter than KITTI's 100 m: every figure but the segment one.
    figures = {key: value for key, value in FIGURES.items() if key != "segment_errors"}
    assert sorted(p.name for p in report.folder.iterdir()) == sorted(
        ["metrics.json", "report.md", *(name for name, _ in figures.values())]
    )
    md = report.report_md.read_text()
    for name, caption in figures.values():
        assert (report.folder / name).stat().st_size > 0
        assert f"![{caption}]({name})" in md
    assert "`gt.tum`" in md and "`est.tum`" in md and "alignment sim3, scale" in md
    assert f"| RRE (deg) | {metrics.rre.stats.rmse:.6f} |" in md
    assert f"| RPE (full) | {metrics.rpe_full.stats.rmse:.6f} |" in md
    assert "segment drift: none, the ground-truth path" in md and "segment_errors.png" not in md


def test_report_with_segments(tmp_path):
    gt = wavy_poses(N)
    E = make_pose(exp_so3(np.array([0.0, 0.01, 0.0])), np.array([0.002, 0.0, 0.001]))
    m = evaluate(timed(gt), timed(with_step_error(gt, E)), segment_lengths=(1.0, 2.0, 3.0))
    report = write_report(m, tmp_path)
    assert set(report.figures) == set(FIGURES) and report.figures["segment_errors"].stat().st_size > 0
    md = report.report_md.read_text()
    assert "![Segment drift against segment length](segment_errors.png)" in md
    assert f"t_rel {m.segments.t_rel_pct:.4f} %" in md
    assert "| length (m) | segments | t_rel (%) | r_rel (deg/100 m) |" in md
    assert json.loads(report.metrics_json.read_text())["segments"]["count"] == m.segments.first.size
    text = format_segment_table(m.segments).splitlines()
    assert text[1].split() == ["length", "(m)", "segments", "t_rel", "(%)", "r_rel", "(deg/100", "m)"]
    assert [line.split()[0] for line in text[2:]] == ["1", "2", "3", "all"]


def test_text_table_has_every_statistic(metrics):
    lines = format_metrics_table(metrics).splitlines()
    assert lines[0].split() == ["metric", "rmse", "mean", "median", "max", "count"]
    assert [line.split()[0] for line in lines[1:]] == ["RTE", "RRE", "RPE", "ATE"]
    ate = lines[4].split()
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
