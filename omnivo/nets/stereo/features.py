"""The side CNN (image features for matching, 1/4 resolution) and the context network.

Both are plain residual CNNs on the image in [0, 1] (mapped to [−1, 1]) with circular padding in
longitude on full-sphere inputs (:mod:`.wrap`):

- :class:`SideCNN`: stride-2 stem, residual stages at 1/2 and 1/4 → features (B, C, H/4, W/4).
  The side-tuning adapter (:mod:`.adapter`) concatenates the normal prior's features with these.
- :class:`ContextNet` (bottom image only): the same kind of trunk, then one level per ConvGRU
  level (1/4, 1/8, 1/16, …); each level gives the GRUs' initial hidden state (tanh) and their
  context input (ReLU), both with the level's hidden width.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .wrap import ResidualBlock, WrapConv2d, WrapSequential, conv_norm_act

RGB = 3
FEATURE_STRIDE = 4
"""Stride of the matching features and of the finest GRU level."""


@dataclass
class FeatureConfig:
    """Side CNN and context network sizes (defaults: ``tiny``)."""

    side_channels: tuple[int, int] = (16, 32)
    """Widths of the side CNN at 1/2 and 1/4 resolution."""
    context_channels: tuple[int, int] = (16, 32)
    """Widths of the context network's trunk at 1/2 and 1/4 resolution."""
    blocks: int = 1
    """Residual blocks per resolution stage."""


def _trunk(channels: tuple[int, int], blocks: int) -> WrapSequential:
    """(B, 3, H, W) → (B, channels[1], H/4, W/4)."""
    c2, c4 = channels
    layers = [conv_norm_act(RGB, c2, 3, 2)]
    layers += [ResidualBlock(c2, c2) for _ in range(blocks)]
    layers += [ResidualBlock(c2, c4, stride=2)]
    layers += [ResidualBlock(c4, c4) for _ in range(blocks - 1)]
    return WrapSequential(*layers)


class SideCNN(nn.Module):
    """img (B, 3, H, W) in [0, 1] → features (B, :attr:`out_channels`, H/4, W/4); H, W multiples of 4."""

    def __init__(self, cfg: FeatureConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or FeatureConfig()
        self.trunk = _trunk(cfg.side_channels, cfg.blocks)
        self.out_channels = cfg.side_channels[1]

    def forward(self, img: torch.Tensor, wrap: bool) -> torch.Tensor:
        return self.trunk(img * 2.0 - 1.0, wrap)


class ContextNet(nn.Module):
    """img (B, 3, H, W) → one (hidden_init, context) pair per GRU level, level l at stride 4·2^l.

    hidden_dims: width of each GRU level, finest first.  H, W multiples of 4·2^(levels−1).
    """

    def __init__(self, hidden_dims: tuple[int, ...], cfg: FeatureConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or FeatureConfig()
        self.trunk = _trunk(cfg.context_channels, cfg.blocks)
        c = cfg.context_channels[1]
        self.down = nn.ModuleList(ResidualBlock(c, c, stride=2) for _ in hidden_dims[1:])
        self.heads = nn.ModuleList(WrapConv2d(c, 2 * h, 3) for h in hidden_dims)
        self.hidden_dims = tuple(hidden_dims)

    def forward(self, img: torch.Tensor, wrap: bool) -> list[tuple[torch.Tensor, torch.Tensor]]:
        x = self.trunk(img * 2.0 - 1.0, wrap)
        out = []
        for level, head in enumerate(self.heads):
            if level > 0:
                x = self.down[level - 1](x, wrap)
            h, c = head(x, wrap).chunk(2, dim=1)
            out.append((torch.tanh(h), torch.relu(c)))
        return out
