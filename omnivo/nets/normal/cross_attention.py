"""Ray cross-attention: visual tokens (queries) attend to ray-embedding tokens (keys and values).

This is how the spherical geometry of each pixel enters the features (paper, "Omnidirectional
Heading-Aligned Normal Priors").  Queries and keys share the patch grid; with ``rope`` the 2D
rotary embedding of the backbone is applied to both, so a query can find the rays at and around
its own position.  Block: ``x + CrossAttn(LN x, LN rays)``, then ``x + MLP(LN x)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .vit import Mlp, apply_rope, merge_heads, split_heads


@dataclass
class CrossAttentionConfig:
    """One ray cross-attention block per multi-scale feature level."""

    heads: int = 3
    """Attention heads (token dim / heads must be a multiple of 4 when ``rope``)."""
    mlp_ratio: float = 2.0
    """Hidden width of the block's MLP relative to the token dim."""
    rope: bool = True
    """Apply the backbone's 2D RoPE to queries and keys (they share the patch grid)."""


class RayCrossAttention(nn.Module):
    """x (B, N, dim), rays (B, N, ray_dim) → (B, N, dim)."""

    def __init__(self, dim: int, ray_dim: int, cfg: CrossAttentionConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or CrossAttentionConfig()
        if dim % cfg.heads:
            raise ValueError(f"cross-attention: dim {dim} is not a multiple of heads {cfg.heads}")
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(ray_dim)
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(ray_dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm_mlp = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, cfg.mlp_ratio)

    def forward(self, x: torch.Tensor, rays: torch.Tensor,
                rope: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        h = self.cfg.heads
        rope = rope if self.cfg.rope else None
        q = apply_rope(split_heads(self.q(self.norm_q(x)), h), rope)
        k, v = (split_heads(t, h) for t in self.kv(self.norm_kv(rays)).chunk(2, dim=-1))
        out = F.scaled_dot_product_attention(q, apply_rope(k, rope), v)
        x = x + self.proj(merge_heads(out))
        return x + self.mlp(self.norm_mlp(x))
