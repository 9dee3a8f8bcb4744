"""Convex upsampling (RAFT) of 1/4-resolution maps to full resolution, for disparity and log-uncertainty.

Each full-resolution pixel is a convex combination of the 3×3 coarse neighbours of its coarse
pixel, with weights = softmax of a predicted mask (B, 9·f², h, w) (f = factor).  Coarse neighbours
beyond the top/bottom rows (and the side columns of a partial field of view) repeat the edge;
on a full sphere the columns wrap.  Values are combined as they are: the caller scales disparity
(quarter → full pixels, ×f); a log-uncertainty already in full-resolution pixels needs no scaling.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .wrap import pad_lon_edge

NEIGHBOURS = 9
MASK_SCALE = 0.25
"""The mask heads' output is scaled by this (RAFT: keeps the initial weights near uniform)."""


def mask_channels(factor: int) -> int:
    """Channels of a convex-upsampling mask for ``factor``."""
    return NEIGHBOURS * factor * factor


def convex_upsample(x: torch.Tensor, mask: torch.Tensor, factor: int, wrap: bool) -> torch.Tensor:
    """x (B, C, h, w), mask (B, 9·f², h, w) → (B, C, h·f, w·f)."""
    b, c, h, w = x.shape
    weights = mask.view(b, 1, NEIGHBOURS, factor, factor, h, w).softmax(dim=2)
    padded = F.pad(pad_lon_edge(x, 1, wrap), (0, 0, 1, 1), mode="replicate")
    patches = F.unfold(padded, 3).view(b, c, NEIGHBOURS, 1, 1, h, w)
    up = (weights * patches).sum(dim=2)  # (B, C, f, f, h, w)
    return up.permute(0, 1, 4, 2, 5, 3).reshape(b, c, h * factor, w * factor)
