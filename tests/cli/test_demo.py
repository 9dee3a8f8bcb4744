"""``omnivo demo``: a real run on a tiny sequence, the out folder, the summary, the error paths."""

from __future__ import annotations

import contextlib
import io
import json
import shutil

import numpy as np
import pytest

from omnivo.cli import demo
from omnivo.cli.main import main
from omnivo.errors import SequenceError
from omnivo.synth.sequence import SequenceConfig, generate_sequence

FRAMES = 3
SEED = 1


def test_sample_sequence_found():
    path = demo.sample_sequence_path()
    assert path.parts[-3:] == ("omnivo", "data", "sample")
    assert (path / demo.CALIB_FILE).is_file()


def test_missing_sample_is_a_sequence_error(tmp_path, monkeypatch):
    fake_package = tmp_path / "site" / "omnivo" / "__init__.py"
    monkeypatch.setattr(demo.omnivo, "__file__", str(fake_package))
    with pytest.raises(SequenceError, match="sample sequence is missing.*--sequence"):
        demo.sample_sequence_path()


def test_bad_rerun_mode_fails_before_running(tmp_path, capsys):
    status = main(["demo", "--out", str(tmp_path / "out"), "--rerun", "save:run.txt"])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("omnivo: error: --rerun") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_max_frames_below_one_is_one_line(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "out"), "--max-frames", "-3"]) == 2
    assert capsys.readouterr().err.splitlines() == ["omnivo: error: --max-frames '-3': must be at least 1"]
    assert not (tmp_path / "out").exists()


def test_out_is_an_existing_file(tmp_path, capsys):
    out = tmp_path / "taken"
    out.write_text("")
    assert main(["demo", "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [f"omnivo: error: --out {out}: an existing file, not a folder"]


@pytest.fixture(scope="module")
def tiny_sequence(tmp_path_factory):
    """A 3-frame rendered indoor sequence at the default 512 × 256 (the synthetic world, ~3 s)."""
    root = tmp_path_factory.mktemp("seq") / "tiny"
    generate_sequence(root, SequenceConfig(frames=FRAMES, seed=SEED, extras=False))
    return root


@pytest.fixture(scope="module")
def demo_run(tiny_sequence, tmp_path_factory):
    """``omnivo demo`` on the tiny sequence with a saved rerun recording → (status, out, rrd, stdout)."""
    out = tmp_path_factory.mktemp("demo") / "out"
    rrd = out / "live.rrd"
    argv = ["demo", "--sequence", str(tiny_sequence), "--out", str(out), "--rerun", f"save:{rrd}"]
    with contextlib.redirect_stdout(io.StringIO()) as stdout:
        status = main(argv)
    return status, out, rrd, stdout.getvalue()


@pytest.mark.slow  # end to end: omnivo demo
class TestDemoRun:
    def test_status_and_run_outputs(self, demo_run):
        status, out, _, _ = demo_run
        assert status == 0
        for name in ("trajectory.tum", "trajectory_kitti.txt", "frames.jsonl", "run.json"):
            assert (out / name).is_file(), name
        assert len((out / "frames.jsonl").read_text().splitlines()) == FRAMES
        assert len(np.loadtxt(out / "trajectory.tum", ndmin=2)) == FRAMES

    def test_report_matches_run_json(self, demo_run):
        _, out, _, _ = demo_run
        report = out / demo.REPORT_DIR
        metrics = json.loads((report / "metrics.json").read_text())
        run_metrics = json.loads((out / "run.json").read_text())["metrics"]
        for key in ("rte_m", "rre_deg", "rpe_full", "ate_m"):  # the run's own metrics, not a second evaluation
            assert metrics[key] == run_metrics[key] and metrics[key]["rmse"] > 0
        assert metrics["matched_poses"] == FRAMES
        assert (report / "report.md").is_file()
        assert {p.name for p in report.glob("*.png")} >= {"trajectory_top.png", "relative_errors.png"}

    def test_printed_summary(self, demo_run):
        _, out, rrd, stdout = demo_run
        metrics = json.loads((out / demo.REPORT_DIR / "metrics.json").read_text())
        run_json = json.loads((out / "run.json").read_text())
        assert f"{FRAMES} frames" in stdout
        assert f"{run_json['tracking_fps']:.1f} fps tracking" in stdout
        assert f"RTE {metrics['rte_m']['rmse']:.4f} m/frame" in stdout
        assert f"RRE {metrics['rre_deg']['rmse']:.4f} deg/frame" in stdout
        assert f"RPE {metrics['rpe_full']['rmse']:.4f}," in stdout
        assert f"ATE {metrics['ate_m']['rmse']:.4f} m" in stdout
        assert str(out / demo.REPORT_DIR / "report.md") in stdout and str(rrd) in stdout

    def test_rrd_has_every_frame_and_the_final_trajectory(self, demo_run):
        _, out, rrd, _ = demo_run
        from rerun.chunk import RrdReader

        frames, strips = set(), []
        for chunk in RrdReader(rrd).stream():
            batch = chunk.to_record_batch()
            if chunk.entity_path == "/images/bottom":
                frames.update(batch.column("frame").to_pylist())
            if chunk.entity_path == "/world/trajectory/estimate":
                strips += list(zip(batch.column("frame").to_pylist(), batch.column("LineStrips3D:strips").to_pylist()))
        assert frames == set(range(FRAMES))
        optimised = np.loadtxt(out / "trajectory.tum", ndmin=2)[:, 1:4]
        last = [np.array(strip[0]) for frame, strip in strips if frame == FRAMES - 1]
        assert len(last) == 2  # the live estimate of the last frame, then the optimised trajectory
        assert any(s.shape == optimised.shape and np.allclose(s, optimised, atol=1e-6) for s in last)


@pytest.mark.slow  # end to end: the demo without ground truth
def test_no_ground_truth_no_report(tiny_sequence, tmp_path):
    """Without groundtruth.tum: the run outputs and a line saying why there is no evaluation."""
    seq = tmp_path / "nogt"
    shutil.copytree(tiny_sequence, seq, ignore=shutil.ignore_patterns("groundtruth.tum", "depth", "scene.ply"))
    result = demo.run_demo(tmp_path / "out", max_frames=2, sequence=seq)
    assert result.metrics is None and result.report is None
    assert "groundtruth.tum" in result.evaluation_error
    assert not (tmp_path / "out" / demo.REPORT_DIR).exists()
    assert "no evaluation: no ground truth" in demo.format_summary(result)
    assert result.summary.frames == 2
