"""Correlation pyramid look-ups along the vertical (disparity) direction, as in RAFT-Stereo / IGEV.

The volume looked up is the filtered cost volume (the geometry encoding) stacked with the pairwise
correlation: (B, C, D, H, W) at 1/4 resolution, D candidates of vertical offset (the bottom pixel
(v, u) against the top pixel (v + d, u)).  Level l averages pairs of candidates l times
(D / 2^l candidates of 2^l quarter-pixels).  At the current disparity estimate d (quarter
pixels) of a pixel, level l is sampled at d's position on that level (:func:`level_position`)
+ (−r … r) candidates, by linear interpolation (zero outside), giving C·(2r + 1)·levels channels
per pixel.  Spatial positions are
not mixed, so the look-up needs no padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass
class LookupConfig:
    """Look-up window (paper: radius 4, 2 levels)."""

    radius: int = 4
    """Candidates sampled on each side of the estimate, per level."""
    levels: int = 2
    """Pyramid levels (level l pools 2^l candidates)."""


def lookup_channels(volume_channels: int, cfg: LookupConfig) -> int:
    """Channels of one look-up."""
    return volume_channels * (2 * cfg.radius + 1) * cfg.levels


def sample_candidates(volume: torch.Tensor, position: torch.Tensor) -> torch.Tensor:
    """Linear interpolation of volume (B, C, D, H, W) at fractional candidate positions (B, K, H, W)
    → (B, C, K, H, W); zero outside [0, D − 1]."""
    b, c, d, h, w = volume.shape
    k = position.shape[1]
    lo = position.floor()
    frac = (position - lo).unsqueeze(1)
    lo = lo.long()

    def take(index: torch.Tensor) -> torch.Tensor:
        inside = ((index >= 0) & (index < d)).unsqueeze(1).to(volume.dtype)
        gathered = volume.gather(2, index.clamp(0, d - 1).unsqueeze(1).expand(b, c, k, h, w))
        return gathered * inside

    return take(lo) * (1.0 - frac) + take(lo + 1) * frac


def level_position(disparity: torch.Tensor, level: int) -> torch.Tensor:
    """Candidate position at pyramid ``level`` of a level-0 position: candidate j of level l is the mean
    of level-0 candidates 2^l·j … 2^l·j + 2^l − 1, centred at 2^l·j + (2^l − 1) / 2."""
    scale = 2 ** level
    return (disparity - (scale - 1) / 2) / scale


class CorrelationPyramid:
    """Pyramid of a (B, C, D, H, W) volume; ``pyramid(disparity)`` → look-up features (B, C·(2r+1)·L, H, W)."""

    def __init__(self, volume: torch.Tensor, cfg: LookupConfig | None = None):
        self.cfg = cfg = cfg or LookupConfig()
        self.levels = [volume]
        for _ in range(cfg.levels - 1):
            v = self.levels[-1]
            b, c, d, h, w = v.shape
            pooled = F.avg_pool1d(v.permute(0, 1, 3, 4, 2).reshape(-1, 1, d), 2, 2)
            self.levels.append(pooled.view(b, c, h, w, d // 2).permute(0, 1, 4, 2, 3))

    def __call__(self, disparity: torch.Tensor) -> torch.Tensor:
        """disparity (B, 1, H, W) in quarter pixels (no gradient flows into it)."""
        r = self.cfg.radius
        offsets = torch.arange(-r, r + 1, device=disparity.device, dtype=disparity.dtype).view(1, -1, 1, 1)
        d = disparity.detach()
        feats = [sample_candidates(level, level_position(d, i) + offsets) for i, level in enumerate(self.levels)]
        return torch.cat([f.flatten(1, 2) for f in feats], dim=1)
