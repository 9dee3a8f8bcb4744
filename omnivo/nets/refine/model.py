"""The refinement network: a half-resolution U-Net of depthwise-separable residual blocks.

Input ``x``: (B, C, H/2, W/2) half-resolution channels built by :func:`omnivo.nets.refine.inputs.build_inputs`
(H, W multiples of 8). A 1 × 1 stem mixes them; the encoder goes down to H/8, the decoder back to H/2, where the head predicts a disparity residual and log σ, bilinearly upsampled to full
resolution (the cheap upsampling that keeps the CPU cost at the half-resolution level).
Output: (B, 2, H, W): residual (px at the config's ``ref_height``) and log σ (same units).
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

from .config import NORMAL_PRIOR_CHANNELS, RefineConfig
from .inputs import apply_outputs, build_inputs

SIZE_MULTIPLE = 8
"""Input height and width are padded to a multiple of this (three stride-2 levels)."""

SEAM_PAD = 16
"""Columns wrapped across the longitude seam on each side of a 360° input (so the seam has no border)."""

BASE_CHANNELS = 16
"""Half-resolution input channels besides the evidence maps: 4 × (bottom grey, warped top grey,
their absolute difference) by space-to-depth, scaled disparity, sgbm validity, sin θ and cos θ of the row."""

ENCODER_DILATIONS = ((1, 1), (1, 2), (2, 4))
"""Dilations of the blocks at 1/2, 1/4 and 1/8 (repeated when there are more blocks)."""


def input_channels(cfg: RefineConfig) -> int:
    """Channels of the network input (+ 1: the log σ of sgbm; 4 per cost offset: space-to-depth; the
    normal prior's when it is on)."""
    return (BASE_CHANNELS + 1 + cfg.evidence_channels + 4 * len(cfg.cost_offsets)
            + (NORMAL_PRIOR_CHANNELS if cfg.normal_prior else 0))


class SeparableBlock(nn.Module):
    """x + pw(relu(dw(x))): a 3×3 depthwise conv (dilated) and a 1×1 pointwise conv, residual."""

    def __init__(self, channels: int, dilation: int = 1):
        super().__init__()
        self.dw = nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation, groups=channels)
        self.pw = nn.Conv2d(channels, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.pw(F.relu(self.dw(x))))


def _stage(channels: int, count: int, dilations: tuple[int, ...]) -> nn.Sequential:
    return nn.Sequential(*[SeparableBlock(channels, dilations[i % len(dilations)]) for i in range(count)])


class RefineNet(nn.Module):
    """Disparity residual + log σ from the sgbm result and the images (module docstring)."""

    def __init__(self, cfg: RefineConfig):
        super().__init__()
        self.cfg = cfg
        c1, c2, c3 = cfg.widths
        self.stem = nn.Sequential(nn.Conv2d(input_channels(cfg), c1, 1), nn.ReLU())
        self.enc1 = _stage(c1, cfg.blocks[0], ENCODER_DILATIONS[0])
        self.down2 = nn.Sequential(nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.ReLU())
        self.enc2 = _stage(c2, cfg.blocks[1], ENCODER_DILATIONS[1])
        self.down3 = nn.Sequential(nn.Conv2d(c2, c3, 3, stride=2, padding=1), nn.ReLU())
        self.enc3 = _stage(c3, cfg.blocks[2], ENCODER_DILATIONS[2])
        self.lat3 = nn.Conv2d(c3, c2, 1)
        self.dec2 = SeparableBlock(c2)
        self.lat2 = nn.Conv2d(c2, c1, 1)
        self.dec1 = SeparableBlock(c1)
        self.head = nn.Conv2d(c1, 2, 3, padding=1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Half-resolution input → (B, 2, *size) full-resolution output (module docstring)."""
        h, w = size
        f1 = self.enc1(self.stem(x))
        f2 = self.enc2(self.down2(f1))
        f3 = self.enc3(self.down3(f2))
        f2 = self.dec2(f2 + F.interpolate(self.lat3(f3), size=f2.shape[-2:], mode="bilinear", align_corners=False))
        f1 = self.dec1(f1 + F.interpolate(self.lat2(f2), size=f1.shape[-2:], mode="bilinear", align_corners=False))
        out = F.interpolate(self.head(f1), size=(h, w), mode="bilinear", align_corners=False)
        lo, hi = self.cfg.log_sigma_range
        return torch.cat([out[:, :1], out[:, 1:].clamp(lo, hi)], dim=1)

    def refine(self, bottom, top, disparity, valid, sigma, evidence, theta, full_sphere: bool = False,
               net: Callable[[torch.Tensor, tuple[int, int]], torch.Tensor] | None = None, normals=None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Refined disparity and log σ (px), both (B, 1, H, W), of the sgbm result (arguments as
        :func:`omnivo.nets.refine.inputs.build_inputs`). A 360° input is wrapped by SEAM_PAD columns
        on each side; the size is padded (replicated) to a multiple of SIZE_MULTIPLE. ``net``: runs the
        network instead of this module's forward (same signature; an inference-optimised copy,
        :class:`omnivo.nets.refine.inference.FrozenNet`); ``normals``: the normal prior (models with
        ``normal_prior`` only)."""
        x = build_inputs(self.cfg, bottom, top, disparity, valid, sigma, evidence, theta, normals)
        return self.refine_inputs(x, disparity, full_sphere, net)

    def refine_inputs(self, x: torch.Tensor, disparity: torch.Tensor, full_sphere: bool = False,
                      net: Callable[[torch.Tensor, tuple[int, int]], torch.Tensor] | None = None
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`refine` from its network input ``x`` (:func:`~omnivo.nets.refine.inputs.build_inputs`,
        or on a CPU :func:`~omnivo.nets.refine.cpu_inputs.build_inputs_cpu`) and the sgbm disparity."""
        h, w = disparity.shape[-2:]
        seam = SEAM_PAD // 2 if full_sphere else 0
        if seam:
            x = torch.cat([x[..., -seam:], x, x[..., :seam]], dim=-1)
        ph, pw = -x.shape[-2] % (SIZE_MULTIPLE // 2), -x.shape[-1] % (SIZE_MULTIPLE // 2)
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        out = (net or self)(x, (2 * x.shape[-2], 2 * x.shape[-1]))[..., :h, 2 * seam:2 * seam + w]
        return apply_outputs(self.cfg, out, disparity)
