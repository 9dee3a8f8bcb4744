"""Runs that survive crashes and hours: ``kill -9`` leaves a valid trajectory.tum, ``--resume``
continues a killed run to the trajectory of an uninterrupted one, the outputs are replaced
atomically at the end, and what the run holds per frame stays bounded."""

import gc
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.geometry.poses import pose_to_quat
from omnivo.io.trajectory import read_tum, tum_text

from vo_scene import BoxRoom, smooth_trajectory, write_sequence

pytestmark = pytest.mark.slow  # end to end: omnivo run on rendered sequences, in a subprocess too

FRAMES = 24
KILL_AFTER = 13
"""frames.jsonl lines seen before the run is killed (the state is saved at frame 10)."""
POLL_S = 0.005
START_TIMEOUT_S = 300.0
"""How long the subprocess may take to reach KILL_AFTER frames (a loaded machine: imports)."""
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    room = BoxRoom(half_size=(4.0, 1.5, 5.0))
    return write_sequence(tmp_path_factory.mktemp("seq") / "box", room, smooth_trajectory(FRAMES), 128, 256)


@pytest.fixture(scope="module")
def straight(seq, tmp_path_factory):
    """An uninterrupted run (with the map)."""
    from omnivo.vo.run import run_sequence

    out = tmp_path_factory.mktemp("straight") / "out"
    return run_sequence(seq, out, stereo="gt", progress=False, evaluate=False)


def lines_of(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


@pytest.fixture(scope="module")
def killed(seq, tmp_path_factory):
    """``omnivo run`` in a subprocess, killed with SIGKILL once KILL_AFTER frames are in frames.jsonl
    → (out, the frames.jsonl lines and the TUM file right after the kill)."""
    out = tmp_path_factory.mktemp("killed") / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "omnivo.cli.main", "run", str(seq), "--out", str(out),
                             "--stereo", "gt", "--quiet"], env=env)
    deadline = time.monotonic() + START_TIMEOUT_S
    while len(lines_of(out / "frames.jsonl")) < KILL_AFTER and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(POLL_S)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it was killed"
    return out, lines_of(out / "frames.jsonl"), read_tum(out / "trajectory.tum")


class TestKilledRun:
    def test_leaves_a_valid_tum_file_of_every_finished_frame(self, killed):
        out, lines, (t, poses) = killed
        assert KILL_AFTER <= len(lines) < FRAMES
        assert len(lines) <= len(t) <= len(lines) + 1  # the row is written before the line
        assert [x["index"] for x in lines] == list(range(len(lines)))
        np.testing.assert_array_equal(t[:len(lines)], [x["timestamp"] for x in lines])
        trans, quat = pose_to_quat(poses[:len(lines)])
        tum = np.array([x["pose_tum"] for x in lines])
        np.testing.assert_allclose(trans, tum[:, :3], atol=1e-6)
        np.testing.assert_allclose(quat, tum[:, 3:], atol=1e-6)
        assert not (out / "run.json").exists()
        assert (out / "resume" / "state.json").is_file()

    def test_resume_gives_the_uninterrupted_trajectory_and_map(self, killed, straight, capsys):
        out = killed[0]
        assert main(["run", "--resume", str(out), "--quiet"]) == 0
        t, poses = read_tum(out / "trajectory.tum")
        assert len(t) == FRAMES == len(straight.poses)
        np.testing.assert_allclose(poses, straight.poses, atol=1e-9)
        assert [x["index"] for x in lines_of(out / "frames.jsonl")] == list(range(FRAMES))
        run = json.loads((out / "run.json").read_text())
        assert run["frames"] == FRAMES and run["resumed_at_frame"] == 11 and run["error"] is None
        assert run["keyframes"] == straight.run.keyframes
        straight_map = json.loads((straight.out_dir / "run.json").read_text())["map"]
        assert run["map"]["keyframes_fused"] == straight_map["keyframes_fused"]
        assert abs(run["map"]["vertices"] - straight_map["vertices"]) <= 1e-3 * straight_map["vertices"]
        assert not (out / "resume").exists() and not (out / "map_keyframes").exists()
        assert main(["run", "--resume", str(out), "--quiet"]) == 2  # finished: nothing to resume
        assert "no saved run state" in capsys.readouterr().err


class TestFinalOutputs:
    def test_trajectory_and_run_json_replaced_atomically(self, seq, tmp_path):
        from omnivo.vo.run import run_sequence

        out = tmp_path / "o"
        seen = {}

        class Watch:
            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                seen["inode"] = os.stat(out / "trajectory.tum").st_ino
                seen["rows"] = len(read_tum(out / "trajectory.tum")[0])

            def on_finish(self, summary):
                pass

        summary = run_sequence(seq, out, stereo="gt", build_map=False, progress=False, max_frames=5,
                               evaluate=False, observer=Watch())
        assert seen["rows"] == 5  # the live file had every frame
        assert os.stat(out / "trajectory.tum").st_ino != seen["inode"]  # a new file renamed over it
        assert (out / "trajectory.tum").read_text() == tum_text("x", summary.timestamps, summary.poses)
        assert sorted(p.name for p in out.iterdir()) == ["frames.jsonl", "run.json", "trajectory.tum",
                                                        "trajectory_kitti.txt"]

    def test_resume_after_ctrl_c(self, seq, straight, tmp_path):
        """A run interrupted mid-way (its optimised partial trajectory written) resumes too."""
        from omnivo.vo.run import resume_run, run_sequence

        class CtrlC:
            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                if result.index == 14:
                    raise KeyboardInterrupt

            def on_finish(self, summary):
                pass

        with pytest.raises(KeyboardInterrupt):
            run_sequence(seq, tmp_path / "o", stereo="gt", progress=False, observer=CtrlC())
        assert len(read_tum(tmp_path / "o" / "trajectory.tum")[0]) == 15
        summary = resume_run(tmp_path / "o", progress=False, evaluate=False)
        np.testing.assert_allclose(summary.poses, straight.poses, atol=1e-9)
        assert summary.frames == FRAMES


