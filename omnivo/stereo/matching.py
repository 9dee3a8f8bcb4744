"""Matching core shared by the SGBM-based backends (``sgbm`` on the ERP, ``cubemap`` on pinhole faces).

Everything here works on an image pair whose epipolar lines are the image columns, with the
bottom (reference) pixel (x, y) matching the top image at (x, y + d), d ≥ 0 — true both for a
top-bottom ERP pair and for the side faces of its cubemaps. OpenCV searches along rows with
the match at x − d in the right image, so callers rotate both images 90° clockwise (see
:func:`rotate_cw`), which makes the bottom image the reference "left" image.

- :func:`create_sgbm`: OpenCV SGBM from a :class:`StereoMatchingConfig`.
- :func:`grey_pair`: grey conversion with gain normalisation.
- :func:`fill_holes_along_columns`: dense output (background at occlusions, interpolation elsewhere).
- :func:`guided_filter`: edge-aware smoothing of the disparity, guided by the reference image.
- :func:`refine_subpixel`: Gauss-Newton (1-D Lucas-Kanade) steps on the windowed zero-mean SSD.
- :func:`evidence_features`, :func:`uncertainty_from_features`: disparity standard deviation from the
  matching evidence (a calibrated log-linear model).
- :class:`ColumnPadding`: wrap-around padding for window filters on 360° images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar, Iterable, Iterator, Literal

import cv2
import numpy as np

from .base import require

SGBM_DISPARITY_SCALE = 16
"""OpenCV SGBM returns fixed-point disparities × 16."""

SGBM_NUM_DISPARITY_STEP = 16
"""OpenCV requires the number of disparities to be a multiple of 16."""

SGBM_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH,
              "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "hh4": cv2.STEREO_SGBM_MODE_HH4}

OCCLUSION_JUMP_PX = 1.0
OCCLUSION_SLOPE = 0.25
"""Hole filling: a disparity difference across a hole above JUMP + SLOPE · hole length (px) is an
occlusion edge (background fill); below it the hole is interpolated (a smooth surface)."""

REFINE_EPS = 1e-3
"""Regulariser of the Gauss-Newton normal equation (grey levels² per pixel): no step on flat image."""

UNCERTAINTY_CAP_PX = 1000.0
"""Largest uncertainty reported (px)."""

CALIBRATION_OFFSET_PX = 0.3
"""The uncertainty model is fitted to log(|error| + this) (px)."""

GAUSSIAN_MEDIAN_ABS = 0.6745
"""Median of |x| for x ~ N(0, 1): the calibrated σ makes median |error| / σ equal to this."""


@dataclass(frozen=True)
class StereoMatchingConfig:
    """Matcher settings shared by the SGBM-based backends (defaults tuned on rendered 512×256 pairs)."""

    BACKEND: ClassVar[str] = "matching"
    """Backend name used in config error messages."""

    min_depth: float = 0.25
    """Nearest radial depth searched (m); with the baseline it sets the disparity range."""
    mode: Literal["3way", "sgbm", "hh4", "hh"] = "3way"
    """OpenCV SGBM variant (``3way`` is the fastest and runs in parallel)."""
    block_size: int = 5
    """SGBM matching block (odd)."""
    p1: int = 8
    """SGBM penalty for ±1 disparity changes, per block pixel (multiplied by block_size²)."""
    p2: int = 32
    """SGBM penalty for larger disparity changes, per block pixel (multiplied by block_size²)."""
    uniqueness_ratio: int = 15
    """SGBM uniqueness margin (%); ambiguous matches are dropped and filled from their neighbours."""
    lr_max_diff: int = 1
    """Left-right consistency tolerance (integer px); ≤ 0 disables the check."""
    pre_filter_cap: int = 31
    """SGBM x-derivative pre-filter clip."""
    speckle_window: int = 100
    """Largest blob (px) removed as a speckle; 0 disables."""
    speckle_range: int = 2
    """Disparity variation (px) within one speckle blob."""
    gain_normalise: bool = True
    """Scale the top image's grey levels to the bottom image's mean (cameras differ in gain)."""
    guided_radius: int = 4
    """Radius (px) of the edge-aware guided filter on the disparity, guided by the bottom image (0 = off)."""
    guided_eps: float = 1e-3
    """Guided-filter regulariser (guide in [0, 1]): larger smooths across weaker image edges."""
    refine_iterations: int = 2
    """Gauss-Newton sub-pixel steps (0 keeps SGBM's own sub-pixel estimate)."""
    refine_window: int = 5
    """Side of the square window of the sub-pixel refinement (odd)."""
    refine_max_step: float = 1.0
    """Largest accepted refinement step (px); larger steps are discarded as failures."""
    refine_min_texture: float = 30.0
    """Refinement steps are taken only where the windowed mean squared epipolar gradient of the
    warped top image exceeds this (grey levels² per px²); elsewhere the step would fit noise."""
    median_size: int = 3
    """Median filter on the refined disparity (3 or 5; 0/1 = off)."""
    uncertainty_floor: float = 0.02
    """Smallest uncertainty reported (px)."""
    uncertainty_weights: tuple[float, ...] = (0.4743, -0.0907, 0.8185, -1.0190, 0.2027, -0.1016, 0.0811, 0.0494,
                                              0.1558, 1.3539)
    """Weights of the log-linear uncertainty model, one per :data:`EVIDENCE_FEATURES` entry, fitted by
    ``tools/calibrate_stereo_uncertainty.py`` (the tuning pairs: README, stereo figures)."""
    uncertainty_bias: float = -0.8403
    """Bias of the log-linear uncertainty model (log px; the same fit, scaled so that median |error| / σ
    = :data:`GAUSSIAN_MEDIAN_ABS`)."""

    def __post_init__(self):
        b = self.BACKEND
        require(b, self.min_depth > 0 and math.isfinite(self.min_depth), "min_depth", "must be > 0")
        require(b, self.block_size % 2 == 1 and self.block_size >= 1, "block_size", "must be odd ≥ 1")
        require(b, 0 <= self.p1 < self.p2, "p2", "must be larger than p1 ≥ 0")
        require(b, self.refine_window % 2 == 1, "refine_window", "must be odd")
        require(b, self.median_size in (0, 1, 3, 5), "median_size", "must be 0, 1, 3 or 5")
        require(b, self.refine_iterations >= 0, "refine_iterations", "must be ≥ 0")
        require(b, self.guided_radius >= 0, "guided_radius", "must be ≥ 0")
        require(b, self.guided_eps > 0, "guided_eps", "must be > 0")
        require(b, self.uncertainty_floor > 0, "uncertainty_floor", "must be > 0")
        require(b, len(self.uncertainty_weights) == len(EVIDENCE_FEATURES), "uncertainty_weights",
                f"needs {len(EVIDENCE_FEATURES)} numbers ({', '.join(EVIDENCE_FEATURES)})")
        object.__setattr__(self, "uncertainty_weights", tuple(float(w) for w in self.uncertainty_weights))


def num_disparities(max_disparity: float) -> int:
    """SGBM's disparity count covering [0, max_disparity] (+1 px margin), a multiple of 16."""
    step = SGBM_NUM_DISPARITY_STEP
    return max(step, int(math.ceil((max_disparity + 1.0) / step)) * step)


def create_sgbm(cfg: StereoMatchingConfig, ndisp: int) -> cv2.StereoSGBM:
    """OpenCV SGBM over disparities [0, ndisp) with the settings of ``cfg``."""
    bs2 = cfg.block_size * cfg.block_size
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=ndisp, blockSize=cfg.block_size, P1=cfg.p1 * bs2,
        P2=cfg.p2 * bs2, disp12MaxDiff=cfg.lr_max_diff, preFilterCap=cfg.pre_filter_cap,
        uniquenessRatio=cfg.uniqueness_ratio, speckleWindowSize=cfg.speckle_window,
        speckleRange=cfg.speckle_range, mode=SGBM_MODES[cfg.mode])


