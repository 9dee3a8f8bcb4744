"""``omnivo normals``, ``omnivo eval-normals`` and ``omnivo train`` on tiny data made here."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
from box_room import box_room, write_box_pairs  # noqa: E402

from omnivo.cli.main import main  # noqa: E402
from omnivo.geometry.erp import ray_grid  # noqa: E402
from omnivo.io.calib import Calib  # noqa: E402
from omnivo.io.images import read_rgb, write_rgb  # noqa: E402
from omnivo.io.sequence import SequenceWriter  # noqa: E402
from omnivo.nets.checkpoint import save_weights, weights_payload  # noqa: E402
from omnivo.nets.normal import NormalEstimator, inference, normal_config  # noqa: E402
from omnivo.nets.normal.config import config_dict  # noqa: E402
from omnivo.nets.normal.inference import save_normal_estimator  # noqa: E402

H, W = 32, 64
MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    return save_normal_estimator(tmp_path_factory.mktemp("ckpt") / "micro.pt", NormalEstimator(normal_config(MICRO)))


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "seq"
    rng = np.random.default_rng(3)
    with SequenceWriter(root, Calib(0.2)) as w:
        for _ in range(2):
            image, normals, depth = box_room(H, W, rng)
            w.add(image, image, depth=depth, extras={"normals": normals})
    return root


class TestNormals:
    def test_image(self, checkpoint, tmp_path, capsys):
        image = box_room(H, W, np.random.default_rng(0))[0]
        write_rgb(tmp_path / "room.png", image)
        assert main(["normals", str(tmp_path / "room.png"), "--out", str(tmp_path / "out"),
                     "--checkpoint", str(checkpoint), "--quiet"]) == 0
        folder = tmp_path / "out" / "room"
        n, ha = np.load(folder / "normals.npy"), np.load(folder / "normals_ha.npy")
        assert n.shape == ha.shape == (H, W, 3) and n.dtype == ha.dtype == np.float32
        assert np.allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-4)
        assert (np.sum(n * ray_grid(H, W), axis=-1) <= 1e-6).all()  # facing the camera
        assert read_rgb(folder / "normals.png").shape == (H, W, 3)
        assert "1 frame(s)" in capsys.readouterr().out

    def test_sequence_frames(self, checkpoint, sequence, tmp_path):
        assert main(["normals", str(sequence), "--out", str(tmp_path), "--checkpoint", str(checkpoint),
                     "--quiet", "--frames", "1"]) == 0
        assert sorted(p.name for p in tmp_path.iterdir()) == ["000001"]

    def test_no_bundled_checkpoint(self, monkeypatch, tmp_path, capsys):
        monkeypatch.setattr(inference, "DEFAULT_CHECKPOINT", tmp_path / "normal_tiny.pt")
        write_rgb(tmp_path / "a.png", np.zeros((H, W, 3), np.uint8))
        assert main(["normals", str(tmp_path / "a.png"), "--out", str(tmp_path / "o")]) == 2
        assert "normal_tiny.pt is missing; pass --checkpoint FILE" in capsys.readouterr().err

    def test_checkpoint_not_matching_config(self, checkpoint, tmp_path, capsys):
        state = torch.load(checkpoint, weights_only=True)["model"]
        cfg = config_dict(normal_config({**MICRO, "decoder": {**MICRO["decoder"], "fusion_channels": 4}}))
        bad = save_weights(tmp_path / "bad.pt", weights_payload("normal", cfg, state))
        write_rgb(tmp_path / "a.png", np.zeros((H, W, 3), np.uint8))
        assert main(["normals", str(tmp_path / "a.png"), "--out", str(tmp_path / "o"), "--checkpoint", str(bad)]) == 2
        err = capsys.readouterr().err
        assert "bad.pt: checkpoint does not match the model config" in err and "Traceback" not in err

    def test_bad_source(self, checkpoint, tmp_path, capsys):
        (tmp_path / "notes.txt").write_text("x")
        assert main(["normals", str(tmp_path / "notes.txt"), "--out", str(tmp_path / "o"),
                     "--checkpoint", str(checkpoint)]) == 2
        assert "expected a sequence folder or an image" in capsys.readouterr().err


class TestEvalNormals:
    def test_checkpoint_full_and_crop(self, checkpoint, sequence, tmp_path):
        out = tmp_path / "m.json"
        args = ["eval-normals", str(sequence), "--checkpoint", str(checkpoint), "--size", "64", "32", "--quiet"]
        assert main(args + ["--out", str(out)]) == 0
        full = json.loads(out.read_text())
        assert full["images"] == 2 and full["count"] == 2 * H * W and 0 < full["mean_deg"] <= 180
        assert full["seconds_per_image"] > 0
        assert main(args + ["--crop-deg", "180", "180", "--out", str(out)]) == 0
        assert json.loads(out.read_text())["count"] == 2 * H * (W // 2)

    def test_predictions_folder(self, sequence, tmp_path, capsys):
        for name in ("000000", "000001"):
            gt = np.load(sequence / "normals" / f"{name}.npy").astype(np.float64)
            side = np.cross(gt, [1.0, 2.0, 3.0])  # perpendicular to each (axis-aligned) normal
            side /= np.linalg.norm(side, axis=-1, keepdims=True)
            tilted = np.cos(np.radians(10)) * gt + np.sin(np.radians(10)) * side  # exactly 10° off
            (tmp_path / name).mkdir()
            np.save(tmp_path / name / "normals.npy", tilted.astype(np.float32))
        assert main(["eval-normals", str(sequence), "--pred", str(tmp_path)]) == 0
        out = capsys.readouterr().out
        assert "mean_deg           10" in out and "within_11.5_pct    100" in out and "within_7.5_pct     0" in out

    def test_missing_prediction(self, sequence, tmp_path, capsys):
        assert main(["eval-normals", str(sequence), "--pred", str(tmp_path)]) == 2
        assert "000000/normals.npy: missing" in capsys.readouterr().err


@pytest.mark.slow  # end to end: omnivo train
class TestTrainCommand:
    def test_train_then_use_the_weights(self, tmp_path, capsys):
        write_box_pairs(tmp_path / "train", 4, H, W, seed=1)
        cfg = {"stage": "normal", "model": MICRO,
               "data": {"train": [str(tmp_path / "train")], "val": [str(tmp_path / "train")], "eval_size": [W, H],
                        "augment": {"resize_height": [32, 32], "crop": [32, 32]}},
               "train": {"steps": 50, "batch_size": 2, "num_workers": 0}}
        (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
        run = tmp_path / "run"
        assert main(["train", "--stage", "normal", "--config", str(tmp_path / "cfg.yaml"), "--out", str(run),
                     "--set", "train.steps=2", "--quiet"]) == 0
        assert "2 steps" in capsys.readouterr().out
        assert main(["normals", str(tmp_path / "train" / "bottom" / "000000.png"), "--out", str(tmp_path / "n"),
                     "--checkpoint", str(run / "final.pt"), "--quiet"]) == 0
        assert (tmp_path / "n" / "000000" / "normals.npy").is_file()

    def test_stage_errors(self, tmp_path, capsys):
        (tmp_path / "cfg.yaml").write_text("stage: normal\n")
        assert main(["train", "--stage", "disparity", "--config", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path)]) == 2
        assert "stage is 'normal' but --stage disparity" in capsys.readouterr().err
        (tmp_path / "cfg.yaml").write_text(f"stage: disparity\nmodel: {{prior_checkpoint: {tmp_path / 'none.pt'}}}\n")
        assert main(["train", "--stage", "disparity", "--config", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path)]) == 2
        assert "none.pt not found; stage 2 needs the trained normal prior" in capsys.readouterr().err
        (tmp_path / "cfg.yaml").write_text("stage: normal\ntrain: {step: 3}\n")
        assert main(["train", "--stage", "normal", "--config", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path)]) == 2
        assert "unknown key 'step'" in capsys.readouterr().err
