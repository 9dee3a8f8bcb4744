"""Convolutional head: latent features → unit normals at the input resolution.

conv 3×3 → GELU → conv 1×1 to 3 channels, bilinear upsampling of the 3-vector to the image size
(when the latent is coarser than the image), then normalisation to unit length.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

NORMAL_CHANNELS = 3
NORMALIZE_EPS = 1e-6
"""Floor of the vector length before normalisation."""


@dataclass
class HeadConfig:
    """Output head (defaults: ``tiny``)."""

    hidden_channels: int = 32
    """Channels of the 3×3 convolution."""


class NormalHead(nn.Module):
    """latent (B, C, h, w), out_size (H, W) → unit normals (B, 3, H, W)."""

    def __init__(self, in_channels: int, cfg: HeadConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or HeadConfig()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, cfg.hidden_channels, 3, 1, 1), nn.GELU(),
            nn.Conv2d(cfg.hidden_channels, NORMAL_CHANNELS, 1),
        )

    def forward(self, latent: torch.Tensor, out_size: tuple[int, int]) -> torch.Tensor:
        n = self.body(latent)
        if tuple(n.shape[-2:]) != tuple(out_size):
            n = F.interpolate(n, size=out_size, mode="bilinear", align_corners=False)
        return F.normalize(n.float(), dim=1, eps=NORMALIZE_EPS)
