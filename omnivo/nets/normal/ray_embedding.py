"""Sine-cosine ray embedding of each pixel's spherical coordinates (longitude, latitude).

The embedding is a pointwise function of the pixel's *true* (lon, lat), so a random crop or a
partial-FoV image gets exactly the crop of the full-sphere embedding (no assumption that the
input spans 360°).  Longitudes use integer frequencies, so the embedding is continuous across
the ±180° seam.  Channels, for k = 1 … num_freqs::

    sin(k·lon), cos(k·lon), sin(k·lat), cos(k·lat)   [+ the unit ray (x, y, z) if include_ray]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from omnivo.geometry.erp import lonlat_grid, lonlat_to_ray

ENCODED_COORDS = 2
"""Longitude and latitude."""
RAY_CHANNELS = 3


@dataclass
class RayEmbeddingConfig:
    """Ray embedding (the keys/values of the ray cross-attention)."""

    num_freqs: int = 8
    """Integer frequencies 1 … num_freqs for longitude and latitude (finest period 360°/num_freqs)."""
    include_ray: bool = True
    """Also append the unit ray direction (camera frame, x right, y down, z forward)."""


class RayEmbedding(nn.Module):
    """lonlat (B, 2, H, W) radians → embedding (B, C, H, W), C = :attr:`out_channels`."""

    def __init__(self, cfg: RayEmbeddingConfig | None = None):
        super().__init__()
        self.cfg = cfg or RayEmbeddingConfig()

    @property
    def out_channels(self) -> int:
        return 2 * ENCODED_COORDS * self.cfg.num_freqs + (RAY_CHANNELS if self.cfg.include_ray else 0)

    def forward(self, lonlat: torch.Tensor) -> torch.Tensor:
        b, _, h, w = lonlat.shape
        lonlat = lonlat.float()
        freqs = torch.arange(1, self.cfg.num_freqs + 1, device=lonlat.device, dtype=torch.float32)
        angles = lonlat[:, :, None] * freqs[None, None, :, None, None]  # (B, 2, K, H, W)
        parts = [torch.sin(angles), torch.cos(angles)]
        emb = torch.stack(parts, dim=2).reshape(b, -1, h, w)  # (B, 2*2*K, H, W)
        if self.cfg.include_ray:
            rays = lonlat_to_ray(lonlat[:, 0], lonlat[:, 1]).permute(0, 3, 1, 2)
            emb = torch.cat([emb, rays], dim=1)
        return emb

    def tokens(self, lonlat: torch.Tensor, patch_size: int) -> torch.Tensor:
        """Embedding of each patch's centre direction: (B, 2, H, W) → tokens (B, (H/p)·(W/p), C).

        The centre is the patch's mean latitude and circular-mean longitude (correct even for a
        patch across the ±180° seam); embedding p²× fewer points than the pixels is what makes
        this cheap.
        """
        lon, lat = lonlat.float().unbind(1)
        pool = lambda x: F.avg_pool2d(x[:, None], patch_size, patch_size)[:, 0]  # noqa: E731
        centre_lon = torch.atan2(pool(torch.sin(lon)), pool(torch.cos(lon)))
        centre = torch.stack([centre_lon, pool(lat)], dim=1)
        return self(centre).flatten(2).transpose(1, 2)


def lonlat_map(height: int, width: int, fov_deg: Sequence[float] | None = None,
               crop: tuple[int, int, int, int] | None = None) -> torch.Tensor:
    """True (lon, lat) of every pixel: (2, h, w) float32 tensor in radians.

    height, width, fov_deg: the full image (``fov_deg`` None = full sphere).
    crop: optional ``(top, left, h, w)`` window in that image's pixels; its pixels keep the
    longitudes/latitudes they have in the full image.
    """
    lon, lat = lonlat_grid(height, width, fov_deg, np.float32)
    grid = np.stack([lon, lat])
    if crop is not None:
        top, left, h, w = crop
        if top < 0 or left < 0 or top + h > height or left + w > width or h <= 0 or w <= 0:
            raise ValueError(f"crop {crop} is not inside a {height}x{width} image")
        grid = grid[:, top:top + h, left:left + w]
    return torch.from_numpy(np.ascontiguousarray(grid))