def sgbm_disparity(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV fixed-point output → (disparity px float32, valid bool)."""
    d = raw.astype(np.float32)
    d *= np.float32(1.0 / SGBM_DISPARITY_SCALE)  # a power of two: the same floats as a division
    return d, raw >= 0


def fill_holes_along_columns(disparity: np.ndarray, valid: np.ndarray, rows: np.ndarray | None = None):
    """Fill invalid pixels of each column (epipolar line) from the nearest valid pixels above and below.

    A hole between two valid pixels whose disparities differ by more than OCCLUSION_JUMP_PX plus
    OCCLUSION_SLOPE per hole pixel is an occlusion (the band next to a nearer surface that the other
    camera cannot see): it takes the background, the smaller of the two. Other holes (texture-less or
    ambiguous patches) are interpolated linearly between the two. Holes open at one end take the one
    neighbour. disparity, valid: (H, W); rows: optional (H,) bool, the rows that may be filled and used.
    Returns (filled (H, W) float32, filled_mask (H, W) bool, spread (H, W) float32 = |above − below|
    at filled pixels with both neighbours, 0 elsewhere). Columns without a valid pixel stay unfilled.
    """
    h, w = disparity.shape
    ok = valid if rows is None else valid & rows[:, None]
    # 1 + the row of the nearest valid pixel above (0: none), and h − that of the one below (0: none):
    # products with the mask and running maxima in the smallest integer type (no branchy np.where)
    index_type = np.int16 if h < np.iinfo(np.int16).max else np.int32
    r = np.arange(h, dtype=index_type)[:, None]
    above = _running_along_columns(np.maximum, ok * (r + index_type(1)))
    below = _running_along_columns(np.maximum, ok * (index_type(h) - r), reverse=True)
    fillable = ~ok & ((above > 0) | (below > 0))
    if rows is not None:
        fillable &= rows[:, None]
    holes = np.flatnonzero(fillable)
    a = above.ravel()[holes].astype(np.intp) - 1
    b = h - below.ravel()[holes].astype(np.intp)
    col, row = holes % w, holes // w
    flat = disparity.ravel()
    has_a, has_b = a >= 0, b < h
    d_a = flat[np.maximum(a, 0) * w + col]
    d_b = flat[np.minimum(b, h - 1) * w + col]
    both = has_a & has_b
    jump = np.abs(d_a - d_b)
    length = (b - a).astype(np.float32)
    occluded = jump > OCCLUSION_JUMP_PX + OCCLUSION_SLOPE * length
    t = (row - a) / np.maximum(length, 1.0)
    inside = np.where(occluded, np.minimum(d_a, d_b), d_a + t * (d_b - d_a))
    out = disparity.astype(np.float32, copy=True)
    out.ravel()[holes] = np.where(both, inside, np.where(has_a, d_a, d_b))
    spread = np.zeros(h * w, np.float32)
    spread[holes] = np.where(both, jump, 0.0)
    return out, fillable, spread.reshape(h, w)


def _running_along_columns(op: np.ufunc, values: np.ndarray, reverse: bool = False) -> np.ndarray:
    """``op.accumulate(values, axis=0)`` (from the last row up with ``reverse``), in place, one row at a
    time across all columns: numpy's accumulate along the first axis is about 3× slower."""
    rows = range(len(values) - 2, -1, -1) if reverse else range(1, len(values))
    step = 1 if reverse else -1
    for i in rows:
        op(values[i], values[i + step], out=values[i])
    return values


SEPARABLE_BOX_MAX = 7
"""Float32 window means up to this size run as a separable float32 filter: 25–30 % faster than
``cv2.blur``, which sums float maps in float64 (the means then differ by float32 rounding)."""


def box(img: np.ndarray, size: int) -> np.ndarray:
    """Mean over a size × size window (reflected border); a bool or uint8 map gives a float32 mean."""
    if img.dtype in (np.bool_, np.uint8):  # integer sums: exact, and faster than on a float32 copy
        return cv2.boxFilter(img.view(np.uint8), cv2.CV_32F, (size, size), borderType=cv2.BORDER_REFLECT)
    if img.dtype == np.float32 and size <= SEPARABLE_BOX_MAX:
        kernel = _box_kernel(size)
        return cv2.sepFilter2D(img, cv2.CV_32F, kernel, kernel, borderType=cv2.BORDER_REFLECT)
    return cv2.blur(img, (size, size), borderType=cv2.BORDER_REFLECT)


@lru_cache(maxsize=8)
def _box_kernel(size: int) -> np.ndarray:
    kernel = np.full(size, 1.0 / size, np.float32)
    kernel.setflags(write=False)
    return kernel


def epipolar_gradient(img: np.ndarray) -> np.ndarray:
    """Central difference along y (the epipolar direction) of a float32 image."""
    return cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REFLECT)


