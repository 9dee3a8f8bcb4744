"""``omnivo eval`` through the CLI entry point."""

from __future__ import annotations

import json

import numpy as np

from eval_synthetic import stamps, wavy_poses, with_step_error
from omnivo.cli.main import EXIT_ERROR, main
from omnivo.eval.files import evaluate_files
from omnivo.geometry.poses import exp_so3, make_pose
from omnivo.io.trajectory import write_kitti, write_tum

N = 30
DOCUMENTED_KEYS = {"rte_m", "rre_deg", "rpe_full", "ate_m", "matched_poses", "align", "scale", "delta", "delta_unit"}
SEGMENT_KEYS = {"lengths_m", "t_rel_pct", "r_rel_deg_per_100m", "per_length"}


def write_pair(folder, writer, suffix):
    gt = wavy_poses(N)
    est = with_step_error(gt, make_pose(exp_so3(np.array([0.0, 0.02, 0.0])), np.array([0.01, 0.0, 0.0])))
    paths = folder / f"gt.{suffix}", folder / f"est.{suffix}"
    for path, poses in zip(paths, (gt, est)):
        writer(path, poses)
    return paths


def test_eval_writes_metrics_json(tmp_path, capsys):
    gt, est = write_pair(tmp_path, lambda p, T: write_tum(p, stamps(N), T), "tum")
    out = tmp_path / "report"
    assert main(["eval", str(gt), str(est), "--out", str(out), "--align", "sim3"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert DOCUMENTED_KEYS <= set(summary)
    expected = json.loads(json.dumps(evaluate_files(gt, est, align="sim3").to_dict()))
    assert {k: summary[k] for k in DOCUMENTED_KEYS} == expected
    assert (out / "report.md").is_file() and (out / "trajectory_top.png").stat().st_size > 0
    printed = capsys.readouterr().out
    assert "RTE (m)" in printed and f"{expected['rre_deg']['rmse']:.6f}" in printed
    assert f"RPE (full)  {expected['rpe_full']['rmse']:.6f}" in printed
    # The 12.7 m path is shorter than KITTI's 100 m: no segments, and the output says why.
    assert "segments" not in summary and "shorter ones with --segment-lengths" in printed
    report = (out / "report.md").read_text()
    assert "segment drift: none" in report and not (out / "segment_errors.png").exists()


def test_segment_lengths_option(tmp_path, capsys):
    gt, est = write_pair(tmp_path, lambda p, T: write_tum(p, stamps(N), T), "tum")
    out = tmp_path / "report"
    assert main(["eval", str(gt), str(est), "--out", str(out), "--segment-lengths", "1,2,4,8"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    segments = summary["segments"]
    assert SEGMENT_KEYS <= set(segments) and segments["lengths_m"] == [1.0, 2.0, 4.0, 8.0]
    expected = evaluate_files(gt, est, segment_lengths=(1, 2, 4, 8)).segments
    assert segments["t_rel_pct"] == expected.t_rel_pct and segments["r_rel_deg_per_100m"] == expected.r_rel_deg_per_100m
    assert [p["length_m"] for p in segments["per_length"]] == [1.0, 2.0, 4.0, 8.0]
    assert all(set(p) == {"length_m", "count", "t_rel_pct", "r_rel_deg_per_100m"} for p in segments["per_length"])
    printed = capsys.readouterr().out
    assert f"t_rel {expected.t_rel_pct:.4f} %" in printed and "r_rel (deg/100 m)" in printed
    report = (out / "report.md").read_text()
    assert "![Segment drift against segment length](segment_errors.png)" in report
    assert f"| 8 | {expected.per_length()[-1].count} | {expected.per_length()[-1].t_rel_pct:.4f} |" in report
    assert (out / "segment_errors.png").stat().st_size > 0


def test_bad_segment_lengths(tmp_path, capsys):
    gt, est = write_pair(tmp_path, lambda p, T: write_tum(p, stamps(N), T), "tum")
    assert main(["eval", str(gt), str(est), "--segment-lengths", "1,-2"]) == EXIT_ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "segment lengths must be finite and > 0 m, got -2" in err


def test_eval_delta_in_metres(tmp_path, capsys):
    gt, est = write_pair(tmp_path, lambda p, T: write_tum(p, stamps(N), T), "tum")
    assert main(["eval", str(gt), str(est), "--delta", "0.5", "--delta-unit", "m"]) == 0
    assert "delta = 0.5 m of path" in capsys.readouterr().out


def test_eval_kitti_by_index(tmp_path, capsys):
    gt, est = write_pair(tmp_path, write_kitti, "kitti")
    assert main(["eval", str(gt), str(est), "--format", "kitti"]) == 0
    assert f"{N} poses matched by index" in capsys.readouterr().out


def test_bad_file_is_one_line_error(tmp_path, capsys):
    gt, _ = write_pair(tmp_path, lambda p, T: write_tum(p, stamps(N), T), "tum")
    bad = tmp_path / "est.tum"
    bad.write_text("1.0 2.0 3.0\n")
    assert main(["eval", str(gt), str(bad)]) == EXIT_ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err and "line 1" in err
