"""Training and validation data of the stereo stages (2: disparity, 3: uncertainty).

Sources are ``omnivo synth`` folders (pairs folders, and sequences with depth/), found
recursively under each configured path.  Training samples come from
:class:`omnivo.synth.dataset.SynthStereoDataset` with the paper's augmentation (random resize of
the whole ERP to 512×256 … 1024×512, 256×256 crop, per-camera photometric jitter: its default
:class:`~omnivo.synth.dataset.StereoAugment`); validation samples are the whole images, unaugmented.
Each sample gets the true (lon, lat) of its pixels (``lonlat``, from the crop's field of view) and
keeps only what the stages use: ``top``, ``bottom`` (3, h, w), ``disparity`` (1, h, w) px,
``valid`` (1, h, w) bool, ``lonlat`` (2, h, w).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import torch
from torch.utils.data import Dataset, Subset

from omnivo.errors import ConfigError
from omnivo.config import from_dict
from omnivo.nets.normal.ray_embedding import lonlat_map
from omnivo.synth.dataset import StereoAugment, SynthStereoDataset

from .normal_data import find_items

SAMPLE_KEYS = ("top", "bottom", "disparity", "valid")
"""Fields of a :class:`SynthStereoDataset` sample the stages use."""


@dataclass
class StereoDataConfig:
    """The ``data`` section of a stage-2/3 run config."""

    train: list[str] = field(default_factory=list)
    """Folders (pairs or sequences with depth, searched recursively) of training pairs."""
    val: list[str] = field(default_factory=list)
    """Held-out folders evaluated during and after training (whole images)."""
    max_val_pairs: int | None = None
    """Evaluate only the first N held-out pairs (None = all)."""
    augment: StereoAugment = field(default_factory=StereoAugment)
    """Random resize (height range), crop (height, width) and photometric jitter (paper's defaults)."""


def data_config(section: Mapping[str, Any] | None, where: str = "data") -> StereoDataConfig:
    """``data`` mapping → :class:`StereoDataConfig` (ConfigError for unknown keys or bad sizes)."""
    cfg = from_dict(StereoDataConfig, section, where)
    a = cfg.augment
    if a.resize_height is not None and not 0 < a.resize_height[0] <= a.resize_height[1]:
        raise ConfigError(f"{where}.augment.resize_height: need 0 < min <= max, got {list(a.resize_height)}")
    if a.crop is not None and min(a.crop) <= 0:
        raise ConfigError(f"{where}.augment.crop: must be positive")
    if cfg.max_val_pairs is not None and cfg.max_val_pairs < 1:
        raise ConfigError(f"{where}.max_val_pairs: must be ≥ 1")
    return cfg


def find_roots(paths: Sequence[str]) -> list[str]:
    """The pairs/sequence folders under ``paths`` (recursively, each once, in order).

    Raises SequenceError for a missing path or one without any such folder.
    """
    return list(dict.fromkeys(item.root for item in find_items(paths)))


class StereoSamples(Dataset):
    """A :class:`SynthStereoDataset` whose samples carry ``lonlat`` and only :data:`SAMPLE_KEYS`."""

    def __init__(self, base: SynthStereoDataset):
        self.base = base

    def set_epoch(self, epoch: int) -> None:
        self.base.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        s = self.base[index]
        h, w = s["bottom"].shape[-2:]
        out = {k: s[k] for k in SAMPLE_KEYS}
        out["lonlat"] = lonlat_map(h, w, tuple(float(x) for x in s["fov_deg"]))
        return out


def eval_dataset(folders: Sequence[str], max_pairs: int | None = None) -> Dataset:
    """Whole, unaugmented pairs of ``folders`` (the first ``max_pairs``, None = all)."""
    dataset: Dataset = StereoSamples(SynthStereoDataset(find_roots(folders), augment=None))
    if max_pairs is not None and max_pairs < len(dataset):
        dataset = Subset(dataset, range(max_pairs))
    return dataset


def build_stereo_datasets(section: Mapping[str, Any] | None, seed: int, where: str) -> tuple[Dataset, Dataset | None]:
    """(train, val) datasets of a ``data`` section (val None without held-out folders)."""
    cfg = data_config(section, where)
    if not cfg.train:
        raise ConfigError(f"{where}.train: no training folders given")
    train = StereoSamples(SynthStereoDataset(find_roots(cfg.train), cfg.augment, seed=seed))
    return train, (eval_dataset(cfg.val, cfg.max_val_pairs) if cfg.val else None)
