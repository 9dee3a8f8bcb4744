"""torch ``Dataset`` of top-bottom stereo training pairs with the paper's augmentations.

Sources: pairs folders (``omnivo.io.pairs``) and sequence folders with depth/ (a frame's depth and
the sequence's baseline give its disparity; normals come from normals/ when present, else from
the depth).  Augmentation (``StereoAugment``): a random resize of the whole ERP to a height
uniform in ``resize_height`` (aspect kept; the paper: 512×256 … 1024×512) — depth is resized
(nearest) and the disparity recomputed from it, so disparity in pixels scales with the image
height and stays exact at every row —, a random crop (paper: 256×256 for stereo) and photometric
jitter drawn independently per camera.  Every sample carries the crop's field of view, so depth ↔
disparity conversions stay exact (``omnivo.geometry.spherical_stereo`` with ``fov_deg``).

A sample is a dict: ``top``, ``bottom`` (3, h, w) float32 in [0, 1]; ``disparity`` (1, h, w)
float32 px (0 = invalid); ``depth`` (1, h, w) float32 m; ``valid``, ``visible`` (1, h, w) bool
(``visible``: also seen by the top camera; = ``valid`` for sequences); ``normals``,
``normals_ha`` (3, h, w) float32; ``baseline`` () float32; ``fov_deg`` (4,) float32; ``name`` str.
Random draws come from ``numpy.random.default_rng((seed, epoch, index))`` when ``seed`` is set
(``set_epoch`` changes the epoch), else from torch's generator (seeded per DataLoader worker).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch

from ..errors import InputError
from ..geometry.erp import FULL_FOV
from ..geometry.normals import cam_to_heading_aligned_map, normals_from_depth
from ..geometry.spherical_stereo import depth_to_disparity_px
from ..io.calib import CALIB_FILE
from ..io.pairs import PAIRS_FILE, PairSample, open_pairs
from ..io.sequence import open_sequence

NORMALS_DIR = "normals"
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)
TORCH_SEED_RANGE = 2 ** 62


@dataclass(frozen=True)
class StereoAugment:
    """Random resize, crop and per-camera photometric jitter (None / 0 disables a step)."""

    resize_height: tuple[int, int] | None = (256, 512)
    """Output height range (px) of the whole-image resize; width follows the aspect."""
    crop: tuple[int, int] | None = (256, 256)
    """Crop (height, width) in px, taken after the resize; None = whole image."""
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.02
    """Hue shift, fraction of the colour circle."""
    gamma: tuple[float, float] = (0.85, 1.18)


def photometric_jitter(img: np.ndarray, rng: np.random.Generator, aug: StereoAugment) -> np.ndarray:
    """Brightness, contrast, saturation, hue and gamma on (H, W, 3) float32 in [0, 1]."""
    x = img * np.float32(rng.uniform(1 - aug.brightness, 1 + aug.brightness))
    mean = float((x.reshape(-1, 3) @ LUMA).mean())
    x = mean + (x - mean) * np.float32(rng.uniform(1 - aug.contrast, 1 + aug.contrast))
    grey = (x @ LUMA)[..., None]
    x = grey + (x - grey) * np.float32(rng.uniform(1 - aug.saturation, 1 + aug.saturation))
    if aug.hue > 0:
        hsv = cv2.cvtColor(np.clip(x, 0, 1).astype(np.float32), cv2.COLOR_RGB2HSV)
        hsv[..., 0] = (hsv[..., 0] + 360.0 * rng.uniform(-aug.hue, aug.hue)) % 360.0
        x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    g = np.exp(rng.uniform(np.log(aug.gamma[0]), np.log(aug.gamma[1])))
    return (np.clip(x, 0.0, 1.0) ** np.float32(g)).astype(np.float32)


def _resize_sample(s: dict, height: int) -> dict:
    h, w = s["bottom"].shape[:2]
    if height == h:
        return s
    width = int(round(w * height / h))
    out = dict(s)
    interp = cv2.INTER_AREA if height < h else cv2.INTER_LINEAR
    for k in ("top", "bottom"):
        out[k] = cv2.resize(s[k], (width, height), interpolation=interp)
    for k in ("depth", "normals", "normals_ha"):
        out[k] = cv2.resize(s[k], (width, height), interpolation=cv2.INTER_NEAREST)
    for k in ("valid", "visible"):
        out[k] = cv2.resize(s[k].astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0
    # disparity (px, and a function of the row's polar angle) is recomputed from the resized depth
    out["disparity"] = depth_to_disparity_px(np.where(out["valid"], out["depth"], 0.0), s["baseline"], s["fov_deg"])
    return out


def _crop_sample(s: dict, top: int, left: int, ch: int, cw: int) -> dict:
    h, w = s["bottom"].shape[:2]
    lon0, lon1, lat0, lat1 = s["fov_deg"]
    out = {k: (v[top:top + ch, left:left + cw] if isinstance(v, np.ndarray) and v.ndim >= 2 else v)
           for k, v in s.items()}
    out["fov_deg"] = (lon0 + (lon1 - lon0) * left / w, lon0 + (lon1 - lon0) * (left + cw) / w,
                      lat0 + (lat1 - lat0) * top / h, lat0 + (lat1 - lat0) * (top + ch) / h)
    return out


class SynthStereoDataset(torch.utils.data.Dataset):
    """Stereo samples from pairs folders and sequences with depth (see module doc)."""

    def __init__(self, roots: str | Path | Sequence[str | Path], augment: StereoAugment | None = StereoAugment(),
                 seed: int | None = None):
        roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
        if not roots:
            raise InputError("SynthStereoDataset: no folders given")
        self.augment = augment
        self.seed = seed
        self.epoch = 0
        self._sources = [self._open(Path(r)) for r in roots]
        self._items = [(k, i) for k, src in enumerate(self._sources) for i in range(len(src))]

    @staticmethod
    def _open(root: Path):
        if (root / PAIRS_FILE).is_file():
            return open_pairs(root)
        if (root / CALIB_FILE).is_file():
            seq = open_sequence(root)
            if not seq.has_depth:
                raise InputError(f"{root}: sequence has no depth/ folder, so it gives no stereo ground truth")
            return seq
        raise InputError(f"{root}: neither a pairs folder ({PAIRS_FILE}) nor a sequence ({CALIB_FILE})")

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draws of ``epoch`` (only with a fixed ``seed``)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self._items)

    def _rng(self, index: int) -> np.random.Generator:
        if self.seed is not None:
            return np.random.default_rng((self.seed, self.epoch, index))
        return np.random.default_rng(int(torch.randint(TORCH_SEED_RANGE, (1,)).item()))

    def raw(self, index: int) -> dict:
        """The un-augmented sample as numpy arrays (images uint8)."""
        k, i = self._items[index]
        src = self._sources[k]
        if hasattr(src, "info"):
            p: PairSample = src.read(i)
            return dict(top=p.top, bottom=p.bottom, disparity=p.disparity, depth=p.depth, valid=p.valid,
                        visible=p.visible, normals=p.normals, normals_ha=p.normals_ha,
                        baseline=float(p.meta["baseline"]), fov_deg=tuple(src.fov_deg or FULL_FOV),
                        name=f"{src.root.name}/{src.names[i]}")
        frame = src[i]
        fov = src.calib.fov_deg
        depth = frame.depth_gt
        valid = depth > 0
        normals_file = src.root / NORMALS_DIR / f"{frame.name}.npy"
        if normals_file.is_file():
            normals = np.load(normals_file, allow_pickle=False).astype(np.float32)
        else:
            normals, _ = normals_from_depth(depth, fov)
        return dict(top=frame.top, bottom=frame.bottom, depth=depth,
                    disparity=depth_to_disparity_px(depth, src.calib.baseline, fov), valid=valid, visible=valid,
                    normals=normals, normals_ha=cam_to_heading_aligned_map(normals, fov),
                    baseline=float(src.calib.baseline), fov_deg=tuple(fov or FULL_FOV),
                    name=f"{src.root.name}/{frame.name}")

    def _augment(self, s: dict, rng: np.random.Generator) -> dict:
        aug = self.augment
        if aug.resize_height is not None:
            s = _resize_sample(s, int(rng.integers(aug.resize_height[0], aug.resize_height[1] + 1)))
        if aug.crop is not None:
            h, w = s["bottom"].shape[:2]
            ch, cw = aug.crop
            if ch > h or cw > w:
                raise InputError(f"crop {ch}x{cw} (h x w) is larger than the resized image {h}x{w}")
            s = _crop_sample(s, int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1)), ch, cw)
        s["top"] = photometric_jitter(s["top"], rng, aug)
        s["bottom"] = photometric_jitter(s["bottom"], rng, aug)
        return s

    def __getitem__(self, index: int) -> dict:
        s = self.raw(index)
        s["top"] = s["top"].astype(np.float32) / 255.0
        s["bottom"] = s["bottom"].astype(np.float32) / 255.0
        if self.augment is not None:
            s = self._augment(s, self._rng(index))

        def chw(a):
            a = np.ascontiguousarray(a)
            return torch.from_numpy(a[None] if a.ndim == 2 else np.ascontiguousarray(a.transpose(2, 0, 1)))

        out = {k: chw(s[k]) for k in ("top", "bottom", "disparity", "depth", "valid", "visible", "normals",
                                      "normals_ha")}
        out["baseline"] = torch.tensor(s["baseline"], dtype=torch.float32)
        out["fov_deg"] = torch.tensor(s["fov_deg"], dtype=torch.float32)
        out["name"] = s["name"]
        return out