def _zero_mean_error(bottom_zm: np.ndarray, warped_top: np.ndarray, window: int) -> np.ndarray:
    """(warped − its window mean) − bottom_zm, computed in ``warped_top`` (overwritten)."""
    warped_top -= box(warped_top, window)
    warped_top -= bottom_zm
    return warped_top


def refine_subpixel(bottom: np.ndarray, top: np.ndarray, disparity: np.ndarray, map_x: np.ndarray,
                    map_y: np.ndarray, cfg: StereoMatchingConfig) -> np.ndarray:
    """Gauss-Newton steps on the windowed zero-mean SSD along the epipolar line (y) → refined disparity.

    bottom: (H, W) float32 grey reference; top: (H', W') float32 grey (may extend beyond the bottom
    image, e.g. a taller face canvas); disparity: (H, W); map_x, map_y: (H, W) float32 positions of the
    bottom pixels in ``top`` at zero disparity. A step is taken only where the windowed mean squared
    gradient (the SSD cost's curvature) exceeds ``cfg.refine_min_texture`` and it is at most
    ``cfg.refine_max_step``.
    """
    k = cfg.refine_window
    bottom_zm = bottom - box(bottom, k)
    top_gradient = epipolar_gradient(top)
    d = disparity.astype(np.float32)  # a copy: updated in place
    y = np.empty_like(d)
    for _ in range(cfg.refine_iterations):
        # the same arithmetic as hess = box(g²), step = −box(g·e) / (hess + ε), in place: the maps of an
        # iteration are freed before the next (fresh large arrays cost page faults)
        np.add(map_y, d, out=y)
        g = _warp_along(top_gradient, map_x, y)
        e = _zero_mean_error(bottom_zm, _warp_along(top, map_x, y), k)
        e *= g
        step = box(e, k)
        del e
        g *= g
        hess = box(g, k)
        del g
        step /= hess + np.float32(REFINE_EPS)
        np.negative(step, out=step)
        take = (np.abs(step) <= cfg.refine_max_step) & (hess > cfg.refine_min_texture)
        step *= take  # the step where it is taken, 0 elsewhere (finite: no branchy np.where)
        d += step
        del step, hess, take
    return d


