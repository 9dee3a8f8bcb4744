"""Lightweight attentive hybrid cost filtering (after FoundationStereo's AHCF), on the 1/4 volume.

hybrid volume (B, Cin, D, H, W) → 1×1×1 projection → 3×3×3 conv (full resolution, skip)
→ strided 3×3×3 conv (D, H, W halved) → 3×3×3 conv → attention along disparity (every pixel's
D/2 candidates are the tokens, with a sinusoidal encoding of the candidate index) → 1×1×1 →
trilinear ×2 → + skip → 3×3×3 conv = the filtered feature volume (the GRUs' geometry encoding)
→ 3×3×3 conv to one channel = the cost logits (B, D, H, W), whose soft-argmin is the initial
disparity.  All convolutions pad the longitude circularly on full-sphere inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .wrap import LonAware, WrapConv3d, WrapSequential, group_norm, upsample

POSITION_BASE = 100.0
"""Longest period (in candidates) of the sinusoidal encoding of the disparity index, / 2π."""


@dataclass
class CostFilterConfig:
    """Cost filtering sizes (defaults: ``tiny``)."""

    channels: int = 8
    """Channels of the full-resolution volume (twice as many at the half-resolution bottleneck)."""
    heads: int = 2
    """Attention heads along disparity (must divide 2·channels)."""
    attention_layers: int = 1
    """Transformer blocks along disparity at the bottleneck."""
    mlp_ratio: float = 2.0


def conv3d_norm_act(cin: int, cout: int, kernel: int = 3, stride: int = 1) -> WrapSequential:
    return WrapSequential(WrapConv3d(cin, cout, kernel, stride, bias=False), group_norm(cout), nn.ReLU(inplace=True))


def disparity_encoding(candidates: int, channels: int, device, dtype) -> torch.Tensor:
    """Sinusoidal encoding (candidates, channels) of the candidate index (computed, not stored)."""
    half = channels // 2
    freq = POSITION_BASE ** (-torch.arange(half, device=device, dtype=torch.float32) / max(half, 1))
    ang = torch.arange(candidates, device=device, dtype=torch.float32)[:, None] * freq
    enc = torch.cat([ang.sin(), ang.cos()], dim=1)
    return F.pad(enc, (0, channels - 2 * half)).to(dtype)


class DisparityBlock(nn.Module):
    """Pre-norm transformer block over tokens (N, D, C): x + Attn(LN x), x + MLP(LN x)."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float):
        super().__init__()
        if dim % heads:
            raise ValueError(f"cost_filter.heads {heads} must divide the bottleneck width {dim}")
        self.heads = heads
        self.norm1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, d, c = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(n, d, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        x = x + self.proj(F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(n, d, c))
        return x + self.mlp(self.norm2(x))


class DisparityAttention(nn.Module):
    """(B, C, D, H, W) → same shape: every pixel's candidates attend to each other."""

    def __init__(self, dim: int, cfg: CostFilterConfig):
        super().__init__()
        self.blocks = nn.ModuleList(DisparityBlock(dim, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.attention_layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, d, h, w = x.shape
        tokens = x.permute(0, 3, 4, 2, 1).reshape(b * h * w, d, c)
        tokens = tokens + disparity_encoding(d, c, x.device, x.dtype)
        for block in self.blocks:
            tokens = block(tokens)
        return tokens.view(b, h, w, d, c).permute(0, 4, 3, 1, 2)


class AttentiveCostFilter(nn.Module, LonAware):
    """hybrid volume (B, Cin, D, H, W) → (cost logits (B, D, H, W), filtered volume (B, C, D, H, W)).

    D, H and W must be even (one halving at the bottleneck).
    """

    def __init__(self, in_channels: int, cfg: CostFilterConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or CostFilterConfig()
        c = cfg.channels
        self.stem = WrapSequential(conv3d_norm_act(in_channels, c, 1), conv3d_norm_act(c, c))
        self.down = WrapSequential(conv3d_norm_act(c, 2 * c, 3, 2), conv3d_norm_act(2 * c, 2 * c))
        self.attention = DisparityAttention(2 * c, cfg)
        self.up = conv3d_norm_act(2 * c, c, 1)
        self.merge = conv3d_norm_act(c, c)
        self.head = WrapConv3d(c, 1, 3)
        self.out_channels = c

    def forward(self, volume: torch.Tensor, wrap: bool) -> tuple[torch.Tensor, torch.Tensor]:
        skip = self.stem(volume, wrap)
        x = self.attention(self.down(skip, wrap))
        x = self.merge(upsample(self.up(x, wrap), 2, wrap) + skip, wrap)
        return self.head(x, wrap)[:, 0], x


def soft_argmin(cost: torch.Tensor) -> torch.Tensor:
    """Cost logits (B, D, H, W) (higher = more likely) → expected candidate index (B, 1, H, W), float32
    (also under mixed precision: the refinement accumulates onto it)."""
    prob = torch.softmax(cost.float(), dim=1)
    index = torch.arange(cost.shape[1], device=cost.device, dtype=prob.dtype).view(1, -1, 1, 1)
    return (prob * index).sum(dim=1, keepdim=True)

