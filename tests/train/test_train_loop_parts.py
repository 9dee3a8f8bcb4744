import pytest
import torch

from omnivo.errors import ConfigError
from omnivo.train.config import OptimConfig, run_config
from omnivo.train.distributed import resolve_device
from omnivo.train.sampler import ResumableDistributedSampler
from omnivo.train.schedule import ONECYCLE_START_DIV, lr_factor
from omnivo.train.stages import get_stage
from omnivo.train.trainer import make_optimizer


class TestSchedule:
    def test_cosine_warmup_then_decay(self):
        cfg = OptimConfig(schedule="cosine", warmup_steps=10, final_lr_ratio=0.1)
        assert lr_factor(cfg, 0, 0.0, 100) == pytest.approx(0.1)
        assert lr_factor(cfg, 9, 0.09, 100) == pytest.approx(1.0)
        assert lr_factor(cfg, 10, 0.10, 100) == pytest.approx(1.0)
        assert lr_factor(cfg, 55, 0.55, 100) == pytest.approx(0.55)  # half-way: (1 + 0.1) / 2
        assert lr_factor(cfg, 100, 1.0, 100) == pytest.approx(0.1)

    def test_onecycle_starts_low(self):
        cfg = OptimConfig(schedule="onecycle", warmup_steps=100)
        assert lr_factor(cfg, 0, 0.0, 1000) == pytest.approx(1 / ONECYCLE_START_DIV, rel=1e-2)
        assert lr_factor(cfg, 99, 0.099, 1000) == pytest.approx(1.0)

    def test_constant_and_time_progress(self):
        assert lr_factor(OptimConfig(schedule="constant", warmup_steps=2), 50, 0.9, 100) == 1.0
        cfg = OptimConfig(warmup_steps=0, final_lr_ratio=0.0)
        assert lr_factor(cfg, 10, 1.0, 100) == pytest.approx(0.0, abs=1e-12)  # time budget used up


class TestSampler:
    def test_skip_resumes_the_same_order(self):
        data = list(range(10))
        s = ResumableDistributedSampler(data, 1, 0, seed=3)
        s.set_epoch(2)
        full = list(s)
        assert sorted(full) == data
        s.set_start(4)
        assert list(s) == full[4:] and len(s) == 6
        s.set_epoch(3)
        assert list(s) != full and len(s) == 10

    def test_ranks_are_disjoint(self):
        data = list(range(10))
        parts = [list(ResumableDistributedSampler(data, 2, r, seed=0)) for r in (0, 1)]
        assert len(parts[0]) == len(parts[1]) == 5 and not set(parts[0]) & set(parts[1])


class TestConfig:
    def test_unknown_keys_and_types(self):
        with pytest.raises(ConfigError, match="config.train: unknown key 'stepz'"):
            run_config({"train": {"stepz": 3}})
        with pytest.raises(ConfigError, match="optim.schedule: expected one of"):
            run_config({"optim": {"schedule": "linear"}})
        with pytest.raises(ConfigError, match="config.model: expected a mapping"):
            run_config({"model": 3})

    def test_stage_registry(self):
        assert get_stage("normal").name == "normal"
        with pytest.raises(ConfigError, match="unknown stage"):
            get_stage("depth")


def test_optimizer_no_decay_on_biases_and_norms():
    m = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.LayerNorm(4))
    opt = make_optimizer(list(m.parameters()), OptimConfig(weight_decay=0.1))
    decays = {id(p): g["weight_decay"] for g in opt.param_groups for p in g["params"]}
    assert decays[id(m[0].weight)] == 0.1
    assert decays[id(m[0].bias)] == decays[id(m[1].weight)] == 0.0


def test_device_resolution():
    assert resolve_device("cpu") == torch.device("cpu")
    auto = resolve_device("auto")
    assert auto.type == (torch.accelerator.current_accelerator().type if torch.accelerator.is_available() else "cpu")
    with pytest.raises(ConfigError, match="not a torch device"):
        resolve_device("gpu9000")