def _warp_along(img: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """One-channel ``img`` sampled bilinearly at (map_x, map_y), the border replicated. OpenCV 5 samples
    a one-channel float image at the exact positions (and faster than two channels at once, whose
    positions it rounds to 1/32 px)."""
    return cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def photometric_residual(bottom: np.ndarray, top: np.ndarray, disparity: np.ndarray, map_x: np.ndarray,
                         map_y: np.ndarray, window: int) -> np.ndarray:
    """Windowed mean squared zero-mean difference between the bottom and the warped top image, (H, W)."""
    e = _zero_mean_error(bottom - box(bottom, window), _warp_along(top, map_x, map_y + disparity), window)
    return box(np.multiply(e, e, out=e), window)


def grey_pair(top: np.ndarray, bottom: np.ndarray, cfg: StereoMatchingConfig) -> tuple[np.ndarray, np.ndarray]:
    """RGB pair → uint8 grey (top, bottom); with ``gain_normalise`` the top is scaled to the bottom's mean."""
    grey_t = cv2.cvtColor(top, cv2.COLOR_RGB2GRAY)
    grey_b = cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY)
    if cfg.gain_normalise:
        mean_t = float(grey_t.mean())
        if mean_t > 0:
            grey_t = cv2.convertScaleAbs(grey_t, alpha=float(grey_b.mean()) / mean_t)
    return grey_t, grey_b


