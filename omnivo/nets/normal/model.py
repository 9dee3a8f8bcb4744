"""The omnidirectional heading-aligned normal estimator (paper, "Omnidirectional Heading-Aligned
Normal Priors"): ViT features → ray cross-attention → FPN decoder → latent → conv head → normals.
The tokens come from a convolutional stem (:mod:`.stem`) whose stages also feed the decoder, or,
with ``stem.channels = ()``, from the plain patch projection.

``forward(img, lonlat)`` takes each pixel's true (lon, lat), so crops and partial-FoV images
work; :func:`omnivo.nets.normal.ray_embedding.lonlat_map` makes it.  The latent (the features just
before the head) is returned for the stereo network's side-tuning adapter.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from omnivo.geometry.normals import cam_to_heading_aligned, heading_aligned_to_cam

from .config import CAMERA, NormalNetConfig
from .cross_attention import RayCrossAttention
from .decoder import FPNDecoder
from .head import NormalHead
from .ray_embedding import RayEmbedding
from .stem import ConvStem
from .vit import ViT, RotaryEmbedding2D

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
LONLAT_CHANNELS = 2


@dataclass
class NormalOutput:
    """What :class:`NormalEstimator` returns."""

    normals_ha: torch.Tensor
    """(B, 3, H, W) unit heading-aligned normals (``shared/CONVENTIONS.md``)."""
    latent: torch.Tensor
    """(B, C, ceil(H/s), ceil(W/s)) features just before the head, s = ``latent_stride``."""
    latent_stride: int
    """Stride of the latent w.r.t. the input (``decoder.out_stride``)."""


def _map_frames(fn, normals: torch.Tensor, lonlat: torch.Tensor) -> torch.Tensor:
    """Apply a (*, 3)-normal, (*)-longitude geometry function to (B, 3, H, W) maps."""
    return fn(normals.permute(0, 2, 3, 1), lonlat[:, 0]).permute(0, 3, 1, 2)


def to_camera_frame(normals_ha: torch.Tensor, lonlat: torch.Tensor) -> torch.Tensor:
    """Heading-aligned normals (B, 3, H, W) at pixel (lon, lat) (B, 2, H, W) → camera frame (B, 3, H, W)."""
    return _map_frames(heading_aligned_to_cam, normals_ha, lonlat)


def to_heading_aligned(normals_cam: torch.Tensor, lonlat: torch.Tensor) -> torch.Tensor:
    """Camera-frame normals (B, 3, H, W) → heading-aligned normals (B, 3, H, W)."""
    return _map_frames(cam_to_heading_aligned, normals_cam, lonlat)


class NormalEstimator(nn.Module):
    """img (B, 3, H, W) RGB in [0, 1], lonlat (B, 2, H, W) radians → :class:`NormalOutput`.

    Any H, W: the input is padded (edge replication) to a multiple of the patch size and the
    outputs are cropped back.  The module holds parameters only (no buffers), so it can be built
    on the ``meta`` device and materialised with ``to_empty``.
    """

    def __init__(self, cfg: NormalNetConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or NormalNetConfig()
        self.stem = ConvStem(cfg.vit.patch_size, cfg.vit.dim, cfg.stem) if cfg.stem.channels else None
        self.backbone = ViT(cfg.vit, patch_embed=self.stem is None)
        self.ray_embedding = RayEmbedding(cfg.rays)
        self.cross_rope = RotaryEmbedding2D(cfg.vit.dim // cfg.cross.heads, cfg.vit.rope_base) \
            if cfg.cross.rope else None
        self.cross = nn.ModuleList(
            RayCrossAttention(cfg.vit.dim, self.ray_embedding.out_channels, cfg.cross)
            for _ in cfg.vit.feature_blocks)
        self.decoder = FPNDecoder(cfg.vit.dim, cfg.vit.patch_size, cfg.decoder,
                                  self.stem.strides if self.stem is not None else None)
        self.head = NormalHead(self.decoder.out_channels, cfg.head)

    to_camera_frame = staticmethod(to_camera_frame)

    @property
    def latent_channels(self) -> int:
        return self.decoder.out_channels

    @property
    def latent_stride(self) -> int:
        return self.cfg.decoder.out_stride

    def forward(self, img: torch.Tensor, lonlat: torch.Tensor) -> NormalOutput:
        b, c, h, w = img.shape
        if c != 3 or lonlat.shape != (b, LONLAT_CHANNELS, h, w):
            raise ValueError(f"expected img (B, 3, H, W) and lonlat (B, 2, H, W), got "
                             f"{tuple(img.shape)} and {tuple(lonlat.shape)}")
        p = self.cfg.vit.patch_size
        pad = (0, (-w) % p, 0, (-h) % p)
        mean = img.new_tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        std = img.new_tensor(IMAGENET_STD).view(1, 3, 1, 1)
        x = F.pad((img - mean) / std, pad, mode="replicate")
        lonlat_p = F.pad(lonlat, pad, mode="replicate")
        hp, wp = x.shape[-2:]
        gh, gw = hp // p, wp // p
        if self.stem is not None:
            tokens, detail = self.stem(x)
            feats = self.backbone.encode(tokens, (gh, gw))
        else:
            feats, detail = self.backbone(x), None
        rays = self.ray_embedding.tokens(lonlat_p, p).to(feats[0].dtype)
        rope = self.cross_rope(gh, gw, x.device) if self.cross_rope is not None else None
        maps = [ca(f, rays, rope).transpose(1, 2).reshape(b, -1, gh, gw) for f, ca in zip(feats, self.cross)]
        latent = self.decoder(maps, (hp, wp), detail)
        normals = self.head(latent, (hp, wp))[..., :h, :w]
        s = self.latent_stride
        latent = latent[..., : -(-h // s), : -(-w // s)]
        if self.cfg.output_frame == CAMERA:
            normals = to_heading_aligned(normals, lonlat.float())
        return NormalOutput(normals, latent, s)
