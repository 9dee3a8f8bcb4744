"""Training and evaluation data of the normal estimator (stage 1).

Sources are folders written by ``omnivo synth``: pairs folders (``omnivo.io.pairs``) and sequence
folders (``omnivo.io.sequence``), found recursively under each configured path.  As in the paper,
one image of each pair is used: the bottom (reference) image, whose ground-truth normals the
folders hold (``normals/<name>.npy``, camera frame, 0 = invalid; for a sequence without normals/
they are computed from depth/).

Training samples get the paper's augmentation with the parameters of the stereo dataset
(:class:`omnivo.synth.dataset.StereoAugment`): a random resize of the whole ERP image (height
uniform in ``resize_height``, aspect kept), a random ``crop`` window and photometric jitter
(the stereo dataset's ``photometric_jitter``).  Only the bottom image and its normals are read
(the stereo dataset also loads the top image, depth and disparity, which stage 1 does not use).
The crop keeps each pixel's true (lon, lat).  A sample is a dict of tensors: ``image`` (3, h, w)
float in [0, 1], ``lonlat`` (2, h, w), ``normals_ha`` (3, h, w) and ``valid`` (h, w) bool.
The augmentation draws of sample ``i`` in epoch ``e`` come from
``numpy.random.default_rng((seed, e, i))``, so a sample does not depend on the worker that
loads it and a resumed run sees the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from omnivo.config import from_dict, merge, to_dict
from omnivo.errors import ConfigError, SequenceError
from omnivo.geometry.erp import fov_radians, lonlat_grid
from omnivo.geometry.normals import cam_to_heading_aligned, normals_from_depth
from omnivo.io.calib import CALIB_FILE
from omnivo.io.pairs import PAIRS_FILE, open_pairs
from omnivo.io.sequence import open_sequence
from omnivo.nets.runtime import UINT8_MAX
from omnivo.synth.dataset import StereoAugment, photometric_jitter

NORMALS_DIR = "normals"


TINY_AUGMENT = StereoAugment(resize_height=(128, 256), crop=(128, 256))
"""The paper's normal-network augmentation (resize to 512×256 … 1024×512, crop 512×256) at half
the size, for the ``tiny`` budget; the paper's own is ``StereoAugment((256, 512), (256, 512))``."""


@dataclass
class NormalDataConfig:
    """The ``data`` section of a stage-1 run config."""

    train: list[str] = field(default_factory=list)
    """Folders (pairs or sequences, searched recursively) of training images."""
    val: list[str] = field(default_factory=list)
    """Held-out folders (other synth seeds) evaluated during and after training."""
    eval_size: tuple[int, int] = (512, 256)
    """Validation images are resized to this (width, height) for a full-sphere image."""
    augment: StereoAugment = TINY_AUGMENT
    """Random resize (height range), crop (height, width) and photometric jitter: the same
    parameters as the stereo dataset's (:class:`omnivo.synth.dataset.StereoAugment`)."""


def data_config(section: Mapping[str, Any] | None, where: str = "data") -> NormalDataConfig:
    """``data`` mapping → :class:`NormalDataConfig` (ConfigError for unknown keys or bad sizes)."""
    defaults = {"augment": to_dict(TINY_AUGMENT)}  # a partial augment section keeps the other tiny values
    cfg = from_dict(NormalDataConfig, merge(defaults, section), where)
    a = cfg.augment
    if a.resize_height is not None and not 0 < a.resize_height[0] <= a.resize_height[1]:
        raise ConfigError(f"{where}.augment.resize_height: need 0 < min <= max, got {list(a.resize_height)}")
    if (a.crop is not None and min(a.crop) <= 0) or min(cfg.eval_size) <= 0:
        raise ConfigError(f"{where}: crop and eval_size must be positive")
    return cfg


@dataclass(frozen=True)
class ImageItem:
    """One bottom image with ground-truth normals: its folder, kind and index there."""

    root: str
    kind: str
    """``pairs`` or ``sequence``."""
    index: int
    name: str


