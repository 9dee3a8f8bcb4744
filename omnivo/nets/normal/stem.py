"""Convolutional stem: the patch embedding as a small CNN, whose stages also feed the decoder.

A ViT trained from scratch on a few thousand images learns slowly through a single 16×16 patch
projection ("Early convolutions help transformers see better", Xiao et al. 2021) and its tokens
carry no detail finer than a patch.  The stem is a stack of 3×3 stride-2 convolutions (each
followed by GELU), one stage per stride 2, 4, …, ``patch_size``; a 1×1 projection of the last
stage gives the tokens, and every stage's map is returned so that the decoder adds it to the level
of the same stride (like the spatial prior module of ViT-Adapter), which gives the latent sharp
edges.  ``channels = ()`` is the plain patch projection (the paper's DINOv2 backbone).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

RGB = 3
STAGE_STRIDE = 2


@dataclass
class StemConfig:
    """Stem sizes (defaults: ``tiny``)."""

    channels: tuple[int, ...] = (16, 32, 64, 128)
    """Width of each stride-2 stage, finest first: stage i has stride 2^(i+1), so there must be
    log2(patch_size) of them.  Empty: the plain patch projection, no detail features."""


class ConvStem(nn.Module):
    """img (B, 3, H, W), H and W multiples of 2^len(channels) → (tokens (B, N, dim), {stride: map}).

    The maps are (B, channels[i], H/2^(i+1), W/2^(i+1)); tokens are the last map projected to ``dim``,
    row-major.
    """

    def __init__(self, patch_size: int, dim: int, cfg: StemConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or StemConfig()
        if not cfg.channels or STAGE_STRIDE ** len(cfg.channels) != patch_size:
            raise ValueError(f"stem.channels {cfg.channels}: needs log2(vit.patch_size) = "
                             f"log2({patch_size}) stages")
        stages, cin = [], RGB
        for cout in cfg.channels:
            stages.append(nn.Sequential(nn.Conv2d(cin, cout, 3, STAGE_STRIDE, 1), nn.GELU(),
                                        nn.Conv2d(cout, cout, 3, 1, 1), nn.GELU()))
            cin = cout
        self.stages = nn.ModuleList(stages)
        self.proj = nn.Conv2d(cin, dim, 1)

    @property
    def strides(self) -> dict[int, int]:
        """{stride: channels} of the maps returned."""
        return {STAGE_STRIDE ** (i + 1): c for i, c in enumerate(self.cfg.channels)}

    def forward(self, img: torch.Tensor) -> tuple[torch.Tensor, dict[int, torch.Tensor]]:
        maps, x = {}, img
        for i, stage in enumerate(self.stages):
            x = stage(x)
            maps[STAGE_STRIDE ** (i + 1)] = x
        return self.proj(x).flatten(2).transpose(1, 2), maps
