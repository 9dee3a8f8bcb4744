"""``sgbm``: classical spherical top-bottom stereo on the CPU (the default backend).

Pipeline (all on the bottom-referenced ERP grid unless said):

1. **Rotate + pad.** The epipolar lines of a top-bottom ERP pair are image columns and the bottom
   pixel (u, v) matches the top at (u, v + d). Rotating both images 90° clockwise turns columns into
   rows and the ERP row v into the rotated column x' = H − 1 − v, so the match becomes x' − d: the
   bottom image is OpenCV's reference "left" image and disparities are positive. Before rotating, the
   ERP is padded with wrapped columns across the longitude seam (``seam_pad``) and, for a full
   sphere, with the true continuation over each pole (row H − 1 + k continues as row H − k at
   longitude + 180°), so block windows and aggregation paths near the seam and poles see real
   neighbours and the nadir side has room for the full disparity search.
2. **SGBM** (OpenCV, ``3way`` by default) with its own left-right consistency check, uniqueness and
   speckle filters, over ``[0, max disparity]`` where the max is that of ``min_depth`` over all rows.
3. **Per-row range check**: a disparity above that of ``min_depth`` at its row's polar angle θ
   (disparity depends on θ) is invalid, as are rows within ``polar_margin_deg`` of a pole.
4. **Hole filling** along each epipolar line (image column) with the background (smaller) of the
   nearest valid disparities above and below, so the output is dense wherever the geometry is defined.
5. **Sub-pixel refinement**: Gauss-Newton (1-D Lucas-Kanade) steps on the windowed, mean-removed SSD
   between the bottom image and the top image warped by the current disparity, on the original
   images (vectorised: remap + box filters); then a median filter.
6. **Uncertainty** (disparity px): σ² = σ_floor² + s²/(N·ḡ²) (Gauss-Newton covariance: photometric
   residual s² over the windowed squared epipolar gradient — texture and cost curvature) + the local
   disparity spread (discontinuities) + the sub-pixel step size (disagreement between SGBM and the
   refined cost minimum) + for filled holes, the disagreement of the two neighbours used (these failed
   the left-right check), scaled by ``uncertainty_scale`` (calibrated on tuning pairs so that
   median |error| / σ ≈ 0.67, as for a Gaussian).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from ..geometry.erp import fov_radians, is_full_sphere, lat_range, polar_angle_rows
from ..geometry.spherical_stereo import depth_to_disparity
from .base import RigGeometry, StereoMatcher, StereoResult, register, require

SGBM_DISPARITY_SCALE = 16
"""OpenCV SGBM returns fixed-point disparities × 16."""

SGBM_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH,
              "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "hh4": cv2.STEREO_SGBM_MODE_HH4}

SGBM_NUM_DISPARITY_STEP = 16
"""OpenCV requires the number of disparities to be a multiple of 16."""

REFINE_EPS = 1e-3
"""Regulariser of the Gauss-Newton normal equation (grey levels² per pixel): no step on flat image."""


@dataclass(frozen=True)
class SgbmConfig:
    """Settings of the ``sgbm`` backend (defaults tuned on rendered 512×256 pairs, tuning seeds)."""

    min_depth: float = 0.5
    """Nearest radial depth searched (m); sets the disparity range of each row with the baseline."""
    polar_margin_deg: float = 1.0
    """Rows closer than this to the zenith or nadir are invalid (no usable epipolar geometry)."""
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
    seam_pad: int = 16
    """Columns wrapped across the longitude seam on each side (full 360° images)."""
    pole_pad: int = 8
    """Rows continued over the zenith (the nadir side gets the disparity search range in addition)."""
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
        b = "sgbm"
        require(b, self.min_depth > 0 and math.isfinite(self.min_depth), "min_depth", "must be > 0")
        require(b, 0 <= self.polar_margin_deg < 90, "polar_margin_deg", "must be in [0, 90)")
        require(b, self.block_size % 2 == 1 and self.block_size >= 1, "block_size", "must be odd ≥ 1")
        require(b, 0 <= self.p1 < self.p2, "p2", "must be larger than p1 ≥ 0")
        require(b, self.refine_window % 2 == 1, "refine_window", "must be odd")
        require(b, self.median_size in (0, 1, 3, 5), "median_size", "must be 0, 1, 3 or 5")
        require(b, self.seam_pad >= 0 and self.pole_pad >= 0, "seam_pad", "pads must be ≥ 0")
        require(b, self.refine_iterations >= 0, "refine_iterations", "must be ≥ 0")
        require(b, self.uncertainty_scale > 0 and self.uncertainty_floor > 0, "uncertainty_scale",
                "uncertainty_scale and uncertainty_floor must be > 0")


def max_disparity_rows(rig: RigGeometry, min_depth: float) -> np.ndarray:
    """Largest disparity (px) of each ERP row for points at ``min_depth`` or farther: (H,)."""
    theta = polar_angle_rows(rig.height, rig.fov_deg)
    return depth_to_disparity(min_depth, theta, rig.baseline) * (rig.height / lat_range(rig.fov_deg))


def polar_valid_rows(rig: RigGeometry, margin_deg: float) -> np.ndarray:
    """Rows farther than ``margin_deg`` from both poles: (H,) bool."""
    theta = polar_angle_rows(rig.height, rig.fov_deg)
    m = math.radians(margin_deg)
    return (theta > m) & (theta < math.pi - m)


@dataclass
class PadRotation:
    """Gather indices that build the padded, 90°-clockwise-rotated image from a flat ERP image.

    index: (W + 2·seam_pad, pad_zenith + H + pad_nadir) int into ``img.reshape(-1, C)``; the ERP
    pixel (v, u) lands at rotated (seam_pad + u, pad_nadir + H − 1 − v).
    """

    index: np.ndarray
    seam_pad: int
    pad_nadir: int

    def apply(self, img: np.ndarray) -> np.ndarray:
        """(H, W) or (H, W, C) image → rotated padded image."""
        flat = img.reshape(img.shape[0] * img.shape[1], -1)
        out = flat[self.index]
        return out[..., 0] if img.ndim == 2 else out

    def crop(self, rotated: np.ndarray, height: int, width: int) -> np.ndarray:
        """Rotated padded map → (H, W) ERP map (inverse of ``apply`` on the unpadded part)."""
        a = rotated[self.seam_pad:self.seam_pad + width, self.pad_nadir:self.pad_nadir + height]
        return np.ascontiguousarray(a[:, ::-1].T)


def pad_rotation(rig: RigGeometry, seam_pad: int, pad_zenith: int, pad_nadir: int) -> PadRotation:
    """Index tables of :class:`PadRotation` for ``rig`` (wrap across the seam and over the poles).

    Seam wrap only for a 360° image; pole continuation only where the image reaches that pole and
    covers 360° (else the border row is replicated).
    """
    h, w = rig.height, rig.width
    full_lon = is_full_sphere(rig.fov_deg)
    _, _, lat0, lat1 = fov_radians(rig.fov_deg)
    u = np.arange(-seam_pad, w + seam_pad)
    v = np.arange(h - 1 + pad_nadir, -pad_zenith - 1, -1)  # rotated column x' ↔ ERP row
    uu, vv = np.meshgrid(u, v, indexing="ij")
    over_top, over_bottom = vv < 0, vv >= h
    if full_lon:
        wraps_top = over_top & np.isclose(lat0, -math.pi / 2)
        wraps_bottom = over_bottom & np.isclose(lat1, math.pi / 2)
        crosses = wraps_top | wraps_bottom
        vv = np.where(wraps_top, -1 - vv, np.where(wraps_bottom, 2 * h - 1 - vv, vv))
        uu = np.where(crosses, uu + w // 2, uu) % w
    vv, uu = np.clip(vv, 0, h - 1), np.clip(uu, 0, w - 1)
    return PadRotation(index=(vv * w + uu).astype(np.intp), seam_pad=seam_pad, pad_nadir=pad_nadir)


def fill_holes_along_columns(disparity: np.ndarray, valid: np.ndarray, rows: np.ndarray):
    """Fill invalid pixels of each column with the smaller of the nearest valid values above/below.

    disparity, valid: (H, W); rows: (H,) bool, the rows that may be filled (and used).
    Returns (filled (H, W), filled_mask (H, W) bool, spread (H, W): |above − below| at filled pixels,
    0 elsewhere). Columns without any valid pixel stay unfilled.
    """
    h, w = disparity.shape
    ok = valid & rows[:, None]
    idx = np.where(ok, np.arange(h)[:, None], -1)
    above = np.maximum.accumulate(idx, axis=0)
    below = np.where(ok, np.arange(h)[:, None], h)
    below = np.minimum.accumulate(below[::-1], axis=0)[::-1]
    cols = np.arange(w)[None, :]
    inf = np.float32(np.inf)
    d_above = np.where(above >= 0, disparity[np.clip(above, 0, h - 1), cols], inf)
    d_below = np.where(below < h, disparity[np.clip(below, 0, h - 1), cols], inf)
    fill = np.minimum(d_above, d_below)
    to_fill = ~ok & rows[:, None] & np.isfinite(fill)
    both = np.isfinite(d_above) & np.isfinite(d_below)
    spread = np.where(to_fill & both, np.abs(d_above - d_below), 0.0).astype(np.float32)
    out = np.where(to_fill, fill, disparity).astype(np.float32)
    return out, to_fill, spread


@dataclass
class SgbmTables:
    """Geometry lookup tables of one rig (cached per (H, W, fov, baseline))."""

    pad: PadRotation
    num_disparities: int
    max_disp_rows: np.ndarray  # (H, 1) float32
    rows_ok: np.ndarray  # (H,) bool
    map_u: np.ndarray  # (H, W) float32 column index grid
    map_v: np.ndarray  # (H, W) float32 row index grid
    matcher: cv2.StereoSGBM


def _box(img: np.ndarray, size: int) -> np.ndarray:
    return cv2.blur(img, (size, size), borderType=cv2.BORDER_REFLECT)


def _epipolar_gradient(img: np.ndarray) -> np.ndarray:
    """Central difference along rows (the epipolar direction) of a float32 image."""
    return cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REFLECT)


def refine_subpixel(bottom: np.ndarray, top: np.ndarray, top_grad: np.ndarray, disparity: np.ndarray,
                    tables: SgbmTables, cfg: SgbmConfig):
    """Gauss-Newton steps on the windowed zero-mean SSD along the epipolar line.

    bottom, top, top_grad: (H, W) float32 grey images and the top image's row gradient.
    Returns (refined disparity, hessian = windowed mean of g², residual = windowed mean of e²,
    total step from the input).
    """
    k = cfg.refine_window
    bottom_zm = bottom - _box(bottom, k)
    d = disparity
    stacked = np.dstack([top, top_grad])
    hess = resid = np.zeros_like(d)
    for _ in range(cfg.refine_iterations):
        warped = cv2.remap(stacked, tables.map_u, tables.map_v + d, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
        t, g = warped[..., 0], warped[..., 1]
        e = (t - _box(t, k)) - bottom_zm
        hess = _box(g * g, k)
        step = -_box(g * e, k) / (hess + REFINE_EPS)
        ok = np.abs(step) <= cfg.refine_max_step
        d = np.where(ok, d + step, d)
        resid = _box(e * e, k)
    return d.astype(np.float32), hess, resid, (d - disparity).astype(np.float32)


@register("sgbm")
class SgbmMatcher(StereoMatcher):
    """Spherical SGBM on the rotated, seam- and pole-padded pair (see the module docstring)."""

    Config = SgbmConfig

    def build_tables(self, rig: RigGeometry) -> SgbmTables:
        cfg = self.config
        dmax = max_disparity_rows(rig, cfg.min_depth)
        step = SGBM_NUM_DISPARITY_STEP
        ndisp = max(step, int(math.ceil((float(dmax.max()) + 1) / step)) * step)
        pad = pad_rotation(rig, cfg.seam_pad, cfg.pole_pad, ndisp + cfg.pole_pad)
        bs2 = cfg.block_size * cfg.block_size
        matcher = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=ndisp, blockSize=cfg.block_size, P1=cfg.p1 * bs2,
            P2=cfg.p2 * bs2, disp12MaxDiff=cfg.lr_max_diff, preFilterCap=cfg.pre_filter_cap,
            uniquenessRatio=cfg.uniqueness_ratio, speckleWindowSize=cfg.speckle_window,
            speckleRange=cfg.speckle_range, mode=SGBM_MODES[cfg.mode])
        u, v = np.meshgrid(np.arange(rig.width, dtype=np.float32), np.arange(rig.height, dtype=np.float32))
        return SgbmTables(pad=pad, num_disparities=ndisp, max_disp_rows=dmax[:, None].astype(np.float32),
                          rows_ok=polar_valid_rows(rig, cfg.polar_margin_deg), map_u=u, map_v=v,
                          matcher=matcher)

    def match(self, top, bottom, rig, tables: SgbmTables) -> StereoResult:
        cfg = self.config
        grey_t = cv2.cvtColor(top, cv2.COLOR_RGB2GRAY)
        grey_b = cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY)
        raw = tables.matcher.compute(tables.pad.apply(grey_b), tables.pad.apply(grey_t))
        disp = tables.pad.crop(raw, rig.height, rig.width).astype(np.float32) / SGBM_DISPARITY_SCALE
        valid = (disp >= 0) & (disp <= tables.max_disp_rows + 1.0)
        disp, filled, spread = fill_holes_along_columns(disp, valid, tables.rows_ok)
        valid = (valid | filled) & tables.rows_ok[:, None]
        disp = np.where(valid, disp, 0.0).astype(np.float32)
        sigma2_fit = np.zeros_like(disp)
        step = np.zeros_like(disp)
        if cfg.refine_iterations:
            tf, bf = grey_t.astype(np.float32), grey_b.astype(np.float32)
            disp, hess, resid, step = refine_subpixel(bf, tf, _epipolar_gradient(tf), disp, tables, cfg)
            n = cfg.refine_window * cfg.refine_window
            sigma2_fit = resid / (n * hess + REFINE_EPS)
        if cfg.median_size > 1:
            disp = cv2.medianBlur(disp, cfg.median_size)
        disp = np.clip(disp, 0.0, tables.max_disp_rows + 1.0)
        local_spread = np.sqrt(np.maximum(_box(disp * disp, 3) - _box(disp, 3) ** 2, 0.0))
        sigma = cfg.uncertainty_scale * np.sqrt(
            cfg.uncertainty_floor ** 2 + sigma2_fit + local_spread ** 2 + step ** 2 + spread ** 2)
        return StereoResult.from_disparity(disp, sigma, valid, rig.baseline, rig.fov_deg)
