"""``omnivo demo``: a real run on a tiny sequence, the out folder, the summary, the error paths."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from omnivo.cli import demo
from omnivo.cli.main import main
from omnivo.errors import SequenceError

SAMPLE_FRAMES = 3


def test_sample_sequence_found():
    path = demo.sample_sequence_path()
    assert path.parts[-2:] == ("sequences", "sample")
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


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo on the bundled sample, first 3 frames, with a saved rerun recording."""
    pytest.importorskip("omnivo.vo.run", reason="the odometry (omnivo.vo.run) is not there yet")
    out = tmp_path_factory.mktemp("demo") / "out"
    rrd = out / "live.rrd"
    status = main(["demo", "--out", str(out), "--max-frames", str(SAMPLE_FRAMES), "--rerun", f"save:{rrd}"])
    return status, out, rrd


class TestDemoRun:
    def test_status_and_out_folder(self, demo_run):
        status, out, _ = demo_run
        assert status == 0
        for name in ("trajectory.tum", "frames.jsonl", "run.json"):
            assert (out / name).is_file(), name
        lines = (out / "frames.jsonl").read_text().splitlines()
        assert len(lines) == SAMPLE_FRAMES
        assert len(np.loadtxt(out / "trajectory.tum", ndmin=2)) == SAMPLE_FRAMES

    def test_report(self, demo_run):
        _, out, _ = demo_run
        report = out / demo.REPORT_DIR
        metrics = json.loads((report / "metrics.json").read_text())
        for key in ("rte_m", "rre_deg", "ate_m"):
            assert np.isfinite(metrics[key]["rmse"])
        assert metrics["matched_poses"] == SAMPLE_FRAMES
        assert (report / "report.md").is_file()
        assert len(list(report.glob("*.png"))) >= 4

    def test_rrd_has_every_frame(self, demo_run):
        _, _, rrd = demo_run
        from rerun.chunk import RrdReader

        frames = set()
        for chunk in RrdReader(rrd).stream():
            if chunk.entity_path == "/images/bottom":
                frames.update(chunk.to_record_batch().column("frame").to_pylist())
        assert frames == set(range(SAMPLE_FRAMES))


def test_summary_lines(demo_run, capsys):
    """What the command prints, on the real result of the demo (re-run through run_demo)."""
    _, out, _ = demo_run
    result = demo.run_demo(out.parent / "again", max_frames=SAMPLE_FRAMES)
    text = demo.format_summary(result)
    assert f"{SAMPLE_FRAMES} frames" in text and "fps end to end" in text
    assert f"RTE {result.metrics.rte.stats.rmse:.4f} m" in text
    assert str(Path(result.report.report_md)) in text
    assert result.rrd is None
