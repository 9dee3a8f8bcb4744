"""The network input of one pair built with numpy and OpenCV: :func:`.inputs.build_inputs` for CPU
inference, without torch's per-op overhead (the same channels in the same order, equal within float
rounding: ``tests/nets/refine/test_refine_cpu_inputs.py``).

On a 512×256 pair (2 cores) the torch builder took 10.5 ms plus 1.5 ms to stack the sgbm evidence
maps for it, against the network's 19 ms: most of it in ``grid_sample`` (the warped top image at five
disparity offsets: one bilinear ``cv2.remap`` per offset here, exact for a one-channel float image in
OpenCV 5) and in copies of full-resolution stacks (here every map goes straight to its half-resolution
channels). Training keeps the torch builder (batched, on any device).
"""

from __future__ import annotations

import cv2
import numpy as np

from omnivo.geometry.resample import index_grid

from .config import NORMAL_PRIOR_CHANNELS, RefineConfig
from .inputs import DISPARITY_NORM_PX, INVALID_SIGMA_PX, disparity_scale, require_normals
from .model import input_channels

SPACE_TO_DEPTH = 4
"""Half-resolution channels per full-resolution image channel (2 × 2 pixels)."""


def _mean_2x2(a: np.ndarray, out: np.ndarray) -> None:
    """Mean of every 2 × 2 block of (H, W) into (H/2, W/2), summed as :func:`.inputs.mean_2x2` does
    (the two rows first, then the two columns)."""
    rows = a[0::2] + a[1::2]
    np.add(rows[:, 0::2], rows[:, 1::2], out=out)
    out *= np.float32(0.25)


def _space_to_depth(a: np.ndarray, out: np.ndarray) -> None:
    """(H, W) → its four (H/2, W/2) phases into ``out`` (4, H/2, W/2): channel 2i + j holds a[i::2, j::2]
    (:func:`.inputs.space_to_depth`)."""
    for i in range(2):
        for j in range(2):
            out[2 * i + j] = a[i::2, j::2]


def build_inputs_cpu(cfg: RefineConfig, grey_bottom: np.ndarray, grey_top: np.ndarray, disparity: np.ndarray,
                     valid: np.ndarray, sigma: np.ndarray, evidence: list[np.ndarray], theta_rows: np.ndarray,
                     normals: np.ndarray | None = None) -> np.ndarray:
    """(input_channels(cfg), H/2, W/2) float32 network input of one pair (H, W even).

    grey_bottom, grey_top: (H, W) float32 in [0, 1] (``inference.grey_image``); disparity: (H, W) sgbm px
    (0 where invalid); valid: (H, W) bool; sigma: (H, W) finite sgbm σ px; evidence: the sgbm evidence
    maps, (H, W) each (at least ``cfg.evidence_channels`` of them); theta_rows: (H,) polar angle of each
    row (rad); normals: (3, H, W) float32 heading-aligned normal prior of the bottom image (models with
    ``normal_prior`` only).
    """
    h, w = disparity.shape
    hh, hw = h // 2, w // 2
    scale = disparity_scale(cfg, h)
    offsets = (0.0, *(k * scale for k in cfg.cost_offsets))
    x = np.empty((input_channels(cfg), hh, hw), np.float32)
    map_x, map_y = index_grid(h, w)
    c = 0

    def image_channel(a: np.ndarray) -> None:
        nonlocal c
        _space_to_depth(a, x[c:c + SPACE_TO_DEPTH])
        c += SPACE_TO_DEPTH

    image_channel(grey_bottom - np.float32(0.5))
    rows = map_y + disparity  # the top image at (u, v + d + k): bilinear, the border repeated
    warped = [cv2.remap(grey_top, map_x, rows + np.float32(k) if k else rows, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE) for k in offsets]
    image_channel(warped[0] - np.float32(0.5))
    for top_k in warped:
        image_channel(np.abs(grey_bottom - top_k, out=top_k))
    sig = np.where(valid, sigma, np.float32(INVALID_SIGMA_PX)).astype(np.float32)
    for a in (disparity / np.float32(scale * DISPARITY_NORM_PX), valid.astype(np.float32),
              np.log(sig / np.float32(scale))):
        _mean_2x2(a.astype(np.float32, copy=False), x[c])
        c += 1
    require_normals(cfg, normals)
    prior_maps = normals[:NORMAL_PRIOR_CHANNELS] if cfg.normal_prior else []
    for a in [*evidence[:cfg.evidence_channels], *prior_maps]:
        _mean_2x2(a, x[c])
        c += 1
    theta = ((theta_rows[0::2] + theta_rows[1::2]) * np.float32(0.5)).astype(np.float32)[:hh, None]
    x[c] = np.sin(theta)
    x[c + 1] = np.cos(theta)
    return x
