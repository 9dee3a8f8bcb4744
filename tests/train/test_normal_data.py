import math

import numpy as np
import pytest
import torch

from box_room import box_room, write_box_pairs
from omnivo.errors import ConfigError, SequenceError
from omnivo.io.calib import Calib
from omnivo.io.sequence import SequenceWriter
from omnivo.nets.normal import to_camera_frame
from omnivo.synth.dataset import StereoAugment
from omnivo.train.normal_data import (TINY_AUGMENT, NormalEvalDataset, NormalTrainDataset, centre_crop_window,
                                      data_config, eval_size_for, find_items)

H, W = 32, 64


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def pairs(data_dir):
    return write_box_pairs(data_dir / "pairs", 3, H, W, seed=4)


@pytest.fixture(scope="module")
def sequence(data_dir):
    root = data_dir / "seq"
    rng = np.random.default_rng(5)
    with SequenceWriter(root, Calib(0.2)) as w:
        for _ in range(2):
            image, normals, depth = box_room(H, W, rng)
            w.add(image, image, depth=depth, extras={"normals": normals})
    return root


def _axis_aligned(normals_cam: torch.Tensor) -> bool:
    """Box-room normals are ±x, ±y or ±z."""
    return bool((normals_cam.abs().amax(dim=0) > 0.999).all())


class TestFindItems:
    def test_pairs_sequences_and_parent_folders(self, pairs, sequence):
        assert [it.kind for it in find_items([pairs])] == ["pairs"] * 3
        assert [it.name for it in find_items([sequence])] == ["000000", "000001"]
        assert len(find_items([pairs.parent])) == 5  # both, found recursively
        assert len(find_items([pairs, pairs.parent])) == 5  # each folder once

    def test_errors(self, tmp_path):
        with pytest.raises(SequenceError, match="not found"):
            find_items([tmp_path / "nope"])
        with pytest.raises(SequenceError, match="holds no pairs folder"):
            find_items([tmp_path])


class TestTrainDataset:
    def test_crop_shapes_lonlat_and_targets(self, pairs):
        cfg = StereoAugment(resize_height=(32, 64), crop=(24, 48))
        ds = NormalTrainDataset(find_items([pairs]), cfg, seed=0)
        s = ds[1]
        assert s["image"].shape == (3, 24, 48) and s["lonlat"].shape == (2, 24, 48)
        assert s["normals_ha"].shape == (3, 24, 48) and s["valid"].all()
        lon = s["lonlat"][0, 0]
        step = float(lon[1] - lon[0])  # the crop keeps the resized image's true longitudes
        assert any(abs(step - 2 * math.pi / w) < 1e-5 for w in range(64, 129))
        assert _axis_aligned(to_camera_frame(s["normals_ha"][None], s["lonlat"][None])[0])
        assert 0 <= s["image"].min() and s["image"].max() <= 1

    def test_deterministic_per_key(self, pairs):
        ds = NormalTrainDataset(find_items([pairs]), StereoAugment(resize_height=(32, 64), crop=(16, 32)), 0)
        ds.set_epoch(1)
        a, b = ds[2], ds[2]
        ds.set_epoch(2)
        c = ds[2]
        assert all(torch.equal(a[k], b[k]) for k in a)
        assert not torch.equal(a["image"], c["image"])

    def test_no_resize_no_crop_is_the_whole_image(self, pairs):
        ds = NormalTrainDataset(find_items([pairs]), StereoAugment(resize_height=None, crop=None), 0)
        full = NormalEvalDataset(find_items([pairs]), (W, H))[0]
        s = ds[0]
        assert torch.equal(s["lonlat"], full["lonlat"]) and torch.equal(s["normals_ha"], full["normals_ha"])

    def test_sequence_normals_folder(self, sequence):
        ds = NormalTrainDataset(find_items([sequence]), StereoAugment(resize_height=(32, 32), crop=(32, 64)), 0)
        s = ds[0]
        assert _axis_aligned(to_camera_frame(s["normals_ha"][None], s["lonlat"][None])[0])


class TestEvalDataset:
    def test_full_and_centre_crop(self, pairs):
        items = find_items([pairs])
        full = NormalEvalDataset(items, (128, 64))[0]
        crop = NormalEvalDataset(items, (128, 64), crop_deg=(180.0, 180.0))[0]
        assert full["image"].shape == (3, 64, 128) and crop["image"].shape == (3, 64, 64)
        assert torch.allclose(crop["lonlat"], full["lonlat"][:, :, 32:96])
        assert crop["lonlat"][0].abs().max() < math.pi / 2

    def test_windows_and_sizes(self):
        assert centre_crop_window(512, 256, None, (180, 180)) == (0, 128, 256, 256)
        assert centre_crop_window(512, 256, None, (90, 45)) == (96, 192, 64, 128)
        assert eval_size_for((-90, 90, -90, 90), (512, 256)) == (256, 256)


def test_data_config():
    cfg = data_config({"augment": {"crop": [64, 128]}})
    assert cfg.augment.crop == (64, 128) and cfg.augment.resize_height == TINY_AUGMENT.resize_height
    with pytest.raises(ConfigError, match="data.augment: unknown key 'flip'"):
        data_config({"augment": {"flip": True}})
    with pytest.raises(ConfigError, match="need 0 < min <= max"):
        data_config({"augment": {"resize_height": [600, 500]}})
