import json

import pytest
import torch

from box_room import write_box_pairs
from omnivo.nets.normal import NormalEstimator, normal_config
from omnivo.nets.normal.inference import save_normal_estimator

pytestmark = pytest.mark.slow  # end to end: the ablation tool trains (skipped by `pytest -m "not slow"`)

H, W = 32, 64
MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("normal_ablation")


def _weights(path, **over):
    torch.manual_seed(0)
    return save_normal_estimator(path, NormalEstimator(normal_config({**MICRO, **over})))


def test_table_of_both_variants_full_and_cropped(tool, tmp_path, capsys):
    val = write_box_pairs(tmp_path / "val", 2, H, W, seed=7)
    ha = _weights(tmp_path / "ha.pt")
    cam = _weights(tmp_path / "cam.pt", output_frame="camera")
    args = ["--config", "unused.yaml", "--val", str(val), "--ha-checkpoint", str(ha), "--cam-checkpoint", str(cam),
            "--size", str(W), str(H), "--out", str(tmp_path / "abl")]
    assert tool.main(args) == 0
    rows = json.loads((tmp_path / "abl.json").read_text())["rows"]
    assert [(r["setting"][:4], r["variant"]) for r in rows] == [
        ("Full", "heading_aligned"), ("Full", "camera"), ("Cent", "heading_aligned"), ("Cent", "camera")]
    assert [r["metrics"]["count"] for r in rows] == [2 * H * W] * 2 + [2 * H * W // 2] * 2
    table = (tmp_path / "abl.md").read_text()
    assert table.count("| Full |") == 2 and "Camera frame" in table and "Centre-cropped" in capsys.readouterr().out


def test_refuses_different_networks_or_swapped_variants(tool, tmp_path, capsys):
    val = write_box_pairs(tmp_path / "val", 1, H, W, seed=7)
    ha = _weights(tmp_path / "ha.pt")
    other = _weights(tmp_path / "other.pt", output_frame="camera", head={"hidden_channels": 4})
    base = ["--config", "unused.yaml", "--val", str(val), "--out", str(tmp_path / "abl")]
    assert tool.main(base + ["--ha-checkpoint", str(ha), "--cam-checkpoint", str(other)]) == 2
    assert "different networks" in capsys.readouterr().err
    assert tool.main(base + ["--ha-checkpoint", str(ha), "--cam-checkpoint", str(ha)]) == 2
    assert "given as the 'camera' variant" in capsys.readouterr().err


def test_trains_missing_variants_with_their_target_frame(tool, tmp_path):
    import yaml

    from omnivo.nets.checkpoint import load_weights

    train = write_box_pairs(tmp_path / "train", 4, H, W, seed=1)
    val = write_box_pairs(tmp_path / "val", 1, H, W, seed=2)
    cfg = {"stage": "normal", "model": MICRO,
           "data": {"train": [str(train)], "val": [str(val)], "eval_size": [W, H],
                    "augment": {"resize_height": [32, 32], "crop": [32, 32]}},
           "train": {"steps": 2, "batch_size": 2, "num_workers": 0, "checkpoint_every": 0}}
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    args = ["--config", str(tmp_path / "cfg.yaml"), "--val", str(val), "--runs", str(tmp_path / "runs"),
            "--set", "train.steps=1", "--size", str(W), str(H), "--out", str(tmp_path / "abl")]
    assert tool.main(args) == 0
    for variant in ("heading_aligned", "camera"):
        payload = load_weights(tmp_path / "runs" / variant / "final.pt", "normal")
        assert payload["model_config"]["output_frame"] == variant
        assert payload["meta"]["steps"] == 1  # the --set override reached both runs
    assert len(json.loads((tmp_path / "abl.json").read_text())["rows"]) == 4