class TestBoundedMemory:
    def test_per_frame_objects_stay_bounded(self, seq, tmp_path):
        """Over a ping-pong play of 60 frames, the live frames, stereo results and tracked views do
        not pile up (the tracker keeps its recent keyframes, the map spills its keyframes)."""
        from omnivo.io.ping_pong import PingPongSequence
        from omnivo.io.sequence import Frame, open_sequence
        from omnivo.stereo import StereoResult
        from omnivo.vo.keyframes import TrackedView
        from omnivo.vo.run import run_sequence

        counts, keyframes = {}, []

        class Count:
            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                keyframes.extend([result.index] if result.is_keyframe else [])
                if (result.index + 1) % 20 == 0:
                    gc.collect()
                    live = gc.get_objects()
                    with warnings.catch_warnings():  # isinstance on some of torch's objects warns
                        warnings.simplefilter("ignore")
                        counts[result.index + 1] = [sum(isinstance(o, k) for o in live)
                                                    for k in (Frame, StereoResult, TrackedView)]
                    spilled = sorted(int(p.stem) for p in (tmp_path / "o" / "map_keyframes").iterdir())
                    assert spilled == keyframes

            def on_finish(self, summary):
                pass

        summary = run_sequence(PingPongSequence(open_sequence(seq), 60), tmp_path / "o", stereo="gt",
                               progress=False, evaluate=False, observer=Count())
        assert summary.frames == 60 and len(keyframes) > 3
        first = counts[20]
        for later in (counts[40], counts[60]):
            assert all(b <= a + 1 for a, b in zip(first, later)), counts


LOOP_FRAMES = 80
INTERRUPT_AT = 63
"""The frame a Ctrl-C stops the loop run after (its state is saved at frame 60; the keyframes of
frames 56–60 may still have verifications pending then)."""


class TestResumeWithLoops:
    def test_resumed_run_closes_the_loops_of_an_uninterrupted_one(self, tmp_path_factory):
        """Two laps (as tests/vo/test_vo_loops.py's end-to-end walk), loop closure on: a run stopped
        in the second lap, once loops have landed, resumes with its loop database, results and random
        states and ends with the loops and the trajectory of a run that was never stopped."""
        from omnivo.vo.config import LoopConfig, OdometryConfig
        from omnivo.vo.run import resume_run, run_sequence

        from test_vo_loops import circle

        room = BoxRoom(half_size=(3.0, 1.5, 4.0), seed=4)
        root = write_sequence(tmp_path_factory.mktemp("laps") / "laps", room, circle(LOOP_FRAMES, 2, 0.4), 128, 256)
        cfg = OdometryConfig(stereo="gt", loops=LoopConfig(enabled=True, skip_recent_frames=20))
        straight_out = tmp_path_factory.mktemp("laps_straight") / "out"
        straight = run_sequence(root, straight_out, config=cfg, build_map=False, progress=False, evaluate=False)

        class CtrlC:
            loops_before = 0

            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                self.loops_before += len(result.loops)
                if result.index == INTERRUPT_AT:
                    raise KeyboardInterrupt

            def on_finish(self, summary):
                pass

        out = tmp_path_factory.mktemp("laps_stopped") / "out"
        stopped = CtrlC()
        with pytest.raises(KeyboardInterrupt):
            run_sequence(root, out, config=cfg, build_map=False, progress=False, observer=stopped)
        state = json.loads((out / "resume" / "state.json").read_text())
        assert state["frame"] == 60 and state["loops"]["log_size"] > 0
        assert stopped.loops_before >= 1  # loops had landed before the stop: they must come back
        assert len(list((out / "resume" / "loop_keyframes").iterdir())) == len(
            [k for k in straight.run.keyframes if k <= 60])
        resumed = resume_run(out, progress=False, evaluate=False)
        np.testing.assert_allclose(resumed.poses, straight.poses, atol=1e-9)
        doc, straight_doc = (json.loads((o / "run.json").read_text()) for o in (out, straight_out))
        # loops closed after the resume against keyframes from before it: the database came back
        assert any(lp["query"] > 60 >= lp["match"] for lp in straight_doc["loops"])
        assert doc["loops"] == straight_doc["loops"]
        assert doc["loop_closure"]["rejections"] == straight_doc["loop_closure"]["rejections"]
        assert doc["loop_closure"]["keyframes_in_database"] == straight_doc["loop_closure"]["keyframes_in_database"]
        assert not (out / "resume").exists()
