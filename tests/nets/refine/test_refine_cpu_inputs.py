"""The numpy/OpenCV input builder equals the torch one (channel for channel, within float rounding)."""

import numpy as np
import pytest
import torch

from omnivo.errors import ConfigError
from omnivo.nets.refine.config import RefineConfig
from omnivo.nets.refine.cpu_inputs import build_inputs_cpu
from omnivo.nets.refine.inference import grey_image, predict
from omnivo.nets.refine.inputs import INVALID_SIGMA_PX, build_inputs
from omnivo.nets.refine.model import RefineNet, input_channels

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def _pair(h=32, w=64, seed=0, cfg=RefineConfig()):
    """uint8 RGB pair and sgbm-like maps (numpy), some of the disparities pointing past the image."""
    rng = np.random.default_rng(seed)
    top, bottom = (rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(2))
    disparity = rng.uniform(-1.0, 8.0, (h, w)).astype(np.float32)  # some past the top / bottom rows
    valid = rng.random((h, w)) > 0.2
    sigma = np.where(valid, rng.uniform(0.1, 2.0, (h, w)), np.inf).astype(np.float32)
    evidence = [rng.normal(size=(h, w)).astype(np.float32) for _ in range(cfg.evidence_channels)]
    theta = np.linspace(0.05, 3.09, h, dtype=np.float32)
    return top, bottom, disparity, valid, sigma, evidence, theta


def _normals(h, w, seed=1):
    """(3, H, W) float32 unit vectors (a stand-in for the normal prior)."""
    n = np.random.default_rng(seed).normal(size=(3, h, w)).astype(np.float32)
    return n / np.linalg.norm(n, axis=0, keepdims=True)


def _torch_inputs(cfg, top, bottom, disparity, valid, sigma, evidence, theta, normals=None):
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None, None]  # noqa: E731
    sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
    ev = torch.from_numpy(np.stack(evidence[:cfg.evidence_channels]) if cfg.evidence_channels
                          else np.zeros((0,) + disparity.shape, np.float32))[None]
    prior = None if normals is None else torch.from_numpy(normals)[None]
    return build_inputs(cfg, t(grey_image(bottom)), t(grey_image(top)), t(disparity), t(valid), t(sig), ev,
                        torch.from_numpy(theta).view(1, 1, -1, 1), prior)[0].numpy()


class TestBuildInputsCpu:
    @pytest.mark.parametrize("h, w", [(32, 64), (64, 128), (256, 512)])
    def test_equals_the_torch_builder(self, h, w):
        """Every channel: the images' phases, the warped top image at the five offsets (borders
        repeated where d points past the image), the maps' 2 × 2 means, sin θ and cos θ; at 256 rows
        the offsets are in px unscaled, at 32 and 64 scaled by H / 256."""
        cfg = RefineConfig()
        top, bottom, disparity, valid, sigma, evidence, theta = _pair(h, w)
        sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
        x = build_inputs_cpu(cfg, grey_image(bottom), grey_image(top), disparity, valid, sig, evidence, theta)
        ref = _torch_inputs(cfg, top, bottom, disparity, valid, sigma, evidence, theta)
        assert x.shape == ref.shape == (input_channels(cfg), h // 2, w // 2) and x.dtype == np.float32
        np.testing.assert_allclose(x, ref, rtol=0, atol=2e-5)

    def test_without_evidence_channels(self):
        cfg = RefineConfig(evidence_channels=0)
        top, bottom, disparity, valid, sigma, evidence, theta = _pair(cfg=cfg)
        sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
        x = build_inputs_cpu(cfg, grey_image(bottom), grey_image(top), disparity, valid, sig, evidence, theta)
        np.testing.assert_allclose(x, _torch_inputs(cfg, top, bottom, disparity, valid, sigma, evidence, theta),
                                   rtol=0, atol=2e-5)

    def test_with_the_normal_prior(self):
        """Three more channels (the normals' 2 × 2 means, after the evidence, before sin θ / cos θ),
        equal in both builders; a model that takes the prior refuses to run without it."""
        cfg = RefineConfig(normal_prior=True)
        top, bottom, disparity, valid, sigma, evidence, theta = _pair(cfg=cfg)
        normals = _normals(*disparity.shape)
        sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
        x = build_inputs_cpu(cfg, grey_image(bottom), grey_image(top), disparity, valid, sig, evidence, theta, normals)
        assert x.shape[0] == input_channels(cfg) == input_channels(RefineConfig()) + 3
        np.testing.assert_allclose(x, _torch_inputs(cfg, top, bottom, disparity, valid, sigma, evidence, theta, normals),
                                   rtol=0, atol=2e-5)
        np.testing.assert_allclose(x[-5:-2], normals.reshape(3, 16, 2, 32, 2).mean(axis=(2, 4)), atol=1e-6)
        with pytest.raises(ConfigError, match="normal prior"):
            build_inputs_cpu(cfg, grey_image(bottom), grey_image(top), disparity, valid, sig, evidence, theta)
        with pytest.raises(ConfigError, match="normal prior"):
            _torch_inputs(cfg, top, bottom, disparity, valid, sigma, evidence, theta)


class TestPredictOnCpu:
    def test_predict_equals_the_torch_inputs_path(self):
        """``predict`` on a CPU (the numpy inputs) gives the eager model's refinement of the torch inputs."""
        torch.manual_seed(0)
        net = RefineNet(RefineConfig())
        torch.nn.init.normal_(net.head.weight, std=0.1)
        net.eval()
        top, bottom, disparity, valid, sigma, evidence, theta = _pair(32, 64, seed=3)
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None, None]  # noqa: E731
        sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
        theta_t = torch.from_numpy(theta).view(1, 1, -1, 1)
        d, sigma_px = predict(net, top, bottom, disparity, valid, sigma, evidence, theta_t, True)
        with torch.no_grad():
            ref_d, ref_log = net.refine(t(grey_image(bottom)), t(grey_image(top)), t(disparity), t(valid), t(sig),
                                        torch.from_numpy(np.stack(evidence))[None], theta_t, True)
        np.testing.assert_allclose(d, ref_d[0, 0].numpy(), rtol=0, atol=1e-4)
        np.testing.assert_allclose(sigma_px, torch.exp(ref_log[0, 0]).numpy(), rtol=1e-4, atol=0)
        assert not np.allclose(d, disparity)  # the random head does change the disparity
