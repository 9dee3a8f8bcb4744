"""Matching core shared by the SGBM-based backends (``sgbm`` on the ERP, ``cubemap`` on pinhole faces).

Everything here works on an image pair whose epipolar lines are the image columns, with the
bottom (reference) pixel (x, y) matching the top image at (x, y + d), d ≥ 0 — true both for a
top-bottom ERP pair and for the side faces of its cubemaps. OpenCV searches along rows with
the match at x − d in the right image, so callers rotate both images 90° clockwise (see
:func:`rotate_cw`), which makes the bottom image the reference "left" image.

- :func:`create_sgbm`: OpenCV SGBM from a :class:`MatchingConfig`.
- :func:`fill_holes_along_columns`: dense output by background filling along epipolar lines.
- :func:`refine_subpixel`: Gauss-Newton (1-D Lucas-Kanade) steps on the windowed zero-mean SSD.
- :func:`uncertainty_from_evidence`: disparity standard deviation from the matching evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import cv2
import numpy as np

from .base import require

SGBM_DISPARITY_SCALE = 16
"""OpenCV SGBM returns fixed-point disparities × 16."""

SGBM_NUM_DISPARITY_STEP = 16
"""OpenCV requires the number of disparities to be a multiple of 16."""

SGBM_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH,
              "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "hh4": cv2.STEREO_SGBM_MODE_HH4}

REFINE_EPS = 1e-3
"""Regulariser of the Gauss-Newton normal equation (grey levels² per pixel): no step on flat image."""

SPREAD_WINDOW = 3
"""Window (px) of the local disparity spread used by the uncertainty."""


@dataclass(frozen=True)
class MatchingConfig:
    """Matcher settings shared by the SGBM-based backends (defaults tuned on rendered 512×256 pairs)."""

    BACKEND: ClassVar[str] = "matching"
    """Backend name used in config error messages."""

    min_depth: float = 0.5
    """Nearest radial depth searched (m); with the baseline it sets the disparity range."""
    mode: Literal["3way", "sgbm", "hh4", "hh"] = "3way"
    """OpenCV SGBM variant (``3way`` is the fastest and runs in parallel)."""
    block_size: int = 5
    """SGBM matching block (odd)."""
    p1: int = 8
    """SGBM penalty for ±1 disparity changes, per block pixel (multiplied by block_size²)."""
    p2: int = 32
    """SGBM penalty for larger disparity changes, per block pixel (multiplied by block_size²)."""
    uniqueness_ratio: int = 5
    """SGBM uniqueness margin (%)."""
    lr_max_diff: int = 1
    """Left-right consistency tolerance (integer px); ≤ 0 disables the check."""
    pre_filter_cap: int = 31
    """SGBM x-derivative pre-filter clip."""
    speckle_window: int = 100
    """Largest blob (px) removed as a speckle; 0 disables."""
    speckle_range: int = 2
    """Disparity variation (px) within one speckle blob."""
    refine_iterations: int = 2
    """Gauss-Newton sub-pixel steps (0 keeps SGBM's own sub-pixel estimate)."""
    refine_window: int = 5
    """Side of the square window of the sub-pixel refinement (odd)."""
    refine_max_step: float = 1.0
    """Largest accepted refinement step (px); larger steps are discarded as failures."""
    median_size: int = 3
    """Median filter on the refined disparity (3 or 5; 0/1 = off)."""
    uncertainty_floor: float = 0.05
    """Smallest uncertainty (px) before scaling."""
    uncertainty_scale: float = 1.0
    """Global factor of the uncertainty (calibration)."""

    def __post_init__(self):
        b = self.BACKEND
        require(b, self.min_depth > 0 and math.isfinite(self.min_depth), "min_depth", "must be > 0")
        require(b, self.block_size % 2 == 1 and self.block_size >= 1, "block_size", "must be odd ≥ 1")
        require(b, 0 <= self.p1 < self.p2, "p2", "must be larger than p1 ≥ 0")
        require(b, self.refine_window % 2 == 1, "refine_window", "must be odd")
        require(b, self.median_size in (0, 1, 3, 5), "median_size", "must be 0, 1, 3 or 5")
        require(b, self.refine_iterations >= 0, "refine_iterations", "must be ≥ 0")
        require(b, self.uncertainty_scale > 0 and self.uncertainty_floor > 0, "uncertainty_scale",
                "uncertainty_scale and uncertainty_floor must be > 0")


def num_disparities(max_disparity: float) -> int:
    """SGBM's disparity count covering [0, max_disparity] (+1 px margin), a multiple of 16."""
    step = SGBM_NUM_DISPARITY_STEP
    return max(step, int(math.ceil((max_disparity + 1.0) / step)) * step)


def create_sgbm(cfg: MatchingConfig, ndisp: int) -> cv2.StereoSGBM:
    """OpenCV SGBM over disparities [0, ndisp) with the settings of ``cfg``."""
    bs2 = cfg.block_size * cfg.block_size
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=ndisp, blockSize=cfg.block_size, P1=cfg.p1 * bs2,
        P2=cfg.p2 * bs2, disp12MaxDiff=cfg.lr_max_diff, preFilterCap=cfg.pre_filter_cap,
        uniquenessRatio=cfg.uniqueness_ratio, speckleWindowSize=cfg.speckle_window,
        speckleRange=cfg.speckle_range, mode=SGBM_MODES[cfg.mode])


