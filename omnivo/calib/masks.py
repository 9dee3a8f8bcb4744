"""Rig-body masks from a sequence's own images: what stays the same while the rig moves.

The rig's own body (the other camera, the mount) is fixed in each camera's image, while the scene
moves through it.  Over frames spread along the walk, a pixel whose grey level hardly changes
(temporal standard deviation below ``max_std_grey``, after each frame's brightness is brought to
a common mean, so auto exposure does not count as change) and that has texture to prove it (a plain
ceiling or sky also stays the same) is evidence of the body.  The evidence is joined into regions
(closing), specks are removed (opening, small regions), and the mask grows by ``margin_px`` as a user
would draw it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from omnivo.io.sequence import Sequence

from .sequence import frame_indices

CAMERAS = ("top", "bottom")
GREY_MEAN = 128.0
"""Each frame's grey image is scaled to this mean before the frames are compared."""


@dataclass(frozen=True)
class MaskConfig:
    """Settings of ``propose_masks``."""

    frames: int = 30
    """Frames used, spread over the sequence; the rig must move (and turn) between them."""
    max_std_grey: float = 4.0
    """Largest temporal standard deviation (grey levels) of a body pixel."""
    smooth_sigma_px: float = 1.0
    """Gaussian smoothing of each frame before comparing (sensor noise)."""
    min_gradient: float = 20.0
    """Smallest Sobel gradient magnitude of the mean image for a pixel to count as evidence."""
    fill_deg: float = 22.0
    """Side (degrees of latitude) of the closing that joins the textured evidence into regions (a
    plain body between edges)."""
    open_deg: float = 2.0
    """Side (degrees of latitude) of the opening that removes specks of static-looking scene."""
    min_area_share: float = 0.002
    """Connected regions smaller than this share of the image are dropped."""
    margin_px: int = 2
    """The mask is grown by this much."""


def _static(images: list[np.ndarray], cfg: MaskConfig) -> np.ndarray:
    """(H, W) bool: textured pixels whose normalised grey level stays within ``max_std_grey`` over the
    frames (a plain ceiling or sky also stays the same, but has no texture to prove it)."""
    stack = []
    for img in images:
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        grey *= GREY_MEAN / max(float(grey.mean()), 1.0)
        stack.append(cv2.GaussianBlur(grey, (0, 0), cfg.smooth_sigma_px))
    stack = np.stack(stack)
    mean = stack.mean(axis=0)
    texture = cv2.magnitude(cv2.Sobel(mean, cv2.CV_32F, 1, 0), cv2.Sobel(mean, cv2.CV_32F, 0, 1))
    return (np.std(stack, axis=0) < cfg.max_std_grey) & (texture > cfg.min_gradient)


def _square(deg: float, height: int) -> np.ndarray:
    """An odd square structuring element of ``deg`` degrees of latitude at ERP height ``height``."""
    side = max(1, int(round(deg * height / 180.0)) | 1)
    return np.ones((side, side), np.uint8)


def _clean(static: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """Evidence joined (closing), specks removed (opening, small regions), grown by the margin → (H, W) bool body."""
    height = static.shape[0]
    body = cv2.morphologyEx(static.astype(np.uint8), cv2.MORPH_CLOSE, _square(cfg.fill_deg, height))
    body = cv2.morphologyEx(body, cv2.MORPH_OPEN, _square(cfg.open_deg, height))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(body, connectivity=8)
    keep = np.zeros(count, dtype=bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= cfg.min_area_share * static.size
    body = keep[labels].astype(np.uint8)
    if cfg.margin_px > 0:
        body = cv2.dilate(body, np.ones((2 * cfg.margin_px + 1, 2 * cfg.margin_px + 1), np.uint8))
    return body.astype(bool)


def propose_masks(seq: Sequence, cfg: MaskConfig = MaskConfig()) -> dict[str, np.ndarray]:
    """{camera: (H, W) bool valid pixels} (False = the rig's body) from ``cfg.frames`` frames of ``seq``."""
    indices = frame_indices(len(seq), cfg.frames)
    frames = [seq[i] for i in indices]
    return {camera: ~_clean(_static([getattr(f, camera) for f in frames], cfg), cfg) for camera in CAMERAS}
