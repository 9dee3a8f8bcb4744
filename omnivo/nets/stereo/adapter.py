"""Side-tuning adapter (paper, "Side-Tuning Adapter", after FoundationStereo).

The frozen normal prior's latent (the features just before its output head) is brought to the
matching resolution (1/4) by one convolution with kernel = stride, and concatenated with the side
CNN's features: the hybrid features of both images that the cost volume correlates.

On the paper's prior the latent is at full resolution, so the convolution is the paper's 4×4 with
stride 4; a prior whose latent is already at stride s (the ``tiny`` prior: s = 2) gets kernel and
stride 4 / s, so that every latent pixel is used exactly once as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .features import FEATURE_STRIDE
from .wrap import WrapConv2d


@dataclass
class AdapterConfig:
    """Size of the adapter (defaults: ``tiny``)."""

    channels: int = 16
    """Output channels of the strided convolution on the prior's latent."""


class SideTuningAdapter(nn.Module):
    """latent (B, Cl, H/s, W/s), side features (B, Cs, H/4, W/4) → hybrid (B, Cs + channels, H/4, W/4)."""

    def __init__(self, latent_channels: int, latent_stride: int, side_channels: int,
                 cfg: AdapterConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or AdapterConfig()
        if latent_stride > FEATURE_STRIDE or FEATURE_STRIDE % latent_stride:
            raise ValueError(f"adapter: the prior's latent stride {latent_stride} must divide {FEATURE_STRIDE}")
        k = FEATURE_STRIDE // latent_stride
        self.proj = WrapConv2d(latent_channels, cfg.channels, k, k)
        self.out_channels = side_channels + cfg.channels

    def forward(self, latent: torch.Tensor, side: torch.Tensor, wrap: bool) -> torch.Tensor:
        return torch.cat([side, self.proj(latent, wrap)], dim=1)