def sgbm_disparity(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV fixed-point output → (disparity px float32, valid bool)."""
    d = raw.astype(np.float32) / SGBM_DISPARITY_SCALE
    return d, raw >= 0


def fill_holes_along_columns(disparity: np.ndarray, valid: np.ndarray, rows: np.ndarray | None = None):
    """Fill invalid pixels of each column with the smaller of the nearest valid values above/below.

    Background filling along the epipolar line: pixels failing the left-right check are mostly
    occluded ones, which belong to the farther surface. disparity, valid: (H, W); rows: optional
    (H,) bool, the rows that may be filled and used (default all).
    Returns (filled (H, W) float32, filled_mask (H, W) bool, spread (H, W) float32 = |above − below|
    at filled pixels with both neighbours, 0 elsewhere). Columns without a valid pixel stay unfilled.
    """
    h, w = disparity.shape
    rows = np.ones(h, bool) if rows is None else rows
    ok = valid & rows[:, None]
    r = np.arange(h, dtype=np.int32)[:, None]
    above = np.maximum.accumulate(np.where(ok, r, -1), axis=0)
    below = np.minimum.accumulate(np.where(ok, r, h)[::-1], axis=0)[::-1]
    cols = np.arange(w, dtype=np.int32)[None, :]
    inf = np.float32(np.inf)
    d_above = np.where(above >= 0, disparity[np.maximum(above, 0), cols], inf)
    d_below = np.where(below < h, disparity[np.minimum(below, h - 1), cols], inf)
    fill = np.minimum(d_above, d_below)
    to_fill = ~ok & rows[:, None] & np.isfinite(fill)
    both = np.isfinite(d_above) & np.isfinite(d_below)
    spread = np.where(to_fill & both, np.abs(d_above - d_below), 0.0).astype(np.float32)
    return np.where(to_fill, fill, disparity).astype(np.float32), to_fill, spread


def box(img: np.ndarray, size: int) -> np.ndarray:
    """Mean over a size × size window (reflected border)."""
    return cv2.blur(img, (size, size), borderType=cv2.BORDER_REFLECT)


def epipolar_gradient(img: np.ndarray) -> np.ndarray:
    """Central difference along y (the epipolar direction) of a float32 image."""
    return cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REFLECT)


@dataclass
class Refinement:
    """Output of :func:`refine_subpixel`; maps (H, W) float32.

    disparity: refined; hessian: windowed mean of g² (g = epipolar gradient of the warped top image:
    texture, the curvature of the SSD cost); residual: windowed mean of e² (zero-mean photometric
    error at the solution); step: refined − input.
    """

    disparity: np.ndarray
    hessian: np.ndarray
    residual: np.ndarray
    step: np.ndarray


def refine_subpixel(bottom: np.ndarray, top: np.ndarray, disparity: np.ndarray, map_x: np.ndarray,
                    map_y: np.ndarray, cfg: MatchingConfig) -> Refinement:
    """Gauss-Newton steps on the windowed zero-mean SSD along the epipolar line (y).

    bottom: (H, W) float32 grey reference; top: (H', W') float32 grey (may extend beyond the bottom
    image, e.g. a taller face canvas); disparity: (H, W); map_x, map_y: (H, W) float32 positions of the
    bottom pixels in ``top`` at zero disparity. Steps larger than ``cfg.refine_max_step`` are refused.
    """
    k = cfg.refine_window
    bottom_zm = bottom - box(bottom, k)
    stacked = np.dstack([top, epipolar_gradient(top)])
    d = disparity
    hess = resid = np.zeros_like(d)
    for _ in range(cfg.refine_iterations):
        warped = cv2.remap(stacked, map_x, map_y + d, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        t, g = warped[..., 0], warped[..., 1]
        e = (t - box(t, k)) - bottom_zm
        hess = box(g * g, k)
        step = -box(g * e, k) / (hess + REFINE_EPS)
        d = np.where(np.abs(step) <= cfg.refine_max_step, d + step, d)
        resid = box(e * e, k)
    return Refinement(d.astype(np.float32), hess, resid, (d - disparity).astype(np.float32))


def postprocess(disparity: np.ndarray, cfg: MatchingConfig) -> np.ndarray:
    """Median filter of ``cfg.median_size`` (float32 in, float32 out)."""
    return cv2.medianBlur(disparity, cfg.median_size) if cfg.median_size > 1 else disparity


def uncertainty_from_evidence(disparity: np.ndarray, refinement: Refinement | None, fill_spread: np.ndarray,
                              cfg: MatchingConfig) -> np.ndarray:
    """Disparity standard deviation (px) from the matching evidence, (H, W) float32.

    σ = scale · sqrt(floor² + s²/(N·ḡ²) + spread² + step² + fill²): the Gauss-Newton covariance of the
    refinement (photometric residual s² over the windowed squared epipolar gradient ḡ² of N pixels:
    texture and cost curvature), the local disparity spread (discontinuities), the refinement step
    (disagreement between SGBM and the refined cost minimum) and, for pixels filled after failing the
    left-right check, the disagreement of the two neighbours used.
    """
    var = np.full_like(disparity, cfg.uncertainty_floor ** 2) + fill_spread ** 2
    if refinement is not None:
        n = cfg.refine_window * cfg.refine_window
        var += refinement.residual / (n * refinement.hessian + REFINE_EPS) + refinement.step ** 2
    mean = box(disparity, SPREAD_WINDOW)
    var += np.maximum(box(disparity * disparity, SPREAD_WINDOW) - mean * mean, 0.0)
    return (cfg.uncertainty_scale * np.sqrt(var)).astype(np.float32)


def rotate_cw(img: np.ndarray) -> np.ndarray:
    """90° clockwise: out[i, j] = img[H − 1 − j, i]; columns become rows, y becomes x' = H − 1 − y."""
    return cv2.rotate(img, cv2.ROTATE_90_CLOCKWISE)


def rotate_ccw(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotate_cw`."""
    return cv2.rotate(img, cv2.ROTATE_90_COUNTERCLOCKWISE)
