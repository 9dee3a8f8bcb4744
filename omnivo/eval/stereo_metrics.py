"""Stereo accuracy metrics (pure functions on arrays; no I/O).

Per image, on the pixels with valid ground truth (GT disparity finite and > 0):

- Disparity error e = |d − d_gt| (px). A pixel where the backend gives no estimate counts with the
  error of a zero-disparity guess, e = |d_gt|, so sparse output is not rewarded.
- ``mae``, ``rmse``; ``bp1``/``bp2``: share of pixels with e ≥ 1 / ≥ 2 px; ``d1``: share with
  e > 3 px and e > 5 % of d_gt (KITTI D1).
- Depth (m), on pixels where both the estimate and the GT depth are valid and the GT depth is at
  most DEPTH_CAP_M, with the estimate clipped to DEPTH_CAP_M (a near-zero disparity error far away is
  an unbounded depth error; a missing estimate has none, ``coverage`` reports the share of GT pixels
  with an estimate instead): ``depth_mae``, ``depth_rmse``, ``depth_absrel`` = mean |r − r_gt| / r_gt.
- Sparsification (on pixels with an estimate): remove the share f of pixels with the largest
  uncertainty and take the MAE of the rest, S(f), for f = 0, 1/N, …, (N−1)/N
  (:data:`SPARSIFICATION_STEPS` = N). The oracle O(f) removes the largest errors first. Both curves are
  divided by the image's MAE over all its estimated pixels, S(0), so every image's curve starts at 1
  and images of different difficulty weigh the same. ``ause`` = mean over the N steps of
  (S(f) − O(f)) / S(0) (the area between the curves on f ∈ [0, 1), rectangle rule);
  ``sparsification_half`` = S(0.5) / S(0) (≤ 0.5 is the issue's criterion: the 50 % most confident
  pixels have at most half the MAE of all).

Images are weighted equally: :func:`aggregate` averages the per-image figures (a subset with no
pixels in an image, e.g. no low-texture pixel, is left out of that figure's mean).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter

BAD_PIXEL_THRESHOLDS_PX = (1.0, 2.0)
"""BP-1 and BP-2 thresholds: error ≥ this many px."""

D1_ABS_PX = 3.0
"""D1 outlier: error above this many px …"""

D1_REL = 0.05
"""… and above this share of the GT disparity."""

DEPTH_CAP_M = 50.0
"""Depth figures use GT depths up to this and clip estimates to it (as KITTI caps at 80 m)."""

SPARSIFICATION_STEPS = 100
"""Number of removal fractions f = k / N of the sparsification curve."""

LOW_TEXTURE_WINDOW = 9
"""Side (px) of the window of the low-texture test."""

LOW_TEXTURE_STD = 4.0
"""A pixel is low-texture when the grey-level standard deviation (0–255 scale) of the bottom image
in the LOW_TEXTURE_WINDOW × LOW_TEXTURE_WINDOW window around it is below this."""

GREY_WEIGHTS = (0.299, 0.587, 0.114)
"""RGB → grey weights (ITU-R BT.601, as OpenCV)."""


def low_texture_mask(bottom_rgb: np.ndarray, window: int = LOW_TEXTURE_WINDOW,
                     threshold: float = LOW_TEXTURE_STD) -> np.ndarray:
    """Low-texture pixels of the bottom image (H, W, 3) uint8 → (H, W) bool (see module constants)."""
    grey = np.asarray(bottom_rgb, np.float64) @ np.asarray(GREY_WEIGHTS)
    mean = uniform_filter(grey, window, mode="reflect")
    var = uniform_filter(grey * grey, window, mode="reflect") - mean * mean
    return np.sqrt(np.maximum(var, 0.0)) < threshold


def gt_valid_mask(gt_disparity: np.ndarray) -> np.ndarray:
    """Pixels with usable GT disparity: finite and > 0. (H, W) → (H, W) bool."""
    gt = np.asarray(gt_disparity)
    return np.isfinite(gt) & (gt > 0)


def disparity_errors(disparity, valid, gt_disparity, gt_valid) -> np.ndarray:
    """|d − d_gt| on the GT pixels (missing estimate → |d_gt|): (H, W) maps → (M,) errors."""
    gt = np.asarray(gt_disparity, np.float64)[gt_valid]
    d = np.asarray(disparity, np.float64)[gt_valid]
    has = np.asarray(valid, bool)[gt_valid] & np.isfinite(d)
    return np.where(has, np.abs(d - gt), np.abs(gt))


def sparsification_curves(errors, uncertainty, steps: int = SPARSIFICATION_STEPS):
    """Normalised sparsification curve of an uncertainty and the oracle's, each (steps,).

    errors, uncertainty: (M,) for the estimated pixels of one image. Entry k is the MAE of the
    pixels left after removing the ceil(k/steps · M) largest uncertainties (resp. errors; at least one
    pixel is kept), divided by the MAE of all M. Raises ValueError for M = 0; all-zero errors give curves of zeros.
    """
    errors = np.asarray(errors, np.float64)
    m = errors.size
    if m == 0:
        raise ValueError("sparsification needs at least one pixel")
    keep = np.maximum(m - np.ceil(np.arange(steps) / steps * m).astype(np.int64), 1)

    def curve(order):
        csum = np.concatenate([[0.0], np.cumsum(errors[order])])  # ascending key → first kept
        return csum[keep] / keep

    total = errors.mean()
    if total == 0:
        return np.zeros(steps), np.zeros(steps)
    by_unc = np.argsort(np.asarray(uncertainty, np.float64), kind="stable")
    by_err = np.argsort(errors, kind="stable")
    return curve(by_unc) / total, curve(by_err) / total


def ause(errors, uncertainty, steps: int = SPARSIFICATION_STEPS) -> float:
    """Area between the normalised sparsification curve and the oracle's (see the module docstring)."""
    s, o = sparsification_curves(errors, uncertainty, steps)
    return float(np.mean(s - o))


