"""Hybrid cost volume at 1/4 resolution over the vertical disparity range.

Disparity runs along the image rows (``shared/CONVENTIONS.md``): the bottom pixel (u, v) sees the
top image at (u, v + d), so candidate d of bottom pixel (v, u) pairs it with top pixel (v + d, u),
d = 0 … D − 1 (D = max disparity / 4).  Candidates below the last row have no partner: zero.

- Group-wise correlation (GwcNet): the C feature channels are split into G groups; entry
  (g, d, v, u) is the mean over group g of f_bottom(v, u) · f_top(v + d, u).
- Concatenation: both images' features reduced by a 1×1 convolution to ``concat_channels``,
  stacked per candidate (bottom at (v, u), top at (v + d, u)).
- Hybrid volume = [group-wise | concatenation] → (B, G + 2·concat_channels, D, H/4, W/4), the input
  of the attentive cost filtering; the pairwise correlation (mean over all channels, = the mean of
  the groups) (B, 1, D, H/4, W/4) feeds the GRU look-ups.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class CostVolumeConfig:
    """Cost volume sizes (defaults: ``tiny``)."""

    groups: int = 4
    """Groups of the group-wise correlation (must divide the feature channels)."""
    concat_channels: int = 8
    """Channels of each image's reduced features in the concatenation part."""


def shift_up(x: torch.Tensor, d: int) -> torch.Tensor:
    """x (…, H, W) → y with y[…, v, :] = x[…, v + d, :] (zeros for v + d ≥ H)."""
    if d == 0:
        return x
    if d >= x.shape[-2]:
        return torch.zeros_like(x)
    return torch.cat([x[..., d:, :], x.new_zeros(*x.shape[:-2], d, x.shape[-1])], dim=-2)


def groupwise_correlation(f_bottom: torch.Tensor, f_top: torch.Tensor, groups: int, candidates: int) -> torch.Tensor:
    """(B, C, H, W) features → (B, groups, candidates, H, W) group-wise correlation along the columns."""
    b, c, h, w = f_bottom.shape
    if c % groups:
        raise ValueError(f"cost volume: {c} feature channels are not divisible into {groups} groups")
    fb = f_bottom.view(b, groups, c // groups, h, w)
    ft = f_top.view(b, groups, c // groups, h, w)
    return torch.stack([(fb * shift_up(ft, d)).mean(dim=2) for d in range(candidates)], dim=2)


def concatenation_volume(r_bottom: torch.Tensor, r_top: torch.Tensor, candidates: int) -> torch.Tensor:
    """(B, C, H, W) reduced features → (B, 2C, candidates, H, W); the top half is zero past the last row."""
    bottom = r_bottom.unsqueeze(2).expand(-1, -1, candidates, -1, -1)
    top = torch.stack([shift_up(r_top, d) for d in range(candidates)], dim=2)
    valid = torch.ones_like(r_bottom[:, :1])
    mask = torch.stack([shift_up(valid, d) for d in range(candidates)], dim=2)
    return torch.cat([bottom * mask, top], dim=1)


class HybridCostVolume(nn.Module):
    """(f_bottom, f_top) (B, C, H, W) → (hybrid (B, G + 2·Cc, D, H, W), correlation (B, 1, D, H, W))."""

    def __init__(self, feature_channels: int, candidates: int, cfg: CostVolumeConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or CostVolumeConfig()
        if feature_channels % cfg.groups:
            raise ValueError(f"cost_volume.groups {cfg.groups} must divide the {feature_channels} feature channels")
        self.candidates = candidates
        self.reduce = nn.Conv2d(feature_channels, cfg.concat_channels, 1)
        self.out_channels = cfg.groups + 2 * cfg.concat_channels

    def forward(self, f_bottom: torch.Tensor, f_top: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        gwc = groupwise_correlation(f_bottom, f_top, self.cfg.groups, self.candidates)
        cat = concatenation_volume(self.reduce(f_bottom), self.reduce(f_top), self.candidates)
        return torch.cat([gwc, cat], dim=1), gwc.mean(dim=1, keepdim=True)
