import numpy as np
import pytest
import torch

from omnivo.errors import InputError
from omnivo.geometry.spherical_stereo import depth_to_disparity_px
from omnivo.synth.dataset import StereoAugment, SynthStereoDataset
from omnivo.synth.pairs import PairsConfig, generate_pairs
from omnivo.synth.sequence import SequenceConfig, generate_sequence

from synth_helpers import small

NO_JITTER = dict(brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0, gamma=(1.0, 1.0))


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    base = tmp_path_factory.mktemp("ds")
    generate_pairs(base / "pairs", PairsConfig(count=2, seed=4, pairs_per_scene=2, render=small(64)))
    generate_sequence(base / "seq", SequenceConfig(frames=2, seed=4, render=small(64)))
    return base / "pairs", base / "seq"


class TestDataset:
    def test_unaugmented_sample(self, roots):
        ds = SynthStereoDataset(roots, augment=None)
        assert len(ds) == 4
        s = ds[0]
        assert s["top"].shape == s["bottom"].shape == (3, 32, 64) and s["top"].dtype == torch.float32
        assert s["disparity"].shape == (1, 32, 64) and s["valid"].dtype == torch.bool
        assert 0 <= float(s["top"].min()) and float(s["top"].max()) <= 1
        torch.testing.assert_close(s["fov_deg"], torch.tensor([-180.0, 180.0, -90.0, 90.0]))

    def test_sequence_frames_give_disparity_from_depth(self, roots):
        ds = SynthStereoDataset([roots[1]], augment=None)
        s = ds[1]
        expect = depth_to_disparity_px(s["depth"][0].numpy(), 0.2)
        np.testing.assert_allclose(s["disparity"][0].numpy(), expect, rtol=1e-6)
        assert float(s["baseline"]) == pytest.approx(0.2)
        assert bool((s["visible"] == s["valid"]).all())

    def test_resize_scales_disparity_with_the_height(self, roots):
        ds = SynthStereoDataset([roots[0]], augment=StereoAugment(resize_height=(64, 64), crop=None, **NO_JITTER),
                                seed=0)
        s = ds[0]
        assert s["bottom"].shape == (3, 64, 128)
        d, z = s["disparity"][0].numpy(), s["depth"][0].numpy()
        np.testing.assert_allclose(d, depth_to_disparity_px(z, float(s["baseline"])), rtol=1e-6)
        raw = ds.raw(0)
        mid = slice(8, 24)  # away from the poles, disparity doubles with the height
        assert np.median(d[2 * 8:2 * 24][s["valid"][0].numpy()[16:48]]) == pytest.approx(
            2 * np.median(raw["disparity"][mid][raw["valid"][mid]]), rel=0.1)

    def test_crop_keeps_geometry_exact(self, roots):
        aug = StereoAugment(resize_height=(48, 64), crop=(24, 40), **NO_JITTER)
        ds = SynthStereoDataset([roots[0]], augment=aug, seed=1)
        for i in range(len(ds)):
            s = ds[i]
            assert s["bottom"].shape == (3, 24, 40)
            fov = tuple(float(x) for x in s["fov_deg"])
            z, ok = s["depth"][0].numpy(), s["valid"][0].numpy()
            expect = depth_to_disparity_px(z, float(s["baseline"]), fov)
            np.testing.assert_allclose(s["disparity"][0].numpy()[ok], expect[ok], rtol=1e-5, atol=1e-6)

    def test_photometric_jitter_is_per_camera(self, roots):
        plain = SynthStereoDataset([roots[0]], augment=None)[0]
        ds = SynthStereoDataset([roots[0]], augment=StereoAugment(resize_height=None, crop=None), seed=3)
        s = ds[0]
        ratio_top = float(s["top"].mean() / plain["top"].mean())
        ratio_bottom = float(s["bottom"].mean() / plain["bottom"].mean())
        assert abs(ratio_top - ratio_bottom) > 1e-3
        torch.testing.assert_close(s["disparity"], plain["disparity"])

    def test_seeded_augmentation_is_reproducible_per_epoch(self, roots):
        aug = StereoAugment(resize_height=(40, 64), crop=(16, 16))
        a, b = SynthStereoDataset(roots, aug, seed=5), SynthStereoDataset(roots, aug, seed=5)
        torch.testing.assert_close(a[2]["top"], b[2]["top"])
        b.set_epoch(1)
        assert not torch.equal(a[2]["top"], b[2]["top"])

    def test_errors(self, roots, tmp_path):
        with pytest.raises(InputError, match="neither a pairs folder"):
            SynthStereoDataset([tmp_path])
        generate_sequence(tmp_path / "nodepth", SequenceConfig(frames=1, seed=4, depth=False, render=small(32)))
        with pytest.raises(InputError, match="no depth"):
            SynthStereoDataset([tmp_path / "nodepth"])
        with pytest.raises(InputError, match="larger than"):
            SynthStereoDataset([roots[0]], StereoAugment(resize_height=(32, 32), crop=(40, 40)))[0]