def _find_roots(path: Path) -> list[tuple[Path, str]]:
    if (path / PAIRS_FILE).is_file():
        return [(path, "pairs")]
    if (path / CALIB_FILE).is_file():
        return [(path, "sequence")]
    out: list[tuple[Path, str]] = []
    for sub in sorted(p for p in path.iterdir() if p.is_dir()):
        out += _find_roots(sub)
    return out


def find_items(paths: Sequence[str | Path]) -> list[ImageItem]:
    """All bottom images with normals under ``paths`` (pairs/sequence folders, recursively; each
    folder once).

    Raises SequenceError for a missing path or one without any usable folder.
    """
    items: list[ImageItem] = []
    seen: set[Path] = set()
    for p in map(Path, paths):
        if not p.is_dir():
            raise SequenceError(f"{p}: data folder not found")
        roots = _find_roots(p)
        if not roots:
            raise SequenceError(f"{p}: holds no pairs folder (pairs.json) or sequence (calib.yaml)")
        for root, kind in roots:
            if root.resolve() in seen:  # listed twice, or reached again through a link
                continue
            seen.add(root.resolve())
            names = open_pairs(root).names if kind == "pairs" else open_sequence(root).names
            if kind == "sequence" and not (root / NORMALS_DIR).is_dir() and not (root / "depth").is_dir():
                raise SequenceError(f"{root}: sequence has neither normals/ nor depth/ (no ground truth)")
            items += [ImageItem(str(root), kind, i, n) for i, n in enumerate(names)]
    return items


@dataclass
class LabelledImage:
    """A bottom image (H, W, 3) uint8, camera-frame normals (H, W, 3) float32 (0 = invalid), its FoV."""

    image: np.ndarray
    normals_cam: np.ndarray
    fov_deg: tuple[float, float, float, float] | None


class ItemReader:
    """Reads :class:`ImageItem` s, keeping opened folders (one reader per DataLoader worker)."""

    def __init__(self):
        self._open: dict[str, Any] = {}

    def _folder(self, item: ImageItem):
        if item.root not in self._open:
            self._open[item.root] = open_pairs(item.root) if item.kind == "pairs" else open_sequence(item.root)
        return self._open[item.root]

    def read(self, item: ImageItem) -> LabelledImage:
        folder = self._folder(item)
        if item.kind == "pairs":
            s = folder.read(item.index, ("bottom", "normals"))
            fov = folder.fov_deg
            return LabelledImage(s.bottom, s.normals, None if fov is None else tuple(fov))
        frame = folder[item.index]
        fov = folder.calib.fov_deg
        path = Path(item.root) / NORMALS_DIR / f"{item.name}.npy"
        if path.is_file():
            normals = np.load(path, allow_pickle=False).astype(np.float32)
        else:
            normals, _ = normals_from_depth(frame.depth_gt, fov)
        return LabelledImage(frame.bottom, normals, fov)