def guided_filter(guide: np.ndarray, src: np.ndarray, radius: int, eps: float) -> np.ndarray:
    """He et al.'s guided filter: ``src`` (H, W) smoothed where ``guide`` (H, W) is flat, not across its edges.

    Locally src ≈ a · guide + b over (2r+1)² windows: flat guide regions are averaged, and a
    disparity step near an image edge gets its sharp part on the edge (the fattened band is averaged
    into the background side instead of staying a wrong plateau).
    """
    size = 2 * radius + 1
    mean_i, mean_p = box(guide, size), box(src, size)
    var_i = box(guide * guide, size)  # the same arithmetic as the formulas, in place (fewer fresh maps)
    var_i -= mean_i * mean_i
    var_i += eps
    a = box(guide * src, size)
    a -= mean_i * mean_p
    a /= var_i
    del var_i
    b = mean_p
    b -= a * mean_i
    del mean_i
    out = box(a, size)
    del a
    out *= guide
    out += box(b, size)
    return out


def postprocess(disparity: np.ndarray, cfg: StereoMatchingConfig) -> np.ndarray:
    """Median filter of ``cfg.median_size`` (float32 in, float32 out)."""
    return cv2.medianBlur(disparity, cfg.median_size) if cfg.median_size > 1 else disparity


@dataclass
class Evidence:
    """Per-pixel matching evidence, (H, W) maps on the reference grid.

    disparity: final (px); unmatched: pixels SGBM left invalid (uniqueness or left-right check,
    speckles, range) before hole filling; texture: windowed mean squared epipolar gradient of the
    reference image (grey levels²/px²); residual: :func:`photometric_residual` at the final disparity;
    fill_spread: |above − below| of the two neighbours a filled pixel was chosen from; scale_disagreement:
    |full − half-resolution estimate| (px; zeros when only one scale is matched).
    """

    disparity: np.ndarray
    unmatched: np.ndarray
    texture: np.ndarray
    residual: np.ndarray
    fill_spread: np.ndarray
    scale_disagreement: np.ndarray


EVIDENCE_FEATURES = ("log_disparity", "log_disparity_sq", "unmatched_share", "unmatched_share_sq",
                     "disparity_spread", "log_texture", "log_residual", "log_fill_spread",
                     "log_scale_disagreement", "unmatched_share_wide")
"""Features of the uncertainty model, in the order of ``StereoMatchingConfig.uncertainty_weights``:
log(1 + d) and its square; the share of unmatched pixels in the EVIDENCE_WINDOW neighbourhood and
its square; the standard deviation of the disparity there; log(1 + texture); log(1 + residual);
log(FEATURE_OFFSET_PX + fill spread); log(FEATURE_OFFSET_PX + mean scale disagreement there); the
share of unmatched pixels in the EVIDENCE_WIDE_WINDOW neighbourhood."""

EVIDENCE_WINDOW = 7
"""Neighbourhood (px) of the share, spread and disagreement features."""

EVIDENCE_WIDE_WINDOW = 31
"""Neighbourhood (px) of the wide unmatched share (large holes: big texture-less areas)."""

FEATURE_OFFSET_PX = 0.05
"""Offset inside the logs of px-valued features (they are often 0)."""


def evidence_features(ev: Evidence, padding: "ColumnPadding | None" = None) -> list[np.ndarray]:
    """The :data:`EVIDENCE_FEATURES` of every pixel: a list of (H, W) float32 maps.

    padding: the :class:`ColumnPadding` of the evidence maps (None: unpadded), removed once the window
    filters have run, before the per-pixel terms.
    """
    return list(iter_evidence_features(ev, padding))


