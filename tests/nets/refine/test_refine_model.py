"""The refinement network: shapes, the warp convention, the seam wrap, the checkpoint round trip."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from omnivo.errors import ConfigError
from omnivo.nets.refine.config import RefineConfig, config_dict, refine_config
from omnivo.nets.refine.inference import FrozenNet, grey_image, load_refine_model, save_refine_model
from omnivo.nets.refine.inputs import build_inputs, grey, mean_2x2, space_to_depth, warp_top
from omnivo.nets.refine.model import RefineNet, input_channels

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def _maps(b=2, h=32, w=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    top, bottom = torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g)
    disp = 4.0 * torch.rand(b, 1, h, w, generator=g)
    valid = torch.rand(b, 1, h, w, generator=g) > 0.2
    sigma = torch.rand(b, 1, h, w, generator=g) + 0.1
    evidence = torch.randn(b, RefineConfig().evidence_channels, h, w, generator=g)
    theta = torch.linspace(0.05, 3.09, h).view(1, 1, h, 1).expand(b, -1, -1, -1)
    return bottom, top, disp, valid, sigma, evidence, theta


def _random_head(net, seed=0):
    torch.manual_seed(seed)
    torch.nn.init.normal_(net.head.weight, std=0.1)
    return net


class TestWarp:
    def test_bottom_pixel_sees_top_at_v_plus_d(self):
        h, w = 16, 8
        top = torch.arange(h, dtype=torch.float32).view(1, 1, h, 1).expand(1, 1, h, w).contiguous()
        out = warp_top(top, torch.full((1, 1, h, w), 3.0))
        np.testing.assert_allclose(out[0, 0, : h - 3, 0].numpy(), np.arange(3, h), atol=1e-5)

    def test_zero_disparity_is_identity(self):
        top = torch.rand(1, 3, 8, 16)
        np.testing.assert_allclose(warp_top(top, torch.zeros(1, 1, 8, 16)).numpy(), top.numpy(), atol=1e-6)


    def test_offsets_are_warps_at_shifted_disparities(self):
        g = torch.Generator().manual_seed(3)
        top, d = torch.rand(2, 1, 16, 8, generator=g), 5.0 * torch.rand(2, 1, 16, 8, generator=g)
        out = warp_top(top, d, (0.0, -1.5, 2.0))
        assert out.shape == (2, 3, 16, 8)
        for i, k in enumerate((0.0, -1.5, 2.0)):
            torch.testing.assert_close(out[:, i:i + 1], warp_top(top, d + k), atol=1e-6, rtol=0)

    def test_offsets_keep_the_channels_of_each_offset_together(self):
        top = torch.rand(1, 3, 8, 4)
        out = warp_top(top, torch.zeros(1, 1, 8, 4), (0.0, 1.0))
        torch.testing.assert_close(out[:, :3], top)
        torch.testing.assert_close(out[:, 3:, :-1], top[:, :, 1:])


class TestInputHelpers:
    def test_mean_2x2_is_avg_pool(self):
        x = torch.randn(2, 5, 12, 18)
        torch.testing.assert_close(mean_2x2(x), F.avg_pool2d(x, 2))

    def test_mean_2x2_drops_an_odd_last_row_and_column(self):
        x = torch.randn(1, 2, 7, 9)
        torch.testing.assert_close(mean_2x2(x), F.avg_pool2d(x, 2))

    def test_space_to_depth_is_pixel_unshuffle(self):
        x = torch.randn(2, 7, 8, 12)
        torch.testing.assert_close(space_to_depth(x), F.pixel_unshuffle(x, 2))

    def test_grey_weights_and_a_grey_image_unchanged(self):
        img = torch.zeros(1, 3, 2, 2)
        img[:, 1] = 1.0
        torch.testing.assert_close(grey(img), torch.full((1, 1, 2, 2), 0.587))
        g = torch.rand(1, 1, 4, 4)
        assert grey(g) is g

    def test_grey_image_matches_the_tensor_grey(self):
        rgb = np.random.default_rng(0).integers(0, 256, (6, 10, 3), dtype=np.uint8)
        t = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0
        np.testing.assert_allclose(grey_image(rgb), grey(t)[0, 0].numpy(), atol=1e-6)


class TestFrozenNet:
    def test_same_outputs_as_the_model_and_one_trace_per_shape(self):
        net = _random_head(RefineNet(RefineConfig(widths=(8, 12, 16), blocks=(1, 1, 1)))).eval()
        frozen = FrozenNet(net)
        with torch.no_grad():
            for h, w in ((32, 64), (32, 64), (24, 40)):
                maps = _maps(b=1, h=h, w=w)
                a = net.refine(*maps, full_sphere=True)
                b = net.refine(*maps, full_sphere=True, net=frozen)
                for x, y in zip(a, b):
                    torch.testing.assert_close(x, y, atol=1e-4, rtol=0)
        assert len(frozen._traced) == 2


class TestShapes:
    def test_inputs_at_half_resolution(self):
        cfg = RefineConfig()
        x = build_inputs(cfg, *_maps())
        assert x.shape == (2, input_channels(cfg), 16, 32)

    @pytest.mark.parametrize("h, w, sphere", [(32, 64, True), (30, 60, True), (24, 40, False)])
    def test_refine_output(self, h, w, sphere):
        net = _random_head(RefineNet(RefineConfig())).eval()
        with torch.no_grad():
            d, log_sigma = net.refine(*_maps(h=h, w=w), full_sphere=sphere)
        assert d.shape == log_sigma.shape == (2, 1, h, w)
        assert torch.isfinite(d).all() and torch.isfinite(log_sigma).all()

    def test_zero_head_keeps_the_sgbm_disparity(self):
        maps = _maps()
        with torch.no_grad():
            d, log_sigma = RefineNet(RefineConfig()).refine(*maps)
        torch.testing.assert_close(d, maps[2])
        assert torch.allclose(log_sigma, torch.zeros_like(log_sigma) + np.log(32 / 256))

    def test_seam_wrap_brings_the_seam_closer_to_an_interior_column(self):
        net = _random_head(RefineNet(RefineConfig())).eval()
        maps = _maps(b=1, h=32, w=64)
        rolled = [torch.roll(m, 32, dims=-1) if m.shape[-1] == 64 else m for m in maps]
        seam = torch.cat([torch.arange(0, 4), torch.arange(60, 64)])
        errors = []
        with torch.no_grad():
            for wrap in (True, False):
                d, _ = net.refine(*maps, full_sphere=wrap)
                d_mid, _ = net.refine(*rolled, full_sphere=wrap)  # the seam columns now in the middle
                errors.append(float((d[..., seam] - torch.roll(d_mid, -32, dims=-1)[..., seam]).abs().mean()))
        assert errors[0] < 0.5 * errors[1]


class TestConfig:
    def test_unknown_and_bad_keys(self):
        with pytest.raises(ConfigError, match="unknown key 'width'"):
            refine_config({"width": 3})
        with pytest.raises(ConfigError, match="widths"):
            refine_config({"widths": [8, 8]})

    def test_dict_round_trip(self):
        cfg = RefineConfig(widths=(8, 12, 16), blocks=(1, 0, 1), evidence_channels=4)
        assert refine_config(config_dict(cfg)) == cfg


class TestCheckpointRoundTrip:
    @pytest.mark.parametrize("half", [False, True])
    def test_same_outputs(self, tmp_path, half):
        cfg = RefineConfig(widths=(8, 12, 16), blocks=(1, 1, 1))
        net = _random_head(RefineNet(cfg)).eval()
        path = save_refine_model(tmp_path / "r.pt", net, meta={"steps": 3}, half=half)
        loaded = load_refine_model(path)
        assert loaded.cfg == cfg
        maps = _maps()
        with torch.no_grad():
            a, b = net.refine(*maps), loaded.refine(*maps)
        tol = 2e-2 if half else 1e-6
        for x, y in zip(a, b):
            torch.testing.assert_close(x, y, atol=tol, rtol=0)
