"""Stereo at a reduced resolution, brought back to the images' own by edge-aware upsampling.

A 360° rig records 2–6K ERP frames; the matching cost grows with the pixels times the disparities
(both scale with the width), so ``omnivo run`` may match a pair downscaled by a power of two
(:func:`downscale_factor` of the configured width) and upsample the result:

1. both images are averaged down by the factor f (``cv2.INTER_AREA``: ERP row v' covers the rows
   f·v' … f·v' + f − 1, so its polar angle is theirs on average and disparities scale by f);
2. the backend matches the small pair on the small rig (its own lookup tables, cached as usual);
3. the disparity (× f) is interpolated to full resolution from the valid pixels only (normalised
   bilinear weights, so invalid pixels do not pull their neighbours to zero), then **edge-aware**:
   a guided filter (:func:`.matching.guided_filter`) guided by the full-resolution bottom image puts
   the disparity steps on the image edges that the small pair could only place to ± f / 2 px
   (normalised by the filtered validity mask, so invalid pixels stay out of it too);
4. validity and the uncertainty (× f, in full-resolution px) are taken from the nearest small pixel;
5. for an SGBM-based backend, its sub-pixel refinement (Gauss-Newton on the windowed zero-mean SSD)
   runs on the full-resolution pair (1024×512 render, stereo at 512: RTE 0.39 mm with it, 0.51 mm
   without, 0.33 mm at full resolution), and the depth is computed for the full-resolution rows
   (:meth:`.base.StereoResult.from_disparity`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..geometry.resample import index_grid
from ..geometry.rig import RigGeometry
from .base import StereoResult
from .matching import StereoMatchingConfig, grey_pair, guided_filter, refine_subpixel

UPSAMPLE_GUIDED_EPS = 1e-3
"""Regulariser of the upsampling's guided filter (guide in [0, 1]; as ``guided_eps`` of the backends)."""

FULL_BLOCK = 1.0 - 1e-6
"""A downscaled mask pixel is valid when the area average of its block's validity reaches this
(all valid, up to float rounding of the area weights)."""

MIN_INTERPOLATION_WEIGHT = 0.5
"""A full-resolution pixel is interpolated from its small neighbours (and guided-filtered) when at
least this share of their weight lies on valid pixels; else it is invalid."""


def downscale_factor(width: int, max_width: int) -> int:
    """The smallest power of two f with ``width / f ≤ max_width`` (1 when ``max_width`` is 0 or ≥ width)."""
    if max_width <= 0 or width <= max_width:
        return 1
    return 2 ** math.ceil(math.log2(width / max_width))


def downscaled_size(height: int, width: int, factor: int) -> tuple[int, int]:
    """(height, width) of an image downscaled by ``factor`` (rounded to the nearest pixel, ≥ 1)."""
    return max(1, round(height / factor)), max(1, round(width / factor))


def downscale(img: np.ndarray, factor: int) -> np.ndarray:
    """Image (H, W[, C]) averaged down by ``factor`` (``cv2.INTER_AREA``); the same array when 1."""
    if factor == 1:
        return img
    h, w = downscaled_size(*img.shape[:2], factor)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)


