"""omnivo.eval.batch and tools/eval_rte_rre.py: many runs into one Markdown and one CSV table."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from eval_synthetic import stamps, wavy_poses, with_step_error
from omnivo.errors import ConfigError
from omnivo.eval import batch
from omnivo.eval.files import evaluate_files
from omnivo.geometry.poses import make_pose
from omnivo.io.trajectory import write_tum

N = 25


@pytest.fixture
def layout(tmp_path):
    """runs/seqA/{good,worse}/trajectory.tum, runs/seqA/crashed/ (no file), runs/seqB/good (no GT)."""
    gt = wavy_poses(N)
    (tmp_path / "sequences" / "seqA").mkdir(parents=True)
    write_tum(tmp_path / "sequences" / "seqA" / "groundtruth.tum", stamps(N), gt)
    for method, drift in (("good", 0.001), ("worse", 0.01)):
        folder = tmp_path / "runs" / "seqA" / method
        folder.mkdir(parents=True)
        write_tum(folder / "trajectory.tum", stamps(N), with_step_error(gt, make_pose(np.eye(3), [drift, 0, 0])))
    (tmp_path / "runs" / "seqA" / "crashed").mkdir()
    (tmp_path / "runs" / "seqB" / "good").mkdir(parents=True)
    write_tum(tmp_path / "runs" / "seqB" / "good" / "trajectory.tum", stamps(N), gt)
    return tmp_path


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("eval_rte_rre")


def test_tool_on_layout(layout, tool, capsys):
    out = layout / "tables"
    assert tool.main(["--runs", str(layout / "runs"), "--sequences", str(layout / "sequences"),
                      "--out", str(out), "--segment-lengths", "1,2"]) == 0
    md = (out / "rte_rre.md").read_text()
    assert md in capsys.readouterr().out
    rows = list(csv.DictReader(io.StringIO((out / "rte_rre.csv").read_text())))
    assert [(r["sequence"], r["method"]) for r in rows] == [
        ("seqA", "crashed"), ("seqA", "good"), ("seqA", "worse"), ("seqB", "good")
    ]
    crashed, good, worse, no_gt = rows
    assert "crashed/trajectory.tum does not exist" in crashed["error"] and crashed["rte_rmse_m"] == ""
    assert "seqB/groundtruth.tum does not exist" in no_gt["error"]
    expected = evaluate_files(layout / "sequences/seqA/groundtruth.tum", layout / "runs/seqA/good/trajectory.tum",
                              segment_lengths=(1.0, 2.0))
    assert float(good["rte_rmse_m"]) == pytest.approx(expected.rte.stats.rmse, rel=1e-12)
    assert float(good["ate_max_m"]) == pytest.approx(expected.ate.stats.max, rel=1e-12)
    assert float(good["rpe_full_rmse"]) == pytest.approx(expected.rpe_full.stats.rmse, rel=1e-12)
    assert float(good["t_rel_pct"]) == pytest.approx(expected.segments.t_rel_pct, rel=1e-12)
    assert float(good["r_rel_deg_per_100m"]) == pytest.approx(expected.segments.r_rel_deg_per_100m, rel=1e-12)
    assert int(good["segments"]) == expected.segments.first.size
    assert float(worse["rte_rmse_m"]) == pytest.approx(10 * float(good["rte_rmse_m"]), rel=1e-6)
    assert int(good["matched_poses"]) == N and good["error"] == ""
    md_lines = md.splitlines()
    assert len(md_lines) == 2 + len(rows)
    assert f"| seqA | good | {N} | {expected.rte.stats.rmse:.6f} |" in md
    assert "| RPE rmse | ATE rmse (m) | t_rel (%) | r_rel (deg/100 m) | note |" in md
    assert (f"| {expected.rpe_full.stats.rmse:.6f} | {expected.ate.stats.rmse:.6f} | "
            f"{expected.segments.t_rel_pct:.4f} | {expected.segments.r_rel_deg_per_100m:.4f} |") in md


def test_markdown_and_csv_without_segments(layout):
    # The default KITTI lengths (100–800 m) are far longer than these paths of about 10 m.
    entries = batch.discover_runs(layout / "runs", layout / "sequences")
    rows = [r for r in batch.evaluate_many(entries, progress=False) if r.metrics is not None]
    assert rows and all("segments" not in r.metrics for r in rows)
    assert f"| {batch.NO_SEGMENTS} | {batch.NO_SEGMENTS} |  |" in batch.rows_to_markdown(rows)
    records = list(csv.DictReader(io.StringIO(batch.rows_to_csv(rows))))
    assert all(r["t_rel_pct"] == r["segments"] == "" and r["rpe_full_rmse"] for r in records)


def test_tool_nothing_evaluated(tmp_path, tool, capsys):
    (tmp_path / "runs" / "s" / "m").mkdir(parents=True)
    assert tool.main(["--runs", str(tmp_path / "runs"), "--sequences", str(tmp_path), "--out",
                      str(tmp_path / "o")]) == tool.EXIT_NOTHING_EVALUATED


@pytest.mark.parametrize("suffix", [".yaml", ".csv"])
def test_listing(layout, suffix):
    runs = [("seqA", "good", "sequences/seqA/groundtruth.tum", "runs/seqA/good/trajectory.tum"),
            ("seqA", "gone", "sequences/seqA/groundtruth.tum", "runs/seqA/gone.tum")]
    listing = layout / f"runs{suffix}"
    if suffix == ".csv":
        listing.write_text("sequence,method,gt,est\n" + "".join(",".join(r) + "\n" for r in runs))
    else:
        listing.write_text("runs:\n" + "".join(
            f"  - {{sequence: {s}, method: {m}, gt: {g}, est: {e}}}\n" for s, m, g, e in runs))
    entries = batch.read_listing(listing)
    assert entries[0] == batch.EvalEntry("seqA", "good", layout / runs[0][2], layout / runs[0][3])
    rows = batch.evaluate_many(entries, progress=False)
    assert rows[0].metrics["matched_poses"] == N and rows[1].error and "gone.tum" in rows[1].error


def test_listing_unknown_key(tmp_path):
    listing = tmp_path / "runs.yaml"
    listing.write_text("- {sequence: a, method: b, gt: g.tum, est: e.tum, colour: red}\n")
    with pytest.raises(ConfigError, match="runs.yaml: run 1 has the unknown key 'colour'"):
        batch.read_listing(listing)
