"""``omnivo batch``: many sequences, local or on Ray, byte-identical to single runs, failures as rows, resume."""

import json
import shutil

import pytest

from omnivo.cli.main import main, split_passthrough
from omnivo.errors import InputError
from omnivo.cli.batch import parse_run_options
from omnivo.vo.batch import BATCH_CSV, BATCH_JSON, BATCH_MD, RunOptions, find_sequences

from vo_scene import BoxRoom, smooth_trajectory, write_sequence

FRAMES = 6
RUN_OPTIONS = ["--", "--no-map"]
GOOD = ("room_a", "room_b")
SAME_BYTES = ("trajectory.tum", "trajectory_kitti.txt")


@pytest.fixture(scope="module")
def seqs(tmp_path_factory):
    """A folder of sequences: two box rooms, one with a truncated image (fails mid-run) and one
    without ground truth."""
    root = tmp_path_factory.mktemp("batch") / "seqs"
    write_sequence(root / "room_a", BoxRoom(half_size=(4.0, 1.5, 5.0)), smooth_trajectory(FRAMES), 128, 256,
                   scene_mesh=False)
    write_sequence(root / "room_b", BoxRoom(half_size=(3.0, 1.5, 4.0), seed=1), smooth_trajectory(FRAMES, seed=1),
                   128, 256, scene_mesh=False)
    shutil.copytree(root / "room_a", root / "broken")
    png = root / "broken" / "bottom" / "000003.png"
    png.write_bytes(png.read_bytes()[:200])  # header intact, data truncated: fails at frame 3
    shutil.copytree(root / "room_b", root / "no_gt")
    (root / "no_gt" / "groundtruth.tum").unlink()
    (root / "notes").mkdir()  # not a sequence: ignored
    return root


@pytest.fixture(scope="module")
def local_batch(seqs, tmp_path_factory):
    """The whole folder with the default engine (local, one process here)."""
    out = tmp_path_factory.mktemp("local") / "out"
    code = main(["batch", str(seqs), "--out", str(out), "--quiet", *RUN_OPTIONS])
    return code, out


def _frames(path):
    """frames.jsonl without the timings (the only part that differs between two identical runs)."""
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    for line in lines:
        line.pop("timings_ms")
    return lines


def _rows(out):
    """{sequence: its line} of batch.md."""
    return {line.split("|")[1].strip(): line for line in (out / BATCH_MD).read_text().splitlines()[2:]}


def _status(out):
    return {s["name"]: s for s in json.loads((out / BATCH_JSON).read_text())["sequences"]}


