import csv
import json
import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from box_room import write_box_pairs
from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import load_weights
from omnivo.nets.normal.inference import load_normal_estimator
from omnivo.train.config import run_config
from omnivo.train.trainer import train

pytestmark = pytest.mark.slow  # end to end: training runs (skipped by `pytest -m "not slow"`)

H, W = 32, 64
STEPS = 4
MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("normal_data")
    write_box_pairs(root / "train", 8, H, W, seed=1)
    write_box_pairs(root / "val", 2, H, W, seed=2)
    return root


def micro_run(data, **train):
    return run_config({
        "model": MICRO,
        "data": {"train": [str(data / "train")], "val": [str(data / "val")], "eval_size": [W, H],
                 "augment": {"resize_height": [32, 48], "crop": [32, 32]}},
        "optim": {"lr": 2e-3, "warmup_steps": 2},
        "train": {"steps": STEPS, "batch_size": 2, "num_workers": 0, "log_every": 2, "checkpoint_every": 0,
                  **train},
    })


@pytest.fixture(scope="module")
def straight(data, tmp_path_factory):
    """A complete micro run (shared by the tests that inspect one)."""
    out = tmp_path_factory.mktemp("straight")
    return out, train(micro_run(data), out, progress=False)


def test_run_writes_logs_weights_and_card(straight):
    out, result = straight
    assert result.finished and result.steps == STEPS
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    assert [int(r["step"]) for r in rows] == [2, 4]
    assert {"loss", "lr", "grad_norm", "mean_deg", "samples_per_s"} <= set(rows[0])
    evals = [json.loads(line) for line in open(out / "metrics.jsonl") if '"eval"' in line]
    assert len(evals) == 1 and 0 < evals[0]["mean_deg"] < 180 and evals[0]["count"] == 2 * H * W
    card = json.loads((out / "model_card.json").read_text())
    assert card["training"]["steps"] == STEPS
    assert card["validation (held-out)"]["mean_deg"] == evals[0]["mean_deg"]
    assert "cpu" in card["hardware"]
    model = load_normal_estimator(result.weights)  # final.pt is a normal weights file
    assert load_weights(result.weights, "normal")["meta"]["steps"] == STEPS
    assert sum(p.numel() for p in model.parameters()) == card["model"]["parameters"]


def test_resume_continues_identically(data, straight, tmp_path):
    part = train(micro_run(data), tmp_path, progress=False, stop_at=STEPS // 2)
    assert not part.finished and part.steps == STEPS // 2
    resumed = train(micro_run(data), tmp_path, progress=False, resume=True)
    assert resumed.steps == STEPS
    a, b = straight[1].model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    rows = list(csv.DictReader(open(tmp_path / "train_log.csv")))
    assert [int(r["step"]) for r in rows] == [2, 4]  # the log continues


def test_resume_errors(data, tmp_path):
    with pytest.raises(ConfigError, match="nothing to resume"):
        train(micro_run(data), tmp_path, progress=False, resume=True)
    train(micro_run(data, steps=2), tmp_path, progress=False)
    other = micro_run(data)
    other.model = {**MICRO, "head": {"hidden_channels": 4}}
    with pytest.raises(ConfigError, match="model config differs"):
        train(other, tmp_path, progress=False, resume=True)


def test_time_budget_stops_with_decayed_schedule(data, tmp_path):
    result = train(micro_run(data, steps=1000, time_budget_min=1e-6), tmp_path, progress=False)
    assert result.finished and result.steps == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, data, out) -> None:
    os.environ.update(WORLD_SIZE=str(world), RANK=str(rank), LOCAL_RANK=str(rank),
                      MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    cfg = micro_run(data, device="cpu")
    cfg.data["val"] = []
    result = train(cfg, out, progress=False)
    flat = torch.cat([p.detach().flatten() for p in result.model.parameters()])
    torch.save({"params": flat, "loss": result.train_loss}, out / f"rank{rank}.pt")


def test_ddp_two_cpu_processes_stay_in_sync(data, straight, tmp_path):
    """torch DDP (gloo), 2 processes: identical parameters after training, different from one process's."""
    mp.start_processes(_ddp_worker, args=(2, _free_port(), data, tmp_path), nprocs=2, join=True,
                       start_method="fork")  # fork: no re-import of torch in the children (fast)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1))
    assert torch.equal(r0["params"], r1["params"])
    assert r0["loss"] == r1["loss"]  # the logged loss is averaged over the ranks
    single = torch.cat([p.detach().flatten() for p in straight[1].model.parameters()])
    assert not torch.allclose(r0["params"], single)  # averaged gradients of 2 × the data
    assert load_weights(tmp_path / "final.pt", "normal")["meta"]["steps"] == STEPS  # rank 0 wrote it
