"""The ``refine`` stage: the pool producer, the pool datasets and a tiny run through the shared trainer
that lowers the loss, resumes, and ships a weights file the backend loads."""

import json

import numpy as np
import pytest
import torch

from omnivo.errors import ConfigError, InputError
from omnivo.nets.refine.inference import load_refine_model
from omnivo.train.config import run_config
from omnivo.train.refine_data import (PoolConfig, RefinePool, augment_record, load_record, pool_files,
                                      produce_pool)
from omnivo.train.trainer import train

H, W = 32, 64
STEPS = 30
MODEL = {"widths": [8, 12, 16], "blocks": [1, 1, 1]}

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """Two scenes of two pairs each, rendered at 64×32 with their sgbm results; the held-out pool is
    another seed."""
    root = tmp_path_factory.mktemp("refine_pool")
    produce_pool(root / "train", PoolConfig(seed=3, width=W, height=H, pairs_per_scene=2, keep=3), scenes=2,
                 progress=False)
    produce_pool(root / "val", PoolConfig(seed=4, width=W, height=H, pairs_per_scene=1), scenes=1, progress=False)
    return root


@pytest.fixture(scope="module")
def normal_pool(tmp_path_factory):
    """As ``pool`` (fewer pairs), each pair also with the bundled normal network's prior."""
    root = tmp_path_factory.mktemp("refine_normal_pool")
    produce_pool(root / "train", PoolConfig(seed=3, width=W, height=H, pairs_per_scene=2), scenes=1,
                 progress=False, normals=True)
    produce_pool(root / "val", PoolConfig(seed=4, width=W, height=H, pairs_per_scene=1), scenes=1, progress=False,
                 normals=True)
    return root


def _run(pool, steps=STEPS, **train_keys):
    return run_config({"stage": "refine", "model": MODEL,
                       "data": {"pool": str(pool / "train"), "val": [str(pool / "val")], "samples_per_epoch": 4,
                                "crop_width": 32},
                       "optim": {"lr": 3e-3, "warmup_steps": 1, "weight_decay": 0.0},
                       "train": {"steps": steps, "batch_size": 2, "num_workers": 0, "log_every": 5,
                                 "checkpoint_every": 10, **train_keys}})


class TestPool:
    def test_rolling_pool_keeps_the_newest(self, pool):
        files = pool_files(pool / "train")
        assert [f.name for f in files] == ["3_0000001.npz", "3_0000002.npz", "3_0000003.npz"]

    def test_record_fields(self, pool):
        rec = load_record(pool_files(pool / "val")[0])
        assert rec["top"].shape == rec["bottom"].shape == (H, W, 3) and rec["top"].dtype == np.uint8
        assert rec["disparity"].shape == rec["gt_disparity"].shape == rec["valid"].shape == (H, W)
        assert rec["evidence"].shape[1:] == (H, W) and rec["theta"].shape == (H,)
        assert (rec["gt_disparity"] > 0).mean() > 0.5

    def test_roll_and_mirror_keep_columns_together(self, pool):
        rec = load_record(pool_files(pool / "val")[0])
        out = augment_record(rec, np.random.default_rng(0), 16)
        assert out["bottom"].shape == (H, 16, 3) and out["evidence"].shape[1:] == (H, 16)
        # every output column is one input column (the same one in every map)
        col = out["gt_disparity"][:, 5]
        k = [j for j in range(W) if np.array_equal(rec["gt_disparity"][:, j], col)]
        assert k and np.array_equal(out["disparity"][:, 5], rec["disparity"][:, k[0]])

    def test_normals_are_the_bundled_networks_heading_aligned_prior(self, normal_pool):
        from omnivo.nets.normal.inference import estimate_normals, load_normal_estimator

        rec = load_record(pool_files(normal_pool / "val")[0])
        assert rec["normals"].shape == (3, H, W) and rec["normals"].dtype == np.float16
        ref = estimate_normals(load_normal_estimator(), rec["bottom"]).normals_ha.transpose(2, 0, 1)
        np.testing.assert_allclose(rec["normals"].astype(np.float32), ref, atol=2e-3)

    def test_roll_keeps_and_mirror_negates_x_of_the_heading_aligned_normals(self, normal_pool):
        """A roll turns the rig about its vertical axis: heading-aligned normals are unchanged. A mirror
        maps λ → −λ: the same column's normals with x negated."""
        rec = load_record(pool_files(normal_pool / "val")[0])
        for seed in range(8):
            out = augment_record(rec, np.random.default_rng(seed), None)
            gt = out["gt_disparity"]
            matched = 0
            for c in (3, 20, 41):
                k = [j for j in range(W) if np.array_equal(rec["disparity"][:, j], out["disparity"][:, c])
                     and np.array_equal(rec["gt_disparity"][:, j], gt[:, c])]
                if len(k) != 1:
                    continue
                src, dst = rec["normals"][:, :, k[0]], out["normals"][:, :, c]
                mirrored = not np.array_equal(out["bottom"][:, c], rec["bottom"][:, k[0]]) or \
                    not np.array_equal(out["bottom"][:, (c + 1) % W], rec["bottom"][:, (k[0] + 1) % W])
                sign = np.array([-1, 1, 1], np.float16)[:, None] if mirrored else 1
                assert np.array_equal(dst, src * sign)
                matched += 1
            assert matched

    def test_dataset_is_seeded_per_epoch(self, pool):
        ds = RefinePool(pool / "train", samples=4, crop_width=32, seed=0)
        a = ds[1]["bottom"]
        assert torch.equal(a, ds[1]["bottom"])
        ds.set_epoch(1)
        assert not torch.equal(a, ds[1]["bottom"])

    def test_empty_pool_is_named(self, tmp_path):
        with pytest.raises(InputError, match="holds no pair yet"):
            RefinePool(tmp_path, samples=4, crop_width=None)


