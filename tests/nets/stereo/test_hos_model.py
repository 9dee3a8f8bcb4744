"""The assembled H-OmniStereo network: configs and presets, shapes at any size, the paper preset,
longitude roll equivariance, the frozen prior."""

import pytest
import torch

from omnivo.errors import ConfigError
from omnivo.nets.normal import lonlat_map, normal_config
from omnivo.nets.normal.config import config_dict as normal_config_dict
from omnivo.nets.stereo import HOmniStereo, stereo_config
from omnivo.nets.stereo.config import config_dict, stored_stereo_config

MICRO = {"preset": "micro"}
ROLL_TOLERANCE_PX = 1e-3


def _inputs(b, h, w, fov=None, seed=1):
    g = torch.Generator().manual_seed(seed)
    ll = lonlat_map(h, w, fov)[None].expand(b, -1, -1, -1)
    return torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g), ll


def _model(section=MICRO, seed=0):
    torch.manual_seed(seed)
    return HOmniStereo(stereo_config(section)).eval()


class TestConfig:
    def test_presets(self):
        tiny, paper = stereo_config({"preset": "tiny"}), stereo_config({"preset": "paper"})
        assert paper.max_disparity == 256 and paper.iterations == 22
        assert paper.update.hidden_dims == (128, 128, 128)
        assert paper.prior == normal_config_dict(normal_config({"preset": "paper"}))
        assert tiny.prior == normal_config_dict(normal_config({"preset": "tiny"}))
        assert (tiny.lookup.radius, tiny.lookup.levels) == (paper.lookup.radius, paper.lookup.levels) == (4, 2)
        assert stereo_config(None) == tiny

    def test_round_trip_stores_the_full_prior(self):
        prior = {"preset": "tiny", "vit": {"depth": 4, "feature_blocks": [1, 2, 3]}}
        cfg = stereo_config({"preset": "tiny", "prior": prior, "update": {"hidden_dims": [24]}})
        stored = config_dict(cfg)
        assert "preset" not in stored["prior"] and stored["prior"]["vit"]["depth"] == 4
        assert stereo_config(stored) == cfg
        assert stored_stereo_config(stored) == cfg

    def test_stored_prior_from_before_the_stem_has_plain_patches(self):
        stored = config_dict(stereo_config({"preset": "tiny"}))
        del stored["prior"]["stem"]
        assert list(stored_stereo_config(stored).prior["stem"]["channels"]) == []
        assert list(stereo_config(stored).prior["stem"]["channels"]) == [16, 32, 64, 128]

    @pytest.mark.parametrize("section, match", [
        ({"updates": {}}, "model: unknown key 'updates'"),
        ({"preset": "huge"}, "unknown preset"),
        ({"max_disparity": 100}, "max_disparity: must be a positive multiple of 8"),
        ({"cost_volume": {"groups": 5}}, "cost_volume.groups: must divide the 48"),
        ({"use_prior": False, "cost_volume": {"groups": 3}}, "must divide the 32"),
        ({"prior": {"vit": {"dimm": 3}}}, r"model.prior.vit: unknown key 'dimm'"),
        ({"update": {"hidden_dims": []}}, "update.hidden_dims"),
        ({"cost_filter": {"heads": 3}}, "cost_filter.heads"),
    ])
    def test_errors(self, section, match):
        with pytest.raises(ConfigError, match=match):
            stereo_config(section)


