"""Iterative refinement: multi-level ConvGRUs (RAFT-Stereo) for disparity, and the parallel
uncertainty ConvGRU of the paper ("Iterative Stereo Matching").

One :class:`RefinementGRU` is one branch: a motion encoder (look-up features + current disparity
→ motion features), one ConvGRU per level (1/4, 1/8, 1/16, … ; coarse levels updated first, each
level fed the pooled finer and the upsampled coarser hidden state), an output head on the finest
hidden state and a convex-upsampling mask head.  The context network's features enter every GRU
gate as a bias computed once per forward (:meth:`RefinementGRU.context_gates`).

The model holds two branches of this same architecture with the same inputs (context, look-up,
disparity): the disparity branch's head predicts a disparity update Δd (quarter pixels); the
uncertainty branch's head predicts the log-uncertainty u = log σ (full-resolution disparity
pixels) at each iteration, with its own hidden state and upsampling mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .upsample import MASK_SCALE, mask_channels
from .wrap import LonAware, WrapConv2d, WrapSequential, pool2x, upsample

DISPARITY_INPUT = 1
"""The motion encoder also sees the current disparity (one channel)."""
GATES = 3
"""z, r and q of a ConvGRU."""
DISPARITY_KERNEL = 7


@dataclass
class UpdateConfig:
    """ConvGRU sizes (defaults: ``tiny``)."""

    hidden_dims: tuple[int, ...] = (32, 32)
    """Hidden width of each GRU level, finest (1/4) first; the entry count is the level count."""
    corr_channels: int = 32
    """Motion encoder: width of the look-up feature branch."""
    disparity_channels: int = 16
    """Motion encoder: width of the disparity branch."""
    motion_channels: int = 32
    """Motion encoder output (the last channel is the disparity itself)."""
    head_channels: int = 32
    """Hidden width of the output and mask heads."""


def _relu_conv(cin: int, cout: int, kernel: int) -> WrapSequential:
    return WrapSequential(WrapConv2d(cin, cout, kernel), nn.ReLU(inplace=True))


class MotionEncoder(nn.Module, LonAware):
    """(look-up (B, L, H, W), disparity (B, 1, H, W)) → motion features (B, motion_channels, H, W)."""

    def __init__(self, lookup_channels: int, cfg: UpdateConfig):
        super().__init__()
        self.corr = WrapSequential(_relu_conv(lookup_channels, cfg.corr_channels, 1),
                                   _relu_conv(cfg.corr_channels, cfg.corr_channels, 3))
        self.disp = WrapSequential(_relu_conv(DISPARITY_INPUT, cfg.disparity_channels, DISPARITY_KERNEL),
                                   _relu_conv(cfg.disparity_channels, cfg.disparity_channels, 3))
        self.out = _relu_conv(cfg.corr_channels + cfg.disparity_channels, cfg.motion_channels - DISPARITY_INPUT, 3)

    def forward(self, lookup: torch.Tensor, disparity: torch.Tensor, wrap: bool) -> torch.Tensor:
        x = torch.cat([self.corr(lookup, wrap), self.disp(disparity, wrap)], dim=1)
        return torch.cat([self.out(x, wrap), disparity], dim=1)


class ConvGRU(nn.Module):
    """h (B, Ch, H, W), context gate biases (cz, cr, cq), inputs [x …] → new h."""

    def __init__(self, hidden: int, inputs: int):
        super().__init__()
        self.convz = WrapConv2d(hidden + inputs, hidden, 3)
        self.convr = WrapConv2d(hidden + inputs, hidden, 3)
        self.convq = WrapConv2d(hidden + inputs, hidden, 3)

    def forward(self, h: torch.Tensor, gates: tuple[torch.Tensor, ...], inputs: list[torch.Tensor],
                wrap: bool) -> torch.Tensor:
        cz, cr, cq = gates
        hx = torch.cat([h, *inputs], dim=1)
        z = torch.sigmoid(self.convz(hx, wrap) + cz)
        r = torch.sigmoid(self.convr(hx, wrap) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, *inputs], dim=1), wrap) + cq)
        return (1 - z) * h + z * q


def _head(cin: int, hidden: int, cout: int, last_kernel: int) -> WrapSequential:
    return WrapSequential(_relu_conv(cin, hidden, 3), WrapConv2d(hidden, cout, last_kernel))


class RefinementGRU(nn.Module):
    """One refinement branch (module docstring); ``out_channels`` of its head (1 for both branches)."""

    def __init__(self, lookup_channels: int, cfg: UpdateConfig | None = None, out_channels: int = 1,
                 upsample_factor: int = 4):
        super().__init__()
        self.cfg = cfg = cfg or UpdateConfig()
        dims = cfg.hidden_dims
        self.context = nn.ModuleList(WrapConv2d(h, GATES * h, 3) for h in dims)
        self.encoder = MotionEncoder(lookup_channels, cfg)
        grus = []
        for level, h in enumerate(dims):
            finer = cfg.motion_channels if level == 0 else dims[level - 1]
            coarser = dims[level + 1] if level + 1 < len(dims) else 0
            grus.append(ConvGRU(h, finer + coarser))
        self.grus = nn.ModuleList(grus)
        self.head = _head(dims[0], cfg.head_channels, out_channels, 3)
        self.mask = _head(dims[0], cfg.head_channels, mask_channels(upsample_factor), 1)

    def context_gates(self, contexts: list[torch.Tensor], wrap: bool) -> list[tuple[torch.Tensor, ...]]:
        """Context features of each level (B, Ch_l, H_l, W_l) → the (cz, cr, cq) biases of its GRU."""
        return [conv(c, wrap).chunk(GATES, dim=1) for conv, c in zip(self.context, contexts)]

    def forward(self, hidden: list[torch.Tensor], gates: list[tuple[torch.Tensor, ...]], lookup: torch.Tensor,
                disparity: torch.Tensor, wrap: bool) -> tuple[list[torch.Tensor], torch.Tensor, torch.Tensor]:
        """→ (new hidden states, head output (B, out, H, W), upsampling mask (B, 9·f², H, W)) at 1/4."""
        h = list(hidden)
        top = len(h) - 1
        for level in range(top, 0, -1):
            inputs = [pool2x(h[level - 1], wrap)]
            if level < top:
                inputs.append(upsample(h[level + 1], 2, wrap))
            h[level] = self.grus[level](h[level], gates[level], inputs, wrap)
        inputs = [self.encoder(lookup, disparity, wrap)]
        if top > 0:
            inputs.append(upsample(h[1], 2, wrap))
        h[0] = self.grus[0](h[0], gates[0], inputs, wrap)
        return h, self.head(h[0], wrap), MASK_SCALE * self.mask(h[0], wrap)
