"""The network's input channels and output conversion (torch, batched; no numpy, no I/O).

Shapes: images (B, 3, H, W) RGB or (B, 1, H, W) grey (:func:`grey`), float in [0, 1]; ``disparity`` (B, 1, H, W) sgbm px (0 where invalid);
``valid`` (B, 1, H, W) bool; ``sigma`` (B, 1, H, W) sgbm uncertainty px (finite; invalid pixels get
:data:`INVALID_SIGMA_PX`); ``evidence`` (B, E, H, W) the sgbm evidence maps; ``theta`` (B, 1, H, 1)
polar angle of each row (rad); ``normals`` (B, 3, H, W) the heading-aligned normal prior of the
bottom image (only with ``RefineConfig.normal_prior``). Disparities are on the bottom image: the bottom pixel (u, v) sees the
top image at (u, v + d) (``shared/CONVENTIONS.md``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from omnivo.errors import ConfigError

from .config import RefineConfig

GREY = (0.299, 0.587, 0.114)
"""RGB → grey weights (ITU-R BT.601, as OpenCV and the stereo metrics)."""

DISPARITY_NORM_PX = 16.0
"""Disparities (at the config's ref_height) are divided by this before entering the net."""

INVALID_SIGMA_PX = 64.0
"""σ given to the net where sgbm has no estimate (its +inf made finite)."""


def grey(img: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) → (B, 1, H, W) grey; a (B, 1, H, W) image is already grey."""
    if img.shape[1] == 1:
        return img
    return F.conv2d(img, img.new_tensor(GREY).view(1, 3, 1, 1))


def warp_top(top: torch.Tensor, disparity: torch.Tensor, offsets: tuple[float, ...] = (0.0,)) -> torch.Tensor:
    """The top image sampled at (u, v + d + k) for every bottom pixel (u, v) and offset k (px):
    (B, K·C, H, W), offset-major (the C channels of the first offset, then of the next), bilinear,
    border pixels repeated beyond the image. All offsets are sampled in one ``grid_sample`` call."""
    b, c, h, w = top.shape
    k = len(offsets)
    grid = torch.empty(b, k, h, w, 2, device=top.device, dtype=top.dtype)
    grid[..., 0] = (torch.arange(w, device=top.device, dtype=top.dtype) + 0.5) * (2.0 / w) - 1.0
    v = torch.arange(h, device=top.device, dtype=top.dtype).view(1, 1, h, 1)
    off = torch.tensor(offsets, device=top.device, dtype=top.dtype).view(1, k, 1, 1)
    torch.add(v + off + 0.5, disparity, out=grid[..., 1]).mul_(2.0 / h).sub_(1.0)
    out = F.grid_sample(top, grid.view(b, k * h, w, 2), mode="bilinear", padding_mode="border", align_corners=False)
    return out.view(b, c, k, h, w).transpose(1, 2).reshape(b, k * c, h, w)


def mean_2x2(x: torch.Tensor) -> torch.Tensor:
    """(*, H, W) → (*, H/2, W/2): the mean of every 2 × 2 block (``avg_pool2d(x, 2)``, 7× faster on a CPU)."""
    rows = x[..., 0:x.shape[-2] // 2 * 2:2, :] + x[..., 1::2, :]
    cols = rows[..., 0:x.shape[-1] // 2 * 2:2] + rows[..., 1::2]
    return cols * 0.25


def space_to_depth(x: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) → (B, 4C, H/2, W/2): ``pixel_unshuffle(x, 2)`` (channel 4c + 2i + j holds x[c, i::2, j::2]),
    2.7× faster on a CPU."""
    b, c, h, w = x.shape
    return x.view(b, c, h // 2, 2, w // 2, 2).permute(0, 1, 3, 5, 2, 4).reshape(b, 4 * c, h // 2, w // 2)


def disparity_scale(cfg: RefineConfig, height: int) -> float:
    """Full-resolution px per net px (H / ref_height)."""
    return height / cfg.ref_height


def require_normals(cfg: RefineConfig, normals) -> None:
    """ConfigError when ``cfg`` takes the normal prior and no ``normals`` are given (both builders)."""
    if cfg.normal_prior and normals is None:
        raise ConfigError("this refine model takes the normal prior (model.normal_prior): no normals given "
                          "(to train it: a pool made with tools/refine_pool.py --normals)")


def build_inputs(cfg: RefineConfig, bottom, top, disparity, valid, sigma, evidence, theta, normals=None) -> torch.Tensor:
    """(B, input_channels(cfg), H/2, W/2) network input at half resolution (module docstring for the
    arguments; H and W even): the full-resolution grey bottom image, the grey top image warped by
    the disparity, their absolute difference and the differences at the config's ``cost_offsets``,
    space-to-depth (2 × 2 pixels → 4 channels each);
    the other maps (the normal prior's last, before the rows' sin θ and cos θ) averaged over 2 × 2 pixels."""
    scale = disparity_scale(cfg, disparity.shape[-2])
    g_b = grey(bottom)
    warped = warp_top(grey(top), disparity, (0.0, *(k * scale for k in cfg.cost_offsets)))
    diffs = (g_b - warped).abs()  # |bottom − warped top| at d, then at each cost offset
    images = space_to_depth(torch.cat([g_b - 0.5, warped[:, :1] - 0.5, diffs], dim=1))
    sig = torch.where(valid, sigma, torch.full_like(sigma, INVALID_SIGMA_PX))
    maps = [mean_2x2(torch.cat([disparity / (scale * DISPARITY_NORM_PX), valid.to(disparity.dtype),
                                torch.log(sig / scale)], dim=1))]
    if cfg.evidence_channels:
        maps.append(mean_2x2(evidence[:, :cfg.evidence_channels]))
    require_normals(cfg, normals)
    if cfg.normal_prior:
        maps.append(mean_2x2(normals))
    maps = torch.cat(maps, dim=1)
    theta = F.avg_pool2d(theta, (2, 1))
    h, w = maps.shape[-2:]
    rows = [torch.sin(theta).expand(-1, -1, h, w), torch.cos(theta).expand(-1, -1, h, w)]
    return torch.cat([images, maps, *rows], dim=1)


def apply_outputs(cfg: RefineConfig, out: torch.Tensor, disparity: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Network output (B, 2, H, W) → (refined disparity px, log σ in px), both (B, 1, H, W)."""
    scale = disparity_scale(cfg, disparity.shape[-2])
    refined = disparity + out[:, :1] * scale
    return refined, out[:, 1:] + float(torch.log(torch.tensor(scale)))
