import numpy as np
import pytest
import torch

from omnivo.errors import ConfigError, InputError
from omnivo.geometry.erp import ray_grid
from omnivo.nets.checkpoint import load_weights, save_weights, weights_payload
from omnivo.nets.normal import NormalEstimator, lonlat_map, normal_config
from omnivo.nets.normal import inference
from omnivo.nets.normal.config import config_dict
from omnivo.nets.normal.inference import (estimate_normals, load_normal_estimator, normals_to_rgb,
                                          orient_towards_camera, resolve_checkpoint, save_normal_estimator)

MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


@pytest.fixture
def model():
    torch.manual_seed(0)
    return NormalEstimator(normal_config(MICRO)).eval()


class TestWeightsFiles:
    def test_round_trip_gives_identical_outputs(self, model, tmp_path):
        path = save_normal_estimator(tmp_path / "w.pt", model, {"note": "x"})
        loaded = load_normal_estimator(path)
        img, ll = torch.rand(1, 3, 32, 64), lonlat_map(32, 64)[None]
        with torch.no_grad():
            assert torch.equal(model(img, ll).normals_ha, loaded(img, ll).normals_ha)
        assert load_weights(path, "normal")["meta"] == {"note": "x"}

    def test_half_precision_file_is_smaller_and_close(self, model, tmp_path):
        full = save_normal_estimator(tmp_path / "f.pt", model)
        half = save_normal_estimator(tmp_path / "h.pt", model, half=True)
        assert half.stat().st_size < 0.6 * full.stat().st_size
        img, ll = torch.rand(1, 3, 32, 64), lonlat_map(32, 64)[None]
        with torch.no_grad():
            err = (model(img, ll).normals_ha - load_normal_estimator(half)(img, ll).normals_ha).abs().max()
        assert err < 1e-2

    def test_state_not_matching_config_is_a_config_error(self, model, tmp_path):
        other = config_dict(normal_config({**MICRO, "head": {"hidden_channels": 4}}))
        path = save_weights(tmp_path / "bad.pt", weights_payload("normal", other, model.state_dict()))
        with pytest.raises(ConfigError, match="does not match the model config.*shape: head"):
            load_normal_estimator(path)

    def test_file_from_before_the_stem_loads_as_plain_patches(self, tmp_path):
        """Configs stored before ``stem`` existed lack the key: those models had the patch projection."""
        torch.manual_seed(1)
        plain = NormalEstimator(normal_config({**MICRO, "stem": {"channels": []}})).eval()
        old_cfg = config_dict(plain.cfg)
        del old_cfg["stem"]
        path = save_weights(tmp_path / "old.pt", weights_payload("normal", old_cfg, plain.state_dict()))
        loaded = load_normal_estimator(path)
        assert loaded.stem is None and loaded.cfg.stem.channels == ()
        img, ll = torch.rand(1, 3, 32, 64), lonlat_map(32, 64)[None]
        with torch.no_grad():
            assert torch.equal(plain(img, ll).normals_ha, loaded(img, ll).normals_ha)
        assert normal_config(old_cfg).stem.channels == (16, 32, 64, 128)  # a user's section: today's default

    def test_unknown_config_key_is_a_config_error(self, model, tmp_path):
        cfg = {**config_dict(model.cfg), "wings": 2}
        path = save_weights(tmp_path / "bad.pt", weights_payload("normal", cfg, model.state_dict()))
        with pytest.raises(ConfigError, match="model_config: unknown key 'wings'"):
            load_normal_estimator(path)

    def test_other_stage_and_other_files(self, model, tmp_path):
        path = save_weights(tmp_path / "s.pt", weights_payload("disparity", config_dict(model.cfg), model.state_dict()))
        with pytest.raises(ConfigError, match="stage 'disparity', expected 'normal'"):
            load_normal_estimator(path)
        torch.save({"weights": 1}, tmp_path / "x.pt")
        with pytest.raises(ConfigError, match="not an omnivo weights file"):
            load_normal_estimator(tmp_path / "x.pt")
        (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
        with pytest.raises(InputError, match="cannot read checkpoint"):
            load_normal_estimator(tmp_path / "junk.pt")
        with pytest.raises(InputError, match="not found"):
            load_normal_estimator(tmp_path / "missing.pt")

    def test_no_bundled_checkpoint_says_so(self, monkeypatch, tmp_path):
        monkeypatch.setattr(inference, "DEFAULT_CHECKPOINT", tmp_path / "normal_tiny.pt")
        with pytest.raises(InputError, match="the bundled normal checkpoint .*normal_tiny.pt is missing"):
            resolve_checkpoint(None)


class TestInference:
    def test_estimate_normals(self, model):
        image = np.random.default_rng(0).integers(0, 256, (24, 48, 3), dtype=np.uint8)
        pred = estimate_normals(model, image)
        assert pred.normals_cam.shape == pred.normals_ha.shape == (24, 48, 3)
        assert pred.normals_cam.dtype == np.float32
        assert np.allclose(np.linalg.norm(pred.normals_cam, axis=-1), 1, atol=1e-4)
        assert (np.sum(pred.normals_cam * ray_grid(24, 48), axis=-1) <= 1e-6).all()  # facing the camera

    def test_orient_towards_camera(self):
        rays = ray_grid(2, 4).astype(np.float32)
        n = np.where(np.arange(4)[None, :, None] % 2 == 0, rays, -rays)  # half facing away
        assert np.allclose(orient_towards_camera(n), -rays)

    def test_colours(self):
        n = np.array([[[1.0, 0, 0], [0, -1.0, 0], [0, 0, 0]]], dtype=np.float32)
        assert normals_to_rgb(n).tolist() == [[[255, 128, 128], [128, 0, 128], [0, 0, 0]]]

    def test_rejects_non_rgb(self, model):
        with pytest.raises(InputError, match="uint8"):
            estimate_normals(model, np.zeros((8, 16), np.uint8))