def _disparity_figures(e: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    if e.size == 0:
        return {}
    out = {"mae": float(e.mean()), "rmse": float(math.sqrt(np.mean(e * e)))}
    for t in BAD_PIXEL_THRESHOLDS_PX:
        out[f"bp{t:g}"] = float(np.mean(e >= t))
    out["d1"] = float(np.mean((e > D1_ABS_PX) & (e > D1_REL * gt)))
    return out


def _depth_figures(depth, gt_depth, mask) -> dict[str, float]:
    r, r_gt = np.asarray(depth, np.float64)[mask], np.asarray(gt_depth, np.float64)[mask]
    r = np.minimum(r, DEPTH_CAP_M)
    if r.size == 0:
        return {}
    err = np.abs(r - r_gt)
    return {"depth_mae": float(err.mean()), "depth_rmse": float(math.sqrt(np.mean(err * err))),
            "depth_absrel": float(np.mean(err / r_gt))}


def pair_metrics(disparity, valid, gt_disparity, *, depth=None, gt_depth=None, uncertainty=None,
                 subset=None) -> dict[str, float]:
    """All figures of one image (module docstring); maps are (H, W).

    subset: optional (H, W) bool restricting the evaluated pixels (e.g. :func:`low_texture_mask`).
    depth/gt_depth (m, 0 = invalid) add the depth figures; uncertainty adds ``ause`` and
    ``sparsification_half``. Returns {} when no GT pixel is left. ``pixels`` is the GT pixel count.
    """
    gt_ok = gt_valid_mask(gt_disparity)
    if subset is not None:
        gt_ok &= np.asarray(subset, bool)
    if not gt_ok.any():
        return {}
    valid = np.asarray(valid, bool)
    gt = np.asarray(gt_disparity, np.float64)[gt_ok]
    e = disparity_errors(disparity, valid, gt_disparity, gt_ok)
    out = _disparity_figures(e, gt)
    out["pixels"] = float(gt_ok.sum())
    has = valid[gt_ok]
    out["coverage"] = float(has.mean())
    if depth is not None and gt_depth is not None:
        gd = np.asarray(gt_depth)
        both = gt_ok & valid & np.isfinite(gd) & (gd > 0) & (gd <= DEPTH_CAP_M) & (np.asarray(depth) > 0)
        out.update(_depth_figures(depth, gt_depth, both))
    if uncertainty is not None and has.any():
        u = np.asarray(uncertainty, np.float64)[gt_ok][has]
        s, o = sparsification_curves(e[has], u)
        out["ause"] = float(np.mean(s - o))
        out["sparsification_half"] = float(s[SPARSIFICATION_STEPS // 2])
    return out


def aggregate(per_image: list[dict[str, float]]) -> dict[str, float]:
    """Mean of each figure over the images that have it (each image weighs the same)."""
    keys = sorted({k for m in per_image for k in m})
    out = {}
    for k in keys:
        vals = [m[k] for m in per_image if k in m and math.isfinite(m[k])]
        out[k] = float(np.mean(vals)) if vals else float("nan")
    out["images"] = float(sum(1 for m in per_image if m))
    return out
