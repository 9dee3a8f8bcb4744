"""The ``refine`` backend: registry, config, checkpoint errors and the result contract (disparity on
the bottom image, depth from the common conversion) with an untrained checkpoint made here."""

import numpy as np
import pytest
import torch

import omnivo.stereo as stereo
from omnivo.errors import ConfigError, InputError
from omnivo.geometry.spherical_stereo import disparity_px_to_depth
from omnivo.nets.refine import inference
from omnivo.nets.refine.config import RefineConfig
from omnivo.nets.refine.inference import save_refine_model
from omnivo.nets.refine.model import RefineNet
from omnivo.stereo.refine import RefineMatcher

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def zero_checkpoint(tmp_path_factory):
    """An untrained network: its head is zero-initialised, so it returns sgbm's disparity."""
    torch.manual_seed(0)
    return save_refine_model(tmp_path_factory.mktemp("refine") / "zero.pt", RefineNet(RefineConfig()))


@pytest.fixture(scope="module")
def random_checkpoint(tmp_path_factory):
    """A network with a random head (non-zero residual and log σ)."""
    torch.manual_seed(1)
    net = RefineNet(RefineConfig())
    torch.nn.init.normal_(net.head.weight, std=0.05)
    return save_refine_model(tmp_path_factory.mktemp("refine") / "random.pt", net)


@pytest.fixture
def nothing_bundled(monkeypatch, tmp_path):
    monkeypatch.setattr(inference, "DEFAULT_CHECKPOINT", tmp_path / "refine.pt")


class TestRegistryAndConfig:
    def test_registered_and_cheap_to_create(self):
        assert "refine" in stereo.available()
        m = stereo.load("refine", device="cpu")
        assert isinstance(m, RefineMatcher) and m._model is None

    @pytest.mark.parametrize("values, match", [
        ({"min_depth": 0}, "refine config.min_depth: must be > 0"),
        ({"iterations": 3}, "refine config: unknown key 'iterations'"),
        ({"keep_sgbm_px": -0.1}, "refine config.keep_sgbm_px: must be ≥ 0"),
    ])
    def test_config_errors(self, values, match):
        with pytest.raises(ConfigError, match=match):
            stereo.load("refine", **values)


class TestCheckpointErrors:
    def test_nothing_bundled(self, nothing_bundled, room_pair):
        top, bottom, _, _, calib = room_pair
        assert "no trained refine checkpoint is bundled" in RefineMatcher.weights_missing()
        with pytest.raises(ConfigError, match="no trained refine checkpoint is bundled"):
            stereo.load("refine")(top, bottom, calib)

    def test_missing_file(self, tmp_path, room_pair):
        top, bottom, _, _, calib = room_pair
        with pytest.raises(InputError, match="checkpoint not found"):
            stereo.load("refine", checkpoint=str(tmp_path / "nope.pt"))(top, bottom, calib)


class TestResult:
    def test_untrained_network_returns_sgbm(self, zero_checkpoint, room_pair):
        top, bottom, _, _, calib = room_pair
        r = stereo.load("refine", checkpoint=str(zero_checkpoint), device="cpu")(top, bottom, calib)
        s = stereo.load("sgbm")(top, bottom, calib)
        both = r.valid & s.valid
        assert both.mean() > 0.9
        np.testing.assert_allclose(r.disparity[both], s.disparity[both], atol=1e-4)

    def test_contract(self, random_checkpoint, room_pair):
        top, bottom, _, gt_disp, calib = room_pair
        r = stereo.load("refine", checkpoint=str(random_checkpoint), device="cpu")(top, bottom, calib)
        h, w = bottom.shape[:2]
        for field, dtype in (("disparity", np.float32), ("depth", np.float32), ("uncertainty", np.float32),
                             ("valid", np.bool_)):
            arr = getattr(r, field)
            assert arr.shape == (h, w) and arr.dtype == dtype, field
        assert r.valid.mean() > 0.9
        assert (r.depth[~r.valid] == 0).all() and (r.depth[r.valid] > 0).all()
        assert (r.disparity[~r.valid] == 0).all() and np.isinf(r.uncertainty[~r.valid]).all()
        assert np.isfinite(r.uncertainty[r.valid]).all() and (r.uncertainty[r.valid] > 0).all()
        np.testing.assert_allclose(r.depth[r.valid], disparity_px_to_depth(r.disparity, calib.baseline)[r.valid],
                                   rtol=1e-4, atol=1e-6)
        # disparity on the bottom image: close to the bottom-referenced ground truth on most pixels
        ok = r.valid & (gt_disp > 0)
        assert np.median(np.abs(r.disparity[ok] - gt_disp[ok])) < 1.0


class TestKeepSgbm:
    def test_sgbm_kept_where_the_network_moves_it_little(self, random_checkpoint, room_pair):
        top, bottom, _, _, calib = room_pair
        net = stereo.load("refine", checkpoint=str(random_checkpoint), device="cpu",
                          keep_sgbm_px=0.0)(top, bottom, calib)
        s = stereo.load("sgbm")(top, bottom, calib)
        moved = np.abs(net.disparity - s.disparity)
        threshold = float(np.median(moved[s.valid]))  # about half the pixels are kept
        kept = stereo.load("refine", checkpoint=str(random_checkpoint), device="cpu",
                           keep_sgbm_px=threshold)(top, bottom, calib)
        small = s.valid & (moved < threshold)
        assert 0.2 < small.mean() < 0.8
        np.testing.assert_array_equal(kept.disparity[small], s.disparity[small])
        np.testing.assert_array_equal(kept.uncertainty[small], s.uncertainty[small])
        np.testing.assert_array_equal(kept.disparity[~small], net.disparity[~small])
        np.testing.assert_array_equal(kept.uncertainty[~small], net.uncertainty[~small])
