"""Stages 2 (disparity) and 3 (uncertainty) of the stereo network: configs, what is frozen, an
overfit check, micro runs through the shared trainer, and the prior ablation tool."""

import json

import pytest
import torch

from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import load_weights
from omnivo.nets.normal import NormalEstimator, normal_config
from omnivo.nets.normal.inference import save_normal_estimator
from omnivo.nets.stereo import HOmniStereo, stereo_config
from omnivo.nets.stereo.config import PRESETS
from omnivo.nets.stereo.inference import STAGE_DISPARITY, load_hos_model, save_hos_model
from omnivo.train.config import run_config
from omnivo.train.disparity_stage import STAGE as DISPARITY
from omnivo.train.stages import get_stage
from omnivo.train.trainer import make_optimizer, train
from omnivo.train.uncertainty_stage import STAGE as UNCERTAINTY

H, W = 32, 64
CROP = (32, 48)
DATA_AUGMENT = {"resize_height": [32, 40], "crop": list(CROP)}
OVERFIT_STEPS = 25
OVERFIT_RATIO = 0.25
"""The overfit run must bring the loss below this share of its first value."""


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two rendered pairs (train) and one held-out pair, plus a micro normal prior checkpoint."""
    from omnivo.synth.pairs import PairsConfig, generate_pairs
    from omnivo.synth.render import RenderConfig

    root = tmp_path_factory.mktemp("stereo_data")
    for name, count, seed in (("train", 2, 3), ("val", 1, 4)):
        generate_pairs(root / name, PairsConfig(count=count, layout="indoor", seed=seed,
                                                render=RenderConfig(width=W, height=H)), workers=1)
    torch.manual_seed(0)
    save_normal_estimator(root / "prior.pt", NormalEstimator(normal_config(PRESETS["micro"]["prior"])))
    return root


@pytest.fixture(scope="module")
def stage2(data, tmp_path_factory):
    """A 2-step stage-2 run through the trainer."""
    return train(micro_run("disparity", stage2_section(data), data), tmp_path_factory.mktemp("stage2"), progress=False)


def micro_run(stage, model, data):
    """A 2-step run config of ``stage`` with the ``model`` section on the test data."""
    return run_config({"stage": stage, "model": model, "data": data_section(data),
                       "optim": {"lr": 1e-3, "warmup_steps": 1},
                       "train": {"steps": 2, "batch_size": 2, "num_workers": 0, "log_every": 1, "checkpoint_every": 0}})


def stage2_section(data, **over):
    return {"preset": "micro", "prior_checkpoint": str(data / "prior.pt"), **over}


def data_section(data):
    return {"train": [str(data / "train")], "val": [str(data / "val")], "augment": DATA_AUGMENT}


def batch_of(data, stage):
    train_ds, _ = stage.build_datasets(data_section(data), 0, "data")
    samples = [train_ds[i] for i in range(2)]
    return {k: torch.stack([s[k] for s in samples]) for k in samples[0]}


def one_step(stage, model, batch):
    params = list(stage.trainable_parameters(model))
    opt = make_optimizer(params, run_config({}).optim)
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    loss, logs = stage.loss(model, batch)
    loss.backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    opt.step()
    changed = {n for n, p in model.named_parameters() if not torch.equal(before[n], p.detach())}
    return loss, logs, grads, changed


def test_stages_are_registered():
    assert get_stage("disparity") is DISPARITY and get_stage("uncertainty") is UNCERTAINTY


class TestDisparityStage:
    def test_prior_config_comes_from_its_checkpoint(self, data):
        cfg = DISPARITY.model_config(stage2_section(data), "model")
        assert cfg.prior_checkpoint == data / "prior.pt"
        assert cfg.net.prior == DISPARITY.model_config_dict(cfg)["prior"]

    def test_config_errors(self, data, tmp_path):
        with pytest.raises(ConfigError, match="prior_checkpoint: .*not found; stage 2 needs the trained normal prior"):
            DISPARITY.model_config(stage2_section(data, prior_checkpoint=str(tmp_path / "none.pt")), "model")
        with pytest.raises(ConfigError, match="model.prior: differs from the config"):
            DISPARITY.model_config(stage2_section(data, prior={"preset": "tiny"}), "model")
        side_only = DISPARITY.model_config({"preset": "micro", "use_prior": False}, "model")
        assert side_only.prior_checkpoint is None

    def test_prior_frozen_and_loaded_weights_unchanged_after_a_step(self, data):
        model = DISPARITY.build_model(DISPARITY.model_config(stage2_section(data), "model")).train()
        prior_sd = load_weights(data / "prior.pt", "normal")["model"]
        assert all(torch.equal(model.prior.state_dict()[k], v) for k, v in prior_sd.items())
        loss, logs, grads, changed = one_step(DISPARITY, model, batch_of(data, DISPARITY))
        assert torch.isfinite(loss) and {"init", "sequence", "epe", "bp1"} <= set(logs)
        frozen = [n for n, _ in model.named_parameters() if n.startswith(("prior.", "uncertainty."))]
        assert frozen and all(grads[n] is None for n in frozen) and not changed & set(frozen)
        assert {n for n in changed if n.startswith(("side.", "adapter.", "cost_filter.", "refine.", "context."))}
        assert all(torch.equal(model.prior.state_dict()[k], v) for k, v in prior_sd.items())

    def test_overfits_one_pair(self, data):
        torch.manual_seed(0)
        model = DISPARITY.build_model(DISPARITY.model_config(stage2_section(data), "model")).train()
        batch = {k: v[:1] for k, v in batch_of(data, DISPARITY).items()}
        opt = torch.optim.Adam(DISPARITY.trainable_parameters(model), lr=3e-3)
        losses = []
        for _ in range(OVERFIT_STEPS):
            loss, _ = DISPARITY.loss(model, batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        assert min(losses[-5:]) < OVERFIT_RATIO * losses[0]


class TestUncertaintyStage:
    def test_stage2_run_writes_a_disparity_checkpoint_and_metrics(self, stage2):
        assert load_weights(stage2.weights, "disparity")["meta"]["steps"] == 2
        assert {"mae", "bp1", "bp2", "d1", "rmse", "init_mae", "lowtex_mae", "seconds_per_pair"} <= set(stage2.metrics)
        assert 0 <= stage2.metrics["bp1"] <= 1 and stage2.metrics["mae"] > 0

    def test_only_the_uncertainty_branch_trains(self, data, stage2):
        with pytest.raises(ConfigError, match="stage2_checkpoint: required"):
            UNCERTAINTY.model_config({}, "model")
        model = UNCERTAINTY.build_model(UNCERTAINTY.model_config({"stage2_checkpoint": str(stage2.weights)}, "model"))
        loaded = load_weights(stage2.weights, "disparity")["model"]
        assert all(torch.equal(model.state_dict()[k], v) for k, v in loaded.items())
        trainable = {n for n, p in model.named_parameters() if p.requires_grad}
        assert trainable == {n for n, _ in model.named_parameters() if n.startswith("uncertainty.")}
        _, logs, _, changed = one_step(UNCERTAINTY, model.train(), batch_of(data, UNCERTAINTY))
        assert changed and changed <= trainable and logs["mean_sigma"] > 0

    def test_stage3_run_makes_the_backend_checkpoint(self, data, stage2, tmp_path):
        result = train(micro_run("uncertainty", {"stage2_checkpoint": str(stage2.weights)}, data), tmp_path,
                       progress=False)
        assert {"ause", "sparsification_half"} <= set(result.metrics)
        model = load_hos_model(result.weights)  # a stage-3 weights file
        assert sum(p.numel() for p in model.parameters()) == sum(p.numel() for p in stage2.model.parameters())


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("hos_prior_ablation")


class TestPriorAblationTool:
    def test_table_of_both_variants(self, tool, data, stage2, tmp_path, capsys):
        torch.manual_seed(0)
        side = save_hos_model(tmp_path / "side.pt", HOmniStereo(stereo_config({"preset": "micro", "use_prior": False})),
                              STAGE_DISPARITY)
        common = ["--config", "unused.yaml", "--val", str(data / "val"), "--device", "cpu"]
        assert tool.main(common + ["--with-prior", str(stage2.weights), "--side-only", str(side),
                                   "--out", str(tmp_path / "abl")]) == 0
        rows = json.loads((tmp_path / "abl.json").read_text())["rows"]
        assert [r["variant"] for r in rows] == ["prior", "side_only"]
        assert all(r["metrics"]["pairs"] == 1 and r["metrics"]["mae"] > 0 for r in rows)
        assert "Side CNN alone" in (tmp_path / "abl.md").read_text()
        assert tool.main(common + ["--with-prior", str(side), "--side-only", str(stage2.weights),
                                   "--out", str(tmp_path / "swapped")]) == 2
        assert "trained with use_prior False, given as the 'prior' variant" in capsys.readouterr().err