class TestTinyRun:
    def test_loss_decreases_and_weights_load(self, pool, tmp_path):
        result = train(_run(pool), tmp_path / "run", progress=False)
        rows = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
        losses = [r["loss"] for r in rows if r["kind"] == "train"]
        assert losses[-1] < losses[0]
        assert {"refine_mae", "sgbm_mae", "refine_ause"} <= set(result.metrics)
        model = load_refine_model(result.weights)
        assert model.cfg.widths == (8, 12, 16)

    def test_resume_continues(self, pool, tmp_path):
        first = train(_run(pool, steps=12), tmp_path / "run", progress=False, stop_at=10)
        assert not first.finished and first.steps == 10
        done = train(_run(pool, steps=12), tmp_path / "run", resume=True, progress=False)
        assert done.finished and done.steps == 12

    def test_normal_prior_run_loads_and_refines_in_the_backend(self, normal_pool, tmp_path):
        """A tiny run with ``model.normal_prior`` lowers the loss; the ``refine`` backend loads its
        checkpoint, runs the normal network on the bottom image and refines a pair."""
        from omnivo.io.calib import Calib
        from omnivo.stereo import load
        from omnivo.stereo.base import check_pair

        cfg = _run(normal_pool)
        cfg.model["normal_prior"] = True
        result = train(cfg, tmp_path / "run", progress=False)
        rows = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
        losses = [r["loss"] for r in rows if r["kind"] == "train"]
        assert losses[-1] < losses[0]
        assert load_refine_model(result.weights).cfg.normal_prior
        rec = load_record(pool_files(normal_pool / "val")[0])
        matcher = load("refine", checkpoint=str(result.weights), device="cpu")
        rig = check_pair(rec["top"], rec["bottom"], Calib(baseline=float(rec["baseline"]), fov_deg=None))
        out = matcher.match(rec["top"], rec["bottom"], rig, matcher.tables(rig))
        assert out.disparity.shape == (H, W) and np.isfinite(out.disparity[out.valid]).all()

    def test_a_prior_model_on_a_pool_without_normals_is_an_error(self, pool, tmp_path):
        cfg = _run(pool, steps=2)
        cfg.model["normal_prior"] = True
        with pytest.raises(ConfigError, match="refine_pool.py --normals"):
            train(cfg, tmp_path / "bad", progress=False)

    def test_config_errors(self, pool, tmp_path):
        cfg = _run(pool)
        cfg.data["crop_width"] = 30
        with pytest.raises(ConfigError, match="crop_width: must be a multiple of 8"):
            train(cfg, tmp_path / "bad", progress=False)