def iter_evidence_features(ev: Evidence, padding: "ColumnPadding | None" = None) -> Iterator[np.ndarray]:
    """:func:`evidence_features` one map at a time, each computed when asked for: a consumer that drops
    each map before the next keeps 2–3 maps alive instead of ten (fresh large arrays cost page faults)."""
    k = EVIDENCE_WINDOW
    crop = (padding or ColumnPadding(0, False)).crop
    zero, one, offset = np.float32(0.0), np.float32(1.0), np.float32(FEATURE_OFFSET_PX)
    log_d = _log(one + np.maximum(crop(ev.disparity), zero))  # log(1 + x): numpy's log1p is 6× slower
    yield log_d
    yield log_d * log_d
    del log_d
    share = crop(box(ev.unmatched, k))
    yield share
    yield share * share
    del share
    mean, mean_sq = crop(box(ev.disparity, k)), crop(box(ev.disparity * ev.disparity, k))
    mean_sq -= mean * mean
    del mean
    yield np.sqrt(np.maximum(mean_sq, zero, out=mean_sq), out=mean_sq)  # the disparity spread
    del mean_sq
    yield _log(one + crop(ev.texture))
    yield _log(one + crop(ev.residual))
    yield _log(offset + crop(ev.fill_spread))
    yield _log(offset + crop(box(ev.scale_disagreement, k)))
    yield crop(box(ev.unmatched, EVIDENCE_WIDE_WINDOW))


def _log(x: np.ndarray) -> np.ndarray:
    """Natural log of a float32 map > 0, in place: OpenCV's is vectorised (numpy's float32 log is not on
    every CPU: 5× slower here), within a few float32 ulps of it."""
    return cv2.log(x, dst=x)


def uncertainty_from_features(features: Iterable[np.ndarray], cfg: StereoMatchingConfig) -> np.ndarray:
    """Disparity standard deviation (px) from :func:`evidence_features` (or :func:`iter_evidence_features`)
    → (H, W) float32.

    A log-linear model: σ = exp(bias + Σ wᵢ · featureᵢ) (:data:`EVIDENCE_FEATURES`), clipped to
    [uncertainty_floor, UNCERTAINTY_CAP_PX]. The weights and bias are fitted on tuning pairs by
    ``tools/calibrate_stereo_uncertainty.py``: least squares on log(|error| + CALIBRATION_OFFSET_PX),
    then the bias shifted so that median |error| / σ = GAUSSIAN_MEDIAN_ABS (0.6745, as for a Gaussian).
    """
    log_sigma = None
    for w, f in zip(cfg.uncertainty_weights, features):
        if log_sigma is None:
            log_sigma = np.full(f.shape, cfg.uncertainty_bias, np.float32)
        if w:
            cv2.scaleAdd(f, w, log_sigma, dst=log_sigma)  # one pass per feature
        del f  # an iterator's map is freed before the next is made
    cv2.exp(log_sigma, dst=log_sigma)  # numpy's float32 exp is not vectorised on every CPU (5× slower)
    return np.clip(log_sigma, cfg.uncertainty_floor, UNCERTAINTY_CAP_PX, out=log_sigma)


def uncertainty_from_evidence(ev: Evidence, cfg: StereoMatchingConfig) -> np.ndarray:
    """:func:`uncertainty_from_features` of the :func:`iter_evidence_features` of ``ev``."""
    return uncertainty_from_features(iter_evidence_features(ev), cfg)


@dataclass(frozen=True)
class ColumnPadding:
    """Pad maps left and right before window filters: wrapped around for a 360° ERP (the longitude
    seam has no border, so filters near it see the real neighbours), replicated otherwise."""

    pad: int
    wrap: bool

    def apply(self, x: np.ndarray) -> np.ndarray:
        """(H, W[, C]) → (H, W + 2·pad[, C]) (bool maps come back as bool)."""
        if not self.pad:
            return x
        src = x.view(np.uint8) if x.dtype == np.bool_ else x
        out = cv2.copyMakeBorder(src, 0, 0, self.pad, self.pad, cv2.BORDER_WRAP if self.wrap else cv2.BORDER_REPLICATE)
        return out.view(np.bool_) if x.dtype == np.bool_ else out

    def crop(self, x: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`apply`: a view (no copy) of the unpadded columns."""
        return x[:, self.pad:x.shape[1] - self.pad] if self.pad else x


def rotate_cw(img: np.ndarray) -> np.ndarray:
    """90° clockwise: out[i, j] = img[H − 1 − j, i]; columns become rows, y becomes x' = H − 1 − y."""
    return cv2.rotate(img, cv2.ROTATE_90_CLOCKWISE)


def rotate_ccw(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotate_cw`."""
    return cv2.rotate(img, cv2.ROTATE_90_COUNTERCLOCKWISE)
