import math
import time

import numpy as np
import pytest
import torch

from omnivo.errors import ConfigError
from omnivo.nets.normal import NormalEstimator, lonlat_map, normal_config, to_camera_frame, to_heading_aligned
from omnivo.nets.normal.config import config_dict

MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


def _inputs(b, h, w, fov=None):
    torch.manual_seed(1)
    return torch.rand(b, 3, h, w), lonlat_map(h, w, fov)[None].expand(b, -1, -1, -1)


class TestConfig:
    def test_presets(self):
        tiny, paper = normal_config({"preset": "tiny"}), normal_config({"preset": "paper"})
        assert (paper.vit.dim, paper.vit.depth, paper.vit.heads) == (1024, 24, 16)
        assert paper.decoder.out_stride == 1
        assert paper.stem.channels == () and len(tiny.stem.channels) == 4  # plain patches vs conv stem
        assert tiny.vit.dim < paper.vit.dim
        assert normal_config(None) == tiny

    def test_overrides_and_round_trip(self):
        cfg = normal_config({"preset": "tiny", "vit": {"depth": 4, "feature_blocks": [1, 2, 3]}})
        assert cfg.vit.depth == 4 and cfg.vit.feature_blocks == (1, 2, 3)
        assert normal_config(config_dict(cfg)) == cfg

    @pytest.mark.parametrize("section, match", [
        ({"vit": {"dimm": 3}}, "model.vit: unknown key 'dimm'"),
        ({"colour": 1}, "unknown key 'colour'"),
        ({"preset": "huge"}, "unknown preset"),
        ({"vit": {"dim": "big"}}, "model.vit.dim: expected a number"),
        ({"output_frame": "world"}, "output_frame: expected one of"),
        ({"vit": {"feature_blocks": [5]}}, "decoder.level_channels: needs one value"),
    ])
    def test_errors(self, section, match):
        with pytest.raises(ConfigError, match=match):
            normal_config(section)


class TestNormalEstimator:
    def test_tiny_shapes_unit_length_any_size(self):
        model = NormalEstimator(normal_config({"preset": "tiny"}))
        img, ll = _inputs(2, 40, 72)  # not multiples of the patch size
        out = model(img, ll)
        assert out.normals_ha.shape == (2, 3, 40, 72)
        assert out.latent.shape == (2, model.latent_channels, 20, 36) and out.latent_stride == 2
        assert torch.allclose(out.normals_ha.norm(dim=1), torch.ones(2, 40, 72), atol=1e-5)

    def test_paper_preset_forward(self):
        start = time.perf_counter()
        with torch.device("meta"):
            model = NormalEstimator(normal_config({"preset": "paper"}))
        model = model.to_empty(device="cpu")
        with torch.no_grad():  # cheap init: the test checks the wiring, not the init scheme
            for p in model.parameters():
                p.normal_(0.0, 0.02)
        n_params = sum(p.numel() for p in model.parameters())
        img, ll = _inputs(1, 32, 64)
        with torch.inference_mode():
            out = model(img, ll)
        assert 300e6 < n_params < 450e6  # ViT-L (≈ 304 M) + ray cross-attention + DPT-L-like decoder
        assert model.stem is None and model.backbone.patch_embed is not None
        assert out.normals_ha.shape == (1, 3, 32, 64) and out.latent.shape[-2:] == (32, 64)
        assert torch.isfinite(out.normals_ha).all()
        assert torch.allclose(out.normals_ha.norm(dim=1), torch.ones(1, 32, 64), atol=1e-4)
        assert time.perf_counter() - start < 30

    def test_lonlat_changes_prediction(self):
        model = NormalEstimator(normal_config(MICRO))
        img, ll = _inputs(1, 32, 64)
        a = model(img, ll).normals_ha
        b = model(img, lonlat_map(32, 64, (-90, 90, -45, 45))[None]).normals_ha
        assert not torch.allclose(a, b, atol=1e-4)

    def test_camera_variant_returns_heading_aligned(self):
        """output_frame=camera: the head's camera-frame output is rotated to heading-aligned."""
        cfg = normal_config({**MICRO, "output_frame": "camera"})
        model = NormalEstimator(cfg)
        img, ll = _inputs(1, 32, 64)
        out = model(img, ll)
        torch.manual_seed(0)
        ref = NormalEstimator(normal_config({**MICRO, "output_frame": "heading_aligned"}))
        ref.load_state_dict(model.state_dict())
        raw = ref(img, ll).normals_ha  # same weights: the raw head output
        assert torch.allclose(to_camera_frame(out.normals_ha, ll), raw, atol=1e-5)

    def test_bad_input_shapes(self):
        model = NormalEstimator(normal_config(MICRO))
        with pytest.raises(ValueError, match="lonlat"):
            model(torch.rand(1, 3, 16, 32), torch.rand(1, 2, 16, 16))


class TestFrames:
    def test_wall_seen_head_on(self):
        """A wall at longitude 90° (camera +x) seen head-on: n_cam = (−1, 0, 0), n_HA = (0, 0, −1)."""
        ha = torch.tensor([0.0, 0.0, -1.0]).view(1, 3, 1, 1)
        ll = torch.tensor([math.pi / 2, 0.0]).view(1, 2, 1, 1)
        assert torch.allclose(to_camera_frame(ha, ll).flatten(), torch.tensor([-1.0, 0.0, 0.0]), atol=1e-6)

    def test_round_trip(self):
        n = torch.nn.functional.normalize(torch.randn(2, 3, 4, 8), dim=1)
        ll = lonlat_map(4, 8)[None].expand(2, -1, -1, -1)
        assert torch.allclose(to_camera_frame(to_heading_aligned(n, ll), ll), n, atol=1e-6)
        assert not np.allclose(to_heading_aligned(n, ll).numpy(), n.numpy())