class TestForward:
    @pytest.mark.parametrize("h, w, fov", [
        (32, 64, None),                     # full sphere, 2:1 like 1024x512
        (40, 72, (-90, 90, -45, 45)),       # non-square partial FoV, not a multiple of 8: padded
        (24, 24, (-30, 30, -30, 30)),       # square crop
    ])
    def test_shapes_at_any_size(self, h, w, fov):
        model = _model()
        top, bottom, ll = _inputs(2, h, w, fov)
        with torch.no_grad():
            out = model(top, bottom, ll)
        assert out.init_disparity.shape == (2, 1, h, w) and len(out.iterations) == model.cfg.iterations
        for disp, log_sigma in out.iterations:
            assert disp.shape == log_sigma.shape == (2, 1, h, w)
            assert torch.isfinite(disp).all() and torch.isfinite(log_sigma).all()
        assert (out.init_disparity >= 0).all() and out.init_disparity.max() <= model.cfg.max_disparity

    def test_inference_options(self):
        model = _model()
        top, bottom, ll = _inputs(1, 32, 64)
        with torch.no_grad():
            full = model(top, bottom, ll, iterations=4)
            last = model(top, bottom, ll, iterations=4, all_iterations=False, uncertainty=False)
        assert len(full.iterations) == 4 and len(last.iterations) == 1 and last.iterations[0][1] is None
        torch.testing.assert_close(last.iterations[0][0], full.iterations[-1][0])  # branches are independent

    def test_tiny_preset_at_a_2_to_1_aspect(self):
        model = _model({"preset": "tiny"})
        top, bottom, ll = _inputs(1, 64, 128)
        with torch.no_grad():
            disp, log_sigma = model(top, bottom, ll, all_iterations=False).iterations[-1]
        assert disp.shape == log_sigma.shape == (1, 1, 64, 128) and torch.isfinite(disp).all()

    def test_paper_preset_forward(self):
        with torch.device("meta"):
            model = HOmniStereo(stereo_config({"preset": "paper"}))
        model = model.to_empty(device="cpu").eval()
        with torch.no_grad():  # cheap init: the wiring is checked, not the init scheme
            for p in model.prior.parameters():
                p.zero_()
            for name, p in model.named_parameters():
                if not name.startswith("prior."):
                    p.normal_(0.0, 0.02)
        n_stereo = sum(p.numel() for n, p in model.named_parameters() if not n.startswith("prior."))
        assert model.cfg.iterations == 22 and model.candidates == 64 and len(model.refine.grus) == 3
        top, bottom, ll = _inputs(1, 32, 64)
        with torch.inference_mode():
            out = model(top, bottom, ll, iterations=2)  # the iterations repeat one wiring
        assert 5e6 < n_stereo < 40e6
        assert out.iterations[-1][0].shape == (1, 1, 32, 64) and torch.isfinite(out.iterations[-1][0]).all()


class TestLongitudeWrap:
    """Circular padding: on a full sphere, rolling the input by whole 1/8-resolution columns (the
    coarsest stride of the micro preset) rolls every output.  The prior (ViT with a patch grid and
    relative position encoding) is not roll equivariant, so these use the side CNN alone."""

    @pytest.mark.parametrize("shift", [8, 24])
    def test_roll_equivariance(self, shift):
        model = _model({"preset": "micro", "use_prior": False})
        top, bottom, ll = _inputs(1, 32, 64)
        roll = lambda t: torch.roll(t, shift, dims=-1)  # noqa: E731
        with torch.no_grad():
            a = model(top, bottom, ll)
            b = model(roll(top), roll(bottom), roll(ll))
        torch.testing.assert_close(b.init_disparity, roll(a.init_disparity), atol=ROLL_TOLERANCE_PX, rtol=0)
        for (da, ua), (db, ub) in zip(a.iterations, b.iterations):
            torch.testing.assert_close(db, roll(da), atol=ROLL_TOLERANCE_PX, rtol=0)
            torch.testing.assert_close(ub, roll(ua), atol=ROLL_TOLERANCE_PX, rtol=0)

    def test_partial_fov_does_not_wrap(self):
        """Without 360° the columns are zero padded, so a roll changes the result (the test above can fail)."""
        model = _model({"preset": "micro", "use_prior": False})
        top, bottom, ll = _inputs(1, 32, 64, (-90, 90, -45, 45))
        roll = lambda t: torch.roll(t, 8, dims=-1)  # noqa: E731
        with torch.no_grad():
            a = model(top, bottom, ll).iterations[-1][0]
            b = model(roll(top), roll(bottom), roll(ll)).iterations[-1][0]
        assert (b - roll(a)).abs().max() > 10 * ROLL_TOLERANCE_PX


class TestPrior:
    def test_prior_stays_in_eval_mode_and_gets_no_gradient(self):
        model = _model().train()
        assert model.training and not model.prior.training
        top, bottom, ll = _inputs(1, 32, 32)
        out = model(top, bottom, ll, uncertainty=False)
        out.iterations[-1][0].mean().backward()
        assert all(p.grad is None for p in model.prior.parameters())
        assert model.adapter.proj.weight.grad is not None and model.adapter.proj.weight.grad.abs().sum() > 0

    def test_side_cnn_alone_has_no_prior(self):
        model = _model({"preset": "micro", "use_prior": False})
        assert model.prior is None and model.adapter is None
        assert not any(n.startswith("prior.") for n, _ in model.named_parameters())