def _interpolate_valid(values: np.ndarray, valid: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear upsampling of ``values`` (h, w) from its ``valid`` pixels only → (values, enough weight)
    at ``size`` = (W, H)."""
    mask = valid.astype(np.float32)
    weight = cv2.resize(mask, size, interpolation=cv2.INTER_LINEAR)
    total = cv2.resize(values * mask, size, interpolation=cv2.INTER_LINEAR)
    enough = weight >= MIN_INTERPOLATION_WEIGHT
    return np.where(enough, total / np.maximum(weight, np.float32(MIN_INTERPOLATION_WEIGHT)), np.float32(0.0)), enough


def upsample_result(small: StereoResult, bottom: np.ndarray, rig: RigGeometry, factor: int,
                    guided_radius: int | None = None) -> StereoResult:
    """A :class:`StereoResult` of the pair downscaled by ``factor`` → the full-resolution one of ``rig``
    (see the module docstring).  bottom: (H, W, 3) uint8 full-resolution bottom image (the guide);
    guided_radius: of the guided filter (full-resolution px; None = the factor)."""
    if factor == 1:
        return small
    size = (rig.width, rig.height)
    disparity, enough = _interpolate_valid(small.disparity * np.float32(factor), small.valid, size)
    nearest_valid = cv2.resize(small.valid.view(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    valid = enough & nearest_valid
    radius = factor if guided_radius is None else guided_radius
    if radius > 0:  # normalised: the filter of the valid pixels' disparity over that of their mask
        guide = cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY).astype(np.float32) * np.float32(1.0 / 255.0)
        mask = valid.astype(np.float32)
        weight = guided_filter(guide, mask, radius, UPSAMPLE_GUIDED_EPS)
        valid &= weight >= MIN_INTERPOLATION_WEIGHT
        total = guided_filter(guide, disparity * mask, radius, UPSAMPLE_GUIDED_EPS)
        disparity = np.where(valid, total / np.maximum(weight, np.float32(MIN_INTERPOLATION_WEIGHT)), np.float32(0.0))
    sigma_small = np.where(small.valid, small.uncertainty * np.float32(factor), np.float32(0.0))
    sigma = cv2.resize(sigma_small, size, interpolation=cv2.INTER_NEAREST)
    return StereoResult.from_disparity(disparity, sigma, valid & (disparity > 0), rig.baseline, rig.fov_deg)


def refine_full_resolution(result: StereoResult, top: np.ndarray, bottom: np.ndarray, rig: RigGeometry,
                           cfg: StereoMatchingConfig) -> StereoResult:
    """The upsampled disparity refined to sub-pixel precision on the full-resolution pair: ``cfg``'s
    Gauss-Newton steps (:func:`.matching.refine_subpixel`), which the small pair could not give (its
    median filter after them measured worse: 1024×512 RTE 0.42 against 0.39 mm)."""
    grey_t, grey_b = grey_pair(top, bottom, cfg)
    x, y = index_grid(rig.height, rig.width)
    disparity = refine_subpixel(grey_b.astype(np.float32), grey_t.astype(np.float32), result.disparity, x, y, cfg)
    return StereoResult.from_disparity(disparity, result.uncertainty, result.valid, rig.baseline, rig.fov_deg)


def match_downscaled(matcher, top: np.ndarray, bottom: np.ndarray, rig: RigGeometry, factor: int) -> StereoResult:
    """``matcher(top, bottom, rig)`` run on the pair downscaled by ``factor`` and upsampled back
    (:func:`upsample_result`), then, for a backend with sub-pixel refinement settings
    (:class:`.matching.StereoMatchingConfig`), refined on the full-resolution pair
    (:func:`refine_full_resolution`); exactly ``matcher(top, bottom, rig)`` when the factor is 1."""
    if factor == 1:
        return matcher(top, bottom, rig)
    h, w = downscaled_size(rig.height, rig.width, factor)
    small_rig = RigGeometry(h, w, rig.fov_deg, rig.baseline)
    small = matcher(downscale(top, factor), downscale(bottom, factor), small_rig)
    result = upsample_result(small, bottom, rig, factor)
    cfg = getattr(matcher, "config", None)
    if isinstance(cfg, StereoMatchingConfig) and cfg.refine_iterations:
        result = refine_full_resolution(result, top, bottom, rig, cfg)
    return result


def downscale_result(result: StereoResult, factor: int) -> StereoResult:
    """A full-resolution :class:`StereoResult` averaged down by ``factor`` (what a tracker working on
    the downscaled image lifts with): a small pixel is valid where its whole block is, and takes the
    block's mean depth and disparity (÷ factor, small px) and its mean uncertainty (÷ factor); the
    same result when the factor is 1."""
    if factor == 1:
        return result
    block_valid = downscale_mask(result.valid, factor)

    def mean(values: np.ndarray) -> np.ndarray:
        return np.where(block_valid, downscale(np.where(result.valid, values, np.float32(0.0)), factor),
                        np.float32(0.0)).astype(np.float32)

    scale = np.float32(1.0 / factor)
    return StereoResult(disparity=mean(result.disparity) * scale, depth=mean(result.depth),
                        uncertainty=np.where(block_valid, mean(result.uncertainty) * scale, np.float32(np.inf)),
                        valid=block_valid)


def downscale_mask(mask: np.ndarray | None, factor: int) -> np.ndarray | None:
    """A camera's (H, W) bool valid mask downscaled by ``factor``: valid where the whole block is (None stays None)."""
    if mask is None or factor == 1:
        return mask
    return downscale(np.asarray(mask, np.float32), factor) >= np.float32(FULL_BLOCK)
