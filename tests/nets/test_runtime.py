import pytest
import torch

from omnivo.nets.runtime import flush_denormals


def test_flush_denormals_zeroes_subnormal_arithmetic():
    try:
        torch.set_flush_denormal(False)
        subnormal = torch.tensor([1e-40], dtype=torch.float32)  # made with flushing off
        assert (subnormal * 1.0).item() > 0.0  # a true subnormal without flushing
        if not flush_denormals():
            pytest.skip("this CPU has no flush-to-zero mode")
        assert (subnormal * 1.0).item() == 0.0
        assert (torch.tensor([1e-30]) * 1.0).item() == pytest.approx(1e-30)  # normal floats unchanged
    finally:
        torch.set_flush_denormal(False)


def test_loading_weights_flushes(tmp_path):
    from omnivo.nets.normal import NormalEstimator, normal_config
    from omnivo.nets.normal.inference import load_normal_estimator, save_normal_estimator

    micro = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
             "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
             "head": {"hidden_channels": 8}}
    path = save_normal_estimator(tmp_path / "w.pt", NormalEstimator(normal_config(micro)))
    try:
        torch.set_flush_denormal(False)
        load_normal_estimator(path)
        assert (torch.tensor([1e-40]) * 1.0).item() == 0.0 or not torch.set_flush_denormal(True)
    finally:
        torch.set_flush_denormal(False)
