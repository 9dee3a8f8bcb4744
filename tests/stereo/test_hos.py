"""The ``hos`` backend: registry, config, the missing-checkpoint error, and the result contract
with a (micro, untrained) checkpoint made here."""

import numpy as np
import pytest
import torch

import omnivo.stereo as stereo
from omnivo.errors import ConfigError, InputError
from omnivo.geometry.spherical_stereo import disparity_px_to_depth
from omnivo.io.calib import Calib
from omnivo.nets.stereo import HOmniStereo, stereo_config
from omnivo.nets.stereo import inference
from omnivo.nets.stereo.inference import STAGE_DISPARITY, save_hos_model
from omnivo.stereo.hos import HosMatcher


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("hos") / "micro.pt"
    return save_hos_model(path, HOmniStereo(stereo_config({"preset": "micro"})))


@pytest.fixture
def nothing_bundled(monkeypatch, tmp_path):
    monkeypatch.setattr(inference, "DEFAULT_CHECKPOINT", tmp_path / "hos_tiny.pt")


def _pair(h=32, w=64):
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


class TestRegistryAndConfig:
    def test_registered_and_cheap_to_create(self):
        assert "hos" in stereo.available()
        m = stereo.load("hos", iterations=2, device="cpu")
        assert isinstance(m, HosMatcher) and m._model is None  # nothing loaded before the first pair

    @pytest.mark.parametrize("values, match", [
        ({"iterations": 0}, "hos config.iterations: must be ≥ 1"),
        ({"iters": 3}, "hos config: unknown key 'iters'"),
        ({"checkpoint": 3}, "hos config.checkpoint: expected a string, got 3"),
    ])
    def test_config_errors(self, values, match):
        with pytest.raises(ConfigError, match=match):
            stereo.load("hos", **values)

    def test_bad_device_is_named(self, checkpoint):
        top, bottom = _pair()
        with pytest.raises(ConfigError, match="hos config.device: 'gpu9' is not a torch device"):
            stereo.load("hos", checkpoint=str(checkpoint), device="gpu9")(top, bottom, Calib(baseline=0.2))


class TestCheckpointErrors:
    def test_nothing_bundled(self, nothing_bundled):
        assert "no trained hos checkpoint is bundled" in HosMatcher.weights_missing()
        top, bottom = _pair()
        with pytest.raises(ConfigError, match="no trained hos checkpoint is bundled .*train_hos_tiny.sh"):
            stereo.load("hos")(top, bottom, Calib(baseline=0.2))

    def test_weights_missing_is_none_when_bundled(self, monkeypatch, checkpoint):
        monkeypatch.setattr(inference, "DEFAULT_CHECKPOINT", checkpoint)
        assert HosMatcher.weights_missing() is None

    def test_missing_file_and_wrong_stage(self, checkpoint, tmp_path):
        top, bottom = _pair()
        with pytest.raises(InputError, match="checkpoint not found"):
            stereo.load("hos", checkpoint=str(tmp_path / "nope.pt"))(top, bottom, Calib(baseline=0.2))
        micro = HOmniStereo(stereo_config({"preset": "micro"}))
        stage2 = save_hos_model(tmp_path / "stage2.pt", micro, STAGE_DISPARITY)
        with pytest.raises(ConfigError, match="stage 'disparity', expected 'uncertainty'"):
            stereo.load("hos", checkpoint=str(stage2))(top, bottom, Calib(baseline=0.2))

    def test_input_checks_come_first(self, nothing_bundled):
        top, bottom = _pair()
        with pytest.raises(InputError):
            stereo.load("hos")(top[..., :2], bottom[..., :2], Calib(baseline=0.2))


class TestResult:
    def test_contract(self, checkpoint, room_pair):
        top, bottom, _, _, calib = room_pair
        r = stereo.load("hos", checkpoint=str(checkpoint), device="cpu")(top, bottom, calib)
        h, w = bottom.shape[:2]
        for field, dtype in (("disparity", np.float32), ("depth", np.float32), ("uncertainty", np.float32),
                             ("valid", np.bool_)):
            arr = getattr(r, field)
            assert arr.shape == (h, w) and arr.dtype == dtype, field
        assert r.valid.mean() > 0.5  # an untrained micro network: most disparities are positive
        assert (r.depth[~r.valid] == 0).all() and (r.depth[r.valid] > 0).all()
        assert (r.disparity[~r.valid] == 0).all() and np.isinf(r.uncertainty[~r.valid]).all()
        assert np.isfinite(r.uncertainty[r.valid]).all() and (r.uncertainty[r.valid] > 0).all()
        # atol: an untrained network gives some disparities close to the geometric limit, where the depth
        # (micrometres) is the difference of two nearly equal terms and float32 paths differ by ~1e-8 m
        np.testing.assert_allclose(r.depth[r.valid], disparity_px_to_depth(r.disparity, calib.baseline)[r.valid],
                                   rtol=1e-4, atol=1e-6)

    def test_matches_the_network_and_caches_the_lonlat_per_geometry(self, checkpoint):
        top, bottom = _pair(32, 64)
        fov = (-90.0, 90.0, -45.0, 45.0)
        m = stereo.load("hos", checkpoint=str(checkpoint), iterations=2, device="cpu")
        r = m(top, bottom, Calib(baseline=0.2, fov_deg=fov))
        lonlat = m.tables(stereo.check_pair(top, bottom, Calib(baseline=0.2, fov_deg=fov)))
        assert lonlat.shape == (1, 2, 32, 64)
        disp, sigma = inference.predict(m.model, top, bottom, lonlat, iterations=2)
        np.testing.assert_array_equal(r.disparity[r.valid], disp[r.valid])
        np.testing.assert_array_equal(r.uncertainty[r.valid], sigma[r.valid])
        other, _ = inference.predict(m.model, top, bottom, lonlat, iterations=1)
        assert not np.allclose(other, disp)  # the iterations setting is applied
