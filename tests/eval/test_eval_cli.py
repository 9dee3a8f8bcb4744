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
DOCUMENTED_KEYS = {"rte_m", "rre_deg", "ate_m", "matched_poses", "align", "scale", "delta", "delta_unit"}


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
