"""``omnivo run`` and ``omnivo eval-map`` on a tiny rendered sequence."""

import json

import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.io.trajectory import read_tum

from vo_scene import BoxRoom, smooth_trajectory, write_sequence

pytestmark = pytest.mark.slow  # end to end: omnivo run on a rendered sequence (skipped by `pytest -m "not slow"`)

FRAMES = 10


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    room = BoxRoom(half_size=(4.0, 1.5, 5.0))
    return write_sequence(tmp_path_factory.mktemp("seq") / "box", room, smooth_trajectory(FRAMES), 128, 256)


@pytest.fixture(scope="module")
def full_run(seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    code = main(["run", str(seq), "--out", str(out), "--stereo", "gt", "--quiet"])
    return code, out


class TestRun:
    def test_writes_all_outputs(self, full_run):
        code, out = full_run
        assert code == 0
        for name in ("trajectory.tum", "trajectory_kitti.txt", "frames.jsonl", "map_mesh.ply",
                     "map_points.ply", "run.json"):
            assert (out / name).is_file(), name
        lines = [json.loads(x) for x in (out / "frames.jsonl").read_text().splitlines()]
        assert [x["index"] for x in lines] == list(range(FRAMES))
        assert {"status", "matches", "inliers", "dropped_border", "timings_ms", "pose_tum"} <= set(lines[1])
        t, poses = read_tum(out / "trajectory.tum")
        assert len(t) == FRAMES and np.allclose(poses[0], np.eye(4), atol=1e-6)
        assert len((out / "trajectory_kitti.txt").read_text().splitlines()) == FRAMES
        run = json.loads((out / "run.json").read_text())
        assert run["frames"] == FRAMES and run["lost"] == 0 and run["config"]["stereo"] == "gt"
        assert {"rte_m", "rre_deg", "rpe_full", "ate_m"} <= set(run["metrics"])
        assert "segments" not in run["metrics"]  # a few metres of path, KITTI's lengths are 100–800 m
        assert run["metrics"]["rte_m"]["rmse"] < 0.003
        assert run["map_metrics"]["accuracy_mean_m"] < 0.01
        assert run["map_metrics"]["completeness_visible"] > 0.15  # far walls: depth σ too large at 128 rows
        assert run["versions"]["omnivo"] and run["tracking_fps"] > 0
        assert run["loops"] == [] and run["loop_closure"] is None   # loop closure is off by default
        assert run["final_batch"] is None  # … and so is the final batch (it follows loop closure)

    def test_final_batch_writes_the_whole_graph_optimised(self, seq, full_run, tmp_path):
        """``pose_graph.final_batch: true``: trajectory.tum holds the batch's poses (the same run's
        incremental poses moved by less than a millimetre on this consistent sequence) and run.json
        the batch's figures."""
        cfg = tmp_path / "batch.yaml"
        cfg.write_text("pose_graph: {final_batch: true}\n")
        out = tmp_path / "o"
        assert main(["run", str(seq), "--out", str(out), "--stereo", "gt", "--no-map", "--quiet",
                     "--config", str(cfg)]) == 0
        run = json.loads((out / "run.json").read_text())
        batch = run["final_batch"]
        assert batch["poses"] == FRAMES and batch["factors"] == 1 + run["edges"]
        assert batch["error_after"] <= batch["error_before"] and batch["iterations"] >= 1
        assert "final_batch" in run["timings_s"]
        _, poses = read_tum(out / "trajectory.tum")
        _, incremental = read_tum(full_run[1] / "trajectory.tum")
        moved = np.linalg.norm(poses[:, :3, 3] - incremental[:, :3, 3], axis=1)
        assert moved.max() < 1e-3 and not (out / "resume").exists()

    def test_prints_rte_rre_ate(self, seq, tmp_path, capsys):
        assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--stereo", "gt", "--max-frames", "4",
                     "--no-map"]) == 0
        text = capsys.readouterr().out
        assert "RTE" in text and "RRE" in text and "RPE" in text and "ATE" in text
        assert len((tmp_path / "o" / "frames.jsonl").read_text().splitlines()) == 4
        assert not (tmp_path / "o" / "map_mesh.ply").exists()

    def test_unknown_config_key(self, seq, tmp_path, capsys):
        cfg = tmp_path / "vo.yaml"
        cfg.write_text("lifting:\n  filtre: false\n")
        assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--config", str(cfg), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "filtre" in err[0] and str(cfg) in err[0]

    def test_settings_on_the_command_line(self, seq, tmp_path, capsys):
        out = tmp_path / "o"
        assert main(["run", str(seq), "--out", str(out), "--stereo", "gt", "--max-frames", "4", "--no-map",
                     "--set", "loops.enabled=true", "--set", "keyframes.extra_edges=1", "--quiet"]) == 0
        doc = json.loads((out / "run.json").read_text())
        assert doc["config"]["loops"]["enabled"] is True and doc["config"]["keyframes"]["extra_edges"] == 1
        assert doc["loop_closure"] is not None and doc["config"]["map"]["enabled"] is False

    def test_bad_sequence(self, tmp_path, capsys):
        assert main(["run", str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1

    def test_out_is_an_existing_file(self, seq, tmp_path, capsys):
        out = tmp_path / "taken"
        out.write_text("not a folder")
        assert main(["run", str(seq), "--out", str(out), "--stereo", "gt", "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"omnivo: error: --out {out}: an existing file, not a folder"]
        assert out.read_text() == "not a folder"

    @pytest.mark.parametrize("value, problem", [("-3", "must be at least 1"), ("0", "must be at least 1"),
                                                ("2.5", "expected a whole number of frames")])
    def test_max_frames_below_one_or_not_a_number(self, seq, tmp_path, capsys, value, problem):
        assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--max-frames", value, "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"omnivo: error: --max-frames {value!r}: {problem}"]
        assert not (tmp_path / "o").exists()

    def test_unknown_stereo_backend(self, seq, tmp_path, capsys):
        assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--stereo", "nope", "--quiet"]) == 2
        assert "nope" in capsys.readouterr().err

    def test_error_mid_run_keeps_what_was_computed(self, seq, tmp_path, capsys):
        import shutil

        broken = tmp_path / "broken"
        shutil.copytree(seq, broken)
        png = broken / "bottom" / "000006.png"
        png.write_bytes(png.read_bytes()[:200])  # the header (image size) is intact, the data truncated
        out = tmp_path / "o"
        assert main(["run", str(broken), "--out", str(out), "--stereo", "gt", "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "000006" in err[0]
        assert len((out / "frames.jsonl").read_text().splitlines()) == 6
        assert len(read_tum(out / "trajectory.tum")[0]) == 6
        run = json.loads((out / "run.json").read_text())
        assert run["frames"] == 6 and run["error"]


class TestEvalMap:
    def test_against_the_scene(self, seq, full_run, tmp_path, capsys):
        _, out = full_run
        args = ["eval-map", str(out / "map_points.ply"), str(seq / "scene.ply"), "--est",
                str(out / "trajectory.tum"), "--gt", str(seq / "groundtruth.tum"), "--out", str(tmp_path)]
        assert main(args) == 0
        m = json.loads((tmp_path / "map_metrics.json").read_text())
        assert m["accuracy_mean_m"] < 0.01 and m["completeness_visible"] > 0.15
        assert "accuracy" in capsys.readouterr().out

    def test_est_needs_gt(self, seq, full_run, capsys):
        _, out = full_run
        assert main(["eval-map", str(out / "map_points.ply"), str(seq / "scene.ply"), "--est",
                     str(out / "trajectory.tum")]) == 2
        assert "--gt" in capsys.readouterr().err


class TestPrefetch:
    @pytest.mark.parametrize("frames", [1, 2, 5])  # fewer frames than the read-ahead, and more
    @pytest.mark.parametrize("overlap", [True, False])  # stereo in its own thread, or between the reads
    def test_same_trajectory_with_and_without_the_worker_threads(self, seq, tmp_path, frames, overlap,
                                                                   monkeypatch):
        from omnivo.stereo.gt_depth import GroundTruthDepth
        from omnivo.vo.config import load_config
        from omnivo.vo.run import run_sequence
        from omnivo.vo.stream import READ_AHEAD

        assert READ_AHEAD + load_config().pipeline.workers(256) >= 2  # the frames read ahead of the consumer
        monkeypatch.setattr(GroundTruthDepth, "overlaps_tracking", overlap)
        a = run_sequence(seq, tmp_path / "a", stereo="gt", build_map=False, progress=False, prefetch=True,
                         max_frames=frames, evaluate=False)
        b = run_sequence(seq, tmp_path / "b", stereo="gt", build_map=False, progress=False, prefetch=False,
                         max_frames=frames, evaluate=False)
        np.testing.assert_allclose(a.poses, b.poses, atol=1e-9)
        assert a.metrics is None and len(a.poses) == frames
        assert [r["index"] for r in map(json.loads, (tmp_path / "a" / "frames.jsonl").read_text().splitlines())] \
            == list(range(frames))


    def test_same_sgbm_trajectory_and_depth_with_one_and_two_stereo_workers(self, seq, tmp_path):
        """The default backend in two threads, each with its own matcher: outputs identical bit for bit."""
        from omnivo.vo.config import load_config
        from omnivo.vo.run import run_sequence

        class Depths:
            def __init__(self):
                self.depths = []

            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                self.depths.append(result.stereo.depth)

            def on_finish(self, summary):
                pass

        runs, seen = {}, {}
        for workers in (1, 2):
            cfg = load_config(overrides={"pipeline": {"stereo_workers": workers}})
            seen[workers] = Depths()
            runs[workers] = run_sequence(seq, tmp_path / str(workers), config=cfg, build_map=False, progress=False,
                                         max_frames=6, evaluate=False, observer=seen[workers])
        np.testing.assert_array_equal(runs[1].poses, runs[2].poses)
        a, b = seen[1].depths, seen[2].depths
        assert len(a) == len(b) == 6 and all(np.array_equal(x, y) for x, y in zip(a, b))


class TestObserver:
    def test_start_every_frame_finish_and_the_callers_config_untouched(self, seq, tmp_path):
        from omnivo.vo.config import load_config
        from omnivo.vo.run import run_sequence

        calls = []

        class Recorder:
            def on_start(self, sequence):
                calls.append(("start", len(sequence), sequence.gt_poses.shape))

            def on_frame(self, result):
                calls.append(("frame", result.index, str(result.status)))

            def on_finish(self, summary):
                calls.append(("finish", summary.frames, sorted(summary.files)))

        cfg = load_config()
        summary = run_sequence(seq, tmp_path / "o", stereo="gt", config=cfg, build_map=False, progress=False,
                               max_frames=3, evaluate=False, observer=Recorder())
        assert calls == [("start", FRAMES, (FRAMES, 4, 4)), ("frame", 0, "init"), ("frame", 1, "tracked"),
                         ("frame", 2, "tracked"),
                         ("finish", 3, ["frames", "run_json", "trajectory_kitti", "trajectory_tum"])]
        assert (cfg.stereo, cfg.map.enabled) == ("sgbm", True)  # the overrides went into a copy
        run = json.loads((tmp_path / "o" / "run.json").read_text())
        assert (run["config"]["stereo"], run["config"]["map"]["enabled"]) == ("gt", False)
        assert summary.evaluation is None

    def test_a_progress_bar_only_when_asked_for(self, seq, tmp_path, monkeypatch):
        import omnivo.vo.run as run_module

        bars = []

        def tqdm(frames, **kwargs):  # a disabled tqdm bar still builds a multiprocessing lock (20 ms)
            bars.append(kwargs["total"])
            return frames

        monkeypatch.setattr(run_module, "tqdm", tqdm)
        for progress in (False, True):
            summary = run_module.run_sequence(seq, tmp_path / str(progress), stereo="gt", build_map=False,
                                              progress=progress, max_frames=2, evaluate=False)
            assert summary.frames == 2
        assert bars == [2]

    def test_ctrl_c_mid_run_still_writes_and_finishes(self, seq, tmp_path):
        from omnivo.vo.run import run_sequence

        finished = []

        class CtrlC:
            def on_start(self, sequence):
                pass

            def on_frame(self, result):
                if result.index == 3:
                    raise KeyboardInterrupt

            def on_finish(self, summary):
                finished.append(summary.frames)

        with pytest.raises(KeyboardInterrupt):
            run_sequence(seq, tmp_path / "o", stereo="gt", progress=False, observer=CtrlC())
        assert finished == [4]
        run = json.loads((tmp_path / "o" / "run.json").read_text())
        assert run["interrupted"] is True and run["frames"] == 4 and run["map"] is None
        assert len(read_tum(tmp_path / "o" / "trajectory.tum")[0]) == 4