@pytest.mark.slow
class TestLocalBatch:
    def test_a_failed_sequence_is_a_row_and_the_others_finish(self, local_batch):
        code, out = local_batch
        assert code == 1  # some sequence failed
        status = _status(out)
        assert sorted(status) == ["broken", "no_gt", "room_a", "room_b"]
        assert {n: s["status"] for n, s in status.items()} == {"broken": "failed", "no_gt": "done", "room_a": "done",
                                                                "room_b": "done"}
        assert "000003.png" in status["broken"]["error"]
        assert status["room_a"]["figures"]["frames"] == FRAMES and status["room_a"]["task_s"] > 0
        rows = _rows(out)
        assert sorted(rows) == ["broken", "room_a", "room_b"]  # no ground truth: no row
        assert "run failed" in rows["broken"] and "000003.png" in rows["broken"]
        assert f"| room_a | sgbm | {FRAMES} |" in rows["room_a"]
        assert (out / BATCH_CSV).read_text().startswith("sequence,method,gt,est")
        # the failed run still left what omnivo run leaves: its frames so far and run.json with the error
        assert json.loads((out / "broken" / "run.json").read_text())["error"]

    def test_outputs_are_those_of_a_single_run(self, seqs, local_batch, tmp_path):
        _, out = local_batch
        single = tmp_path / "single"
        assert main(["run", str(seqs / "room_a"), "--out", str(single), "--no-map", "--quiet"]) == 0
        for name in SAME_BYTES:
            assert (out / "room_a" / name).read_bytes() == (single / name).read_bytes(), name
        assert _frames(out / "room_a" / "frames.jsonl") == _frames(single / "frames.jsonl")
        assert sorted(p.name for p in (out / "room_a").iterdir()) == sorted(p.name for p in single.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("engine", [["--engine", "local", "--workers", "2"], ["--engine", "ray", "--workers", "2"]],
                         ids=["local-pool", "ray"])
def test_engines_give_identical_outputs(engine, seqs, local_batch, tmp_path, request):
    if "ray" in engine:
        request.getfixturevalue("ray_local")  # one Ray (2 CPUs) for the session; the engine uses it
    out = tmp_path / "out"
    assert main(["batch", *(str(seqs / n) for n in GOOD), "--out", str(out), "--quiet", *engine, *RUN_OPTIONS]) == 0
    _, local = local_batch
    for name in GOOD:
        for f in SAME_BYTES:
            assert (out / name / f).read_bytes() == (local / name / f).read_bytes(), (name, f)
        assert _frames(out / name / "frames.jsonl") == _frames(local / name / "frames.jsonl")
    assert json.loads((out / BATCH_JSON).read_text())["engine"]["engine"] == engine[1]
    assert _rows(out) == {n: row for n, row in _rows(local).items() if n in GOOD}


@pytest.mark.slow
def test_resume_skips_finished_sequences(seqs, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["batch", str(seqs / "room_a"), str(seqs / "broken"), "--out", str(out), *RUN_OPTIONS]
    assert main(args) == 1
    run_json = out / "room_a" / "run.json"
    first = run_json.read_text()
    capsys.readouterr()
    assert main(args) == 1  # room_a skipped, broken (failed before) tried again
    text = capsys.readouterr()
    assert "room_a: skipped" in text.err and "broken: FAILED" in text.err
    assert run_json.read_text() == first
    assert {n: s["status"] for n, s in _status(out).items()} == {"room_a": "skipped", "broken": "failed"}
    assert "| room_a | sgbm |" in (out / BATCH_MD).read_text()  # a skipped run is still in the table
    assert main([*args[:-2], "--force", "--quiet", *RUN_OPTIONS]) == 1
    assert _status(out)["room_a"]["status"] == "done" and run_json.read_text() != first
    assert main([*args[:-2], "--quiet", "--", "--no-map", "--max-frames", "5"]) == 1  # other settings: rerun
    assert _status(out)["room_a"]["status"] == "done"
    assert json.loads(run_json.read_text())["frames"] == 5


class TestArguments:
    def test_run_options_after_the_separator(self):
        assert split_passthrough(["batch", "a", "--out", "o", "--", "--stereo", "gt"]) == (
            ["batch", "a", "--out", "o"], ["--stereo", "gt"])
        assert split_passthrough(["run", "--", "-odd-name"]) == (["run", "--", "-odd-name"], None)

    @pytest.mark.parametrize("options, message", [(["--out", "x"], "'--out' is not one"),
                                                  (["--max-frames", "many"], "expected a whole number"),
                                                  (["--rerun", "spawn"], "'--rerun' is not one")])
    def test_bad_run_options(self, tmp_path, capsys, options, message):
        assert main(["batch", str(tmp_path / "seq"), "--out", str(tmp_path / "o"), "--", *options]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]

    def test_settings_are_passed_on(self):
        options = parse_run_options(["--stereo", "gt", "--set", "loops.enabled=true", "--set", "map.enabled=false"])
        assert options == RunOptions(stereo="gt", settings=("loops.enabled=true", "map.enabled=false"))
        assert options.as_args() == ["--stereo", "gt", "--set", "loops.enabled=true", "--set", "map.enabled=false"]
        cfg = options.config()
        assert cfg.loops.enabled is True and cfg.map.enabled is False and cfg.stereo == "gt"

    def test_sequence_arguments(self, tmp_path):
        seqs = tmp_path / "seqs"
        for name in ("b", "a"):
            (seqs / name).mkdir(parents=True)
            (seqs / name / "calib.yaml").write_text("baseline: 0.2\n")
        (seqs / "c" / "top").mkdir(parents=True)  # a sequence (a broken one, which fails as a row)
        (seqs / "notes").mkdir()  # not a sequence: left out
        assert [p.name for p in find_sequences([seqs])] == ["a", "b", "c"]
        assert [p.name for p in find_sequences([seqs / "b", seqs, seqs / "b"])] == ["b", "a", "c"]
        with pytest.raises(InputError, match="does not exist"):
            find_sequences([tmp_path / "nope"])
        with pytest.raises(InputError, match="neither a sequence folder"):
            find_sequences([seqs / "notes"])
        (tmp_path / "other" / "a").mkdir(parents=True)
        (tmp_path / "other" / "a" / "calib.yaml").write_text("baseline: 0.2\n")
        with pytest.raises(InputError, match="two sequences are named 'a'"):
            find_sequences([seqs / "a", tmp_path / "other" / "a"])
