"""FPN-style decoder: ray-conditioned token maps → one dense feature map (the latent).

1. Reassemble (DPT): level i of the token features (all on the patch grid) is projected to
   ``level_channels[i]`` and resampled by ``scales[i]`` (> 1: transposed convolution,
   < 1: strided convolution), so shallow levels become fine maps and deep levels coarse ones.
2. Top-down fusion (FPN): from the coarsest level, upsample ×2 (bilinear), add the next finer
   level's lateral projection, refine with a residual conv unit.
3. Upsampling stages (bilinear ×2, conv, GELU) with halving channels until the map is at
   ``out_stride`` of the input.  The result is the latent exposed to the stereo network.

Detail maps (the convolutional stem's stages, :mod:`.stem`) are added, through a 1×1 projection,
to the level or upsampling stage of the same stride: to each level before the top-down fusion,
to each upsampling stage after its convolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import torch
import torch.nn.functional as F
from torch import nn

UPSAMPLE_FACTOR = 2
MIN_UPSAMPLE_CHANNELS = 16
"""The upsampling stages halve the channels down to this floor."""


@dataclass
class DecoderConfig:
    """Decoder sizes (defaults: ``tiny``)."""

    level_channels: tuple[int, ...] = (48, 96, 192)
    """Channels of each reassembled level, shallow (fine) first; one per ``vit.feature_blocks``."""
    scales: tuple[float, ...] = (4.0, 2.0, 1.0)
    """Resampling factor of each level relative to the patch grid (powers of two, decreasing)."""
    fusion_channels: int = 64
    """Channels of the top-down pathway."""
    out_stride: int = 2
    """Stride (w.r.t. the input) of the latent; 1 = full resolution (the paper's design)."""


def _conv3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride, 1)


class ResidualConvUnit(nn.Module):
    def __init__(self, ch: int):
        super().__init__()
        self.body = nn.Sequential(nn.GELU(), _conv3(ch, ch), nn.GELU(), _conv3(ch, ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


def _resample(cin: int, cout: int, scale: float) -> nn.Module:
    """1×1 projection then ×scale resampling (scale a power of two)."""
    steps = round(math.log2(scale))
    if 2.0 ** steps != scale:
        raise ValueError(f"decoder.scales: {scale} is not a power of two")
    proj = nn.Conv2d(cin, cout, 1)
    if steps > 0:
        f = 2 ** steps
        return nn.Sequential(proj, nn.ConvTranspose2d(cout, cout, f, f))
    if steps < 0:
        f = 2 ** -steps
        return nn.Sequential(proj, nn.Conv2d(cout, cout, f + 1, f, f // 2))
    return proj


class FPNDecoder(nn.Module):
    """feature maps (list of (B, dim, gh, gw)) → latent (B, out_channels, H/out_stride, W/out_stride)."""

    def __init__(self, dim: int, patch_size: int, cfg: DecoderConfig | None = None,
                 detail_channels: Mapping[int, int] | None = None):
        """detail_channels: {stride: channels} of the detail maps :meth:`forward` will be given."""
        super().__init__()
        self.cfg = cfg = cfg or DecoderConfig()
        if len(cfg.level_channels) != len(cfg.scales):
            raise ValueError("decoder.level_channels and decoder.scales need the same length")
        if list(cfg.scales) != sorted(cfg.scales, reverse=True):
            raise ValueError(f"decoder.scales {cfg.scales} must decrease (shallow = finest first)")
        finest_stride = patch_size / cfg.scales[0]
        ups = math.log2(finest_stride / cfg.out_stride)
        if ups < 0 or ups != int(ups):
            raise ValueError(f"decoder.out_stride {cfg.out_stride} must be the finest level's stride "
                             f"({finest_stride:g}) divided by a power of two")
        self.reassemble = nn.ModuleList(_resample(dim, c, s) for c, s in zip(cfg.level_channels, cfg.scales))
        self.lateral = nn.ModuleList(_conv3(c, cfg.fusion_channels) for c in cfg.level_channels)
        self.refine = nn.ModuleList(ResidualConvUnit(cfg.fusion_channels) for _ in cfg.level_channels)
        stages, ch = [], cfg.fusion_channels
        for _ in range(int(ups)):
            nxt = max(ch // 2, MIN_UPSAMPLE_CHANNELS)
            stages.append(nn.Sequential(_conv3(ch, nxt), nn.GELU()))
            ch = nxt
        self.upsample = nn.ModuleList(stages)
        self.out_channels = ch
        level_strides = [round(patch_size / sc) for sc in cfg.scales]
        stage_ch = {}
        for i, stage in enumerate(stages):
            stage_ch[round(finest_stride) // UPSAMPLE_FACTOR ** (i + 1)] = stage[0].out_channels
        targets = {**{s_: cfg.fusion_channels for s_ in level_strides}, **stage_ch}
        self.detail = nn.ModuleDict({str(s_): nn.Conv2d(c, targets[s_], 1)
                                     for s_, c in (detail_channels or {}).items() if s_ in targets})
        self._level_strides = level_strides

    def _add_detail(self, y: torch.Tensor, stride: int, detail: Mapping[int, torch.Tensor]) -> torch.Tensor:
        key = str(stride)
        if key not in self.detail or stride not in detail:
            return y
        return y + self.detail[key](detail[stride])

    def forward(self, feats: list[torch.Tensor], out_size: tuple[int, int],
                detail: Mapping[int, torch.Tensor] | None = None) -> torch.Tensor:
        """out_size: (H, W) of the (padded) input image; detail: {stride: (B, C, H/stride, W/stride)}."""
        detail = detail or {}
        levels = [self._add_detail(lat(r(f)), s_, detail)
                  for f, r, lat, s_ in zip(feats, self.reassemble, self.lateral, self._level_strides)]
        y = self.refine[-1](levels[-1])
        for level, refine in zip(levels[-2::-1], list(self.refine)[-2::-1]):
            y = F.interpolate(y, size=level.shape[-2:], mode="bilinear", align_corners=False)
            y = refine(y + level)
        stride = out_size[0] // y.shape[-2]
        for stage in self.upsample:
            stride //= UPSAMPLE_FACTOR
            size = (out_size[0] // stride, out_size[1] // stride)
            y = stage(F.interpolate(y, size=size, mode="bilinear", align_corners=False))
            y = self._add_detail(y, stride, detail)
        return y
