"""Vision Transformer backbone: patch embedding + pre-norm transformer blocks → multi-scale features.

Positions enter through 2D rotary embeddings (RoPE) on the patch grid, which depend only on the
*relative* offset of two patches: a crop sees the same attention pattern as the full image, and
any input size works (no fixed position table to interpolate).  Spherical position comes in
later, through the ray cross-attention.  The outputs of several blocks (``feature_blocks``) are
the multi-scale dense features, all on the patch grid (stride ``patch_size``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

ROPE_AXES = 2
"""Rows and columns each rotate half of a head's channels."""
RGB = 3


@dataclass
class ViTConfig:
    """Backbone sizes; the defaults are the ``tiny`` preset, ViT-L is dim 1024, depth 24, heads 16."""

    patch_size: int = 16
    """Side of the square patches (input sizes are padded to a multiple of it)."""
    dim: int = 192
    """Token width."""
    depth: int = 6
    """Number of transformer blocks."""
    heads: int = 3
    """Attention heads (dim / heads must be a multiple of 4 for the 2D RoPE)."""
    mlp_ratio: float = 4.0
    """Hidden width of the MLP relative to dim."""
    feature_blocks: tuple[int, ...] = (1, 3, 5)
    """0-based indices of the blocks whose outputs are the multi-scale features, shallow first;
    the last one must be the last block."""
    rope_base: float = 100.0
    """RoPE frequency base (periods from 2π up to about 2π·base patches)."""
    qkv_bias: bool = True


class RotaryEmbedding2D(nn.Module):
    """2D RoPE: the first half of each head's channels rotates with the row, the second with the column.

    Holds no tensors (the angles are computed per call), so the module also builds on ``meta``.
    """

    def __init__(self, head_dim: int, base: float):
        super().__init__()
        if head_dim % (2 * ROPE_AXES):
            raise ValueError(f"head dim {head_dim} must be a multiple of {2 * ROPE_AXES} for 2D RoPE")
        self.quarter = head_dim // (2 * ROPE_AXES)
        self.base = base

    def forward(self, grid_h: int, grid_w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """→ (cos, sin), each (grid_h·grid_w, head_dim), row-major token order."""
        q = self.quarter
        inv_freq = self.base ** (-torch.arange(q, device=device, dtype=torch.float32) / q)
        rows = torch.arange(grid_h, device=device, dtype=torch.float32)
        cols = torch.arange(grid_w, device=device, dtype=torch.float32)
        ang_r = rows[:, None, None] * inv_freq  # (gh, 1, q)
        ang_c = cols[None, :, None] * inv_freq  # (1, gw, q)
        ang_r, ang_c = torch.broadcast_tensors(ang_r, ang_c)
        ang = torch.cat([ang_r, ang_r, ang_c, ang_c], dim=-1).reshape(grid_h * grid_w, -1)
        return ang.cos(), ang.sin()


def _rotate_half_pairs(x: torch.Tensor) -> torch.Tensor:
    """Within each RoPE axis block [a | b] → [−b | a]."""
    blocks = x.unflatten(-1, (ROPE_AXES, 2, -1))
    a, b = blocks.unbind(-2)
    return torch.stack([-b, a], dim=-2).flatten(-3)


def apply_rope(x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor] | None) -> torch.Tensor:
    """x: (B, heads, N, head_dim) rotated by rope = (cos, sin) each (N, head_dim)."""
    if rope is None:
        return x
    cos, sin = rope
    return x * cos.to(x.dtype) + _rotate_half_pairs(x) * sin.to(x.dtype)


def split_heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(B, N, heads·d) → (B, heads, N, d)."""
    return x.unflatten(-1, (heads, -1)).transpose(1, 2)


def merge_heads(x: torch.Tensor) -> torch.Tensor:
    """(B, heads, N, d) → (B, N, heads·d)."""
    return x.transpose(1, 2).flatten(2)


class Mlp(nn.Sequential):
    def __init__(self, dim: int, ratio: float):
        hidden = int(dim * ratio)
        super().__init__(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))


class SelfAttention(nn.Module):
    def __init__(self, dim: int, heads: int, qkv_bias: bool = True):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, rope=None) -> torch.Tensor:
        q, k, v = (split_heads(t, self.heads) for t in self.qkv(x).chunk(3, dim=-1))
        out = F.scaled_dot_product_attention(apply_rope(q, rope), apply_rope(k, rope), v)
        return self.proj(merge_heads(out))


class Block(nn.Module):
    """Pre-norm transformer block: x + Attn(LN x), then x + MLP(LN x)."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float, qkv_bias: bool):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = SelfAttention(dim, heads, qkv_bias)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, mlp_ratio)

    def forward(self, x: torch.Tensor, rope=None) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), rope)
        return x + self.mlp(self.norm2(x))


class PatchEmbed(nn.Module):
    """(B, 3, H, W) → tokens (B, (H/p)(W/p), dim); H and W must be multiples of p."""

    def __init__(self, patch_size: int, dim: int):
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(RGB, dim, patch_size, patch_size)

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        return self.proj(img).flatten(2).transpose(1, 2)


class ViT(nn.Module):
    """img (B, 3, H, W), H and W multiples of ``patch_size`` → list of feature tokens.

    Returns one (B, N, dim) tensor per entry of ``feature_blocks`` (N = (H/p)·(W/p), row-major),
    each passed through its own LayerNorm.
    """

    def __init__(self, cfg: ViTConfig | None = None, patch_embed: bool = True):
        """``patch_embed=False``: no patch projection of its own; tokens come from outside (:meth:`encode`)."""
        super().__init__()
        self.cfg = cfg = cfg or ViTConfig()
        if cfg.dim % cfg.heads:
            raise ValueError(f"vit.dim {cfg.dim} is not a multiple of vit.heads {cfg.heads}")
        blocks = list(cfg.feature_blocks)
        if not blocks or blocks != sorted(set(blocks)) or blocks[0] < 0 or blocks[-1] != cfg.depth - 1:
            raise ValueError(f"vit.feature_blocks {cfg.feature_blocks} must be increasing block "
                             f"indices ending with the last block ({cfg.depth - 1})")
        self.patch_embed = PatchEmbed(cfg.patch_size, cfg.dim) if patch_embed else None
        self.rope = RotaryEmbedding2D(cfg.dim // cfg.heads, cfg.rope_base)
        self.blocks = nn.ModuleList(Block(cfg.dim, cfg.heads, cfg.mlp_ratio, cfg.qkv_bias)
                                    for _ in range(cfg.depth))
        self.norms = nn.ModuleList(nn.LayerNorm(cfg.dim) for _ in cfg.feature_blocks)

    def forward(self, img: torch.Tensor) -> list[torch.Tensor]:
        if self.patch_embed is None:
            raise RuntimeError("this ViT was built without a patch embedding: call encode(tokens, grid)")
        p = self.cfg.patch_size
        return self.encode(self.patch_embed(img), (img.shape[-2] // p, img.shape[-1] // p))

    def encode(self, x: torch.Tensor, grid: tuple[int, int]) -> list[torch.Tensor]:
        """Tokens (B, gh·gw, dim) on a (gh, gw) patch grid, row-major → the feature list of :meth:`forward`."""
        rope = self.rope(*grid, x.device)
        feats = []
        for i, block in enumerate(self.blocks):
            x = block(x, rope)
            if i in self.cfg.feature_blocks:
                feats.append(self.norms[len(feats)](x))
        return feats