def _resize(image: np.ndarray, normals: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    h, w = image.shape[:2]
    interp = cv2.INTER_AREA if width < w else cv2.INTER_LINEAR
    if (width, height) == (w, h):
        return image, normals
    return (cv2.resize(image, (width, height), interpolation=interp),
            cv2.resize(normals, (width, height), interpolation=cv2.INTER_NEAREST))


def make_sample(image: np.ndarray, normals_cam: np.ndarray, fov_deg, window: tuple[int, int, int, int] | None = None) -> dict[str, torch.Tensor]:
    """Tensors of one (already resized) image; ``window`` = (top, left, h, w) crop, None = whole.

    image: (H, W, 3) uint8 or float in [0, 1]; normals_cam (H, W, 3), 0 = invalid.
    """
    h, w = image.shape[:2]
    lon, lat = lonlat_grid(h, w, fov_deg, np.float32)
    if window is not None:
        t, l, ch, cw = window
        sl = (slice(t, t + ch), slice(l, l + cw))
        image, normals_cam, lon, lat = image[sl], normals_cam[sl], lon[sl], lat[sl]
    valid = np.any(normals_cam != 0, axis=-1)
    ha = cam_to_heading_aligned(normals_cam.astype(np.float32), lon).astype(np.float32)
    img = image.astype(np.float32) / UINT8_MAX if image.dtype == np.uint8 else image.astype(np.float32)
    return {
        "image": torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
        "lonlat": torch.from_numpy(np.ascontiguousarray(np.stack([lon, lat]))),
        "normals_ha": torch.from_numpy(np.ascontiguousarray(ha.transpose(2, 0, 1))),
        "valid": torch.from_numpy(np.ascontiguousarray(valid)),
    }


def eval_size_for(fov_deg, eval_size: tuple[int, int]) -> tuple[int, int]:
    """(width, height) of a validation image: ``eval_size`` scaled by the image's angular extent."""
    lon0, lon1, lat0, lat1 = fov_radians(fov_deg)
    w = max(1, round(eval_size[0] * (lon1 - lon0) / (2 * np.pi)))
    h = max(1, round(eval_size[1] * (lat1 - lat0) / np.pi))
    return w, h


def centre_crop_window(width: int, height: int, fov_deg, crop_deg: tuple[float, float]) -> tuple[int, int, int, int]:
    """(top, left, h, w) pixel window of the centred ``crop_deg`` = (lon span, lat span) region."""
    lon0, lon1, lat0, lat1 = np.degrees(fov_radians(fov_deg))
    cw = min(width, round(width * crop_deg[0] / (lon1 - lon0)))
    ch = min(height, round(height * crop_deg[1] / (lat1 - lat0)))
    return (height - ch) // 2, (width - cw) // 2, ch, cw


class NormalTrainDataset(torch.utils.data.Dataset):
    """Augmented training crops (module docstring).

    The draws of sample ``index`` come from ``numpy.random.default_rng((seed, epoch, index))``;
    ``set_epoch`` selects the epoch (the protocol of :class:`omnivo.synth.dataset.SynthStereoDataset`).
    """

    def __init__(self, items: list[ImageItem], augment: StereoAugment, seed: int):
        self.items, self.augment, self.seed = items, augment, seed
        self.epoch = 0
        self.reader = ItemReader()

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.items)

    def _window(self, h: int, w: int, rng: np.random.Generator) -> tuple[int, int, tuple[int, int, int, int]]:
        """Resized (height, width) and the crop window (top, left, ch, cw) in it."""
        a = self.augment
        rh = h if a.resize_height is None else int(rng.integers(a.resize_height[0], a.resize_height[1] + 1))
        ch, cw = (rh, round(w * rh / h)) if a.crop is None else a.crop
        scale = max(rh / h, ch / h, cw / w)  # never smaller than the crop
        rh, rw = max(ch, round(h * scale)), max(cw, round(w * scale))
        return rh, rw, (int(rng.integers(0, rh - ch + 1)), int(rng.integers(0, rw - cw + 1)), ch, cw)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng((self.seed, self.epoch, index))
        li = self.reader.read(self.items[index])
        rh, rw, window = self._window(*li.image.shape[:2], rng)
        image, normals = _resize(li.image, li.normals_cam, rw, rh)
        img = photometric_jitter(image.astype(np.float32) / UINT8_MAX, rng, self.augment)
        return make_sample(img, normals, li.fov_deg, window)


class NormalEvalDataset(torch.utils.data.Dataset):
    """Whole images resized to ``eval_size`` (scaled by their FoV), optionally centre-cropped.

    crop_deg: (lon span, lat span) in degrees of a centred crop (the paper's 180° × 180°), or None.
    """

    def __init__(self, items: list[ImageItem], eval_size: tuple[int, int], crop_deg: tuple[float, float] | None = None):
        self.items, self.eval_size, self.crop_deg = items, eval_size, crop_deg
        self.reader = ItemReader()

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        li = self.reader.read(self.items[index])
        w, h = eval_size_for(li.fov_deg, self.eval_size)
        image, normals = _resize(li.image, li.normals_cam, w, h)
        window = None if self.crop_deg is None else centre_crop_window(w, h, li.fov_deg, self.crop_deg)
        return make_sample(image, normals, li.fov_deg, window)

