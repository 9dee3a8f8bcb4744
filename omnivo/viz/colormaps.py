"""Colour maps for disparity, depth and uncertainty maps: values (H, W) → RGB (H, W, 3) uint8.

Invalid pixels (not finite, outside ``valid``, depth ≤ 0) are black, and every colour map used
here starts well above black and gets strictly lighter (CIE L*) along its range, so black is
never a value and "lighter" always means "more":

============  ===========  ===================================================
map           colour map   lighter means
============  ===========  ===================================================
disparity     plasma       larger disparity (closer)
depth         plasma       closer (the map is linear in inverse depth, like disparity)
uncertainty   inferno      more uncertain (log scale: uncertainties span decades)
============  ===========  ===================================================

A range left as ``None`` is taken from the valid values of the map itself (robust percentiles,
:data:`ROBUST_PERCENTILES`), so a map shows contrast whatever the scene's scale; pass fixed
ranges for colours that mean the same across frames.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from omnivo.errors import InputError

LUT_SIZE = 256
"""Entries of every colour look-up table (8-bit)."""

INVALID_RGB = (0, 0, 0)
"""Colour of invalid pixels."""

COLORMAPS: dict[str, tuple[int, int]] = {
    "plasma": (cv2.COLORMAP_PLASMA, 0),
    "inferno": (cv2.COLORMAP_INFERNO, 40),
}
"""name → (OpenCV colour map, first LUT entry used). Inferno's first 40 entries are near black
(L* < 13), too close to the invalid colour, so they are skipped."""

DISPARITY_CMAP = "plasma"
DEPTH_CMAP = "plasma"
UNCERTAINTY_CMAP = "inferno"

ROBUST_PERCENTILES = (1.0, 99.0)
"""Percentiles of the valid values that set a range left as None."""
MAX_RANGE_SAMPLES = 50_000
"""The percentiles are taken on at most about this many valid values (evenly strided)."""


@lru_cache(maxsize=None)
def colormap_lut(name: str) -> np.ndarray:
    """The colours of colour map ``name`` (a key of :data:`COLORMAPS`), darkest first: (K, 3) uint8 RGB."""
    if name not in COLORMAPS:
        raise InputError(f"unknown colour map {name!r}; known: {', '.join(COLORMAPS)}")
    cv2_map, first = COLORMAPS[name]
    grey = np.arange(LUT_SIZE, dtype=np.uint8)[:, None]
    lut = cv2.applyColorMap(grey, cv2_map)[first:, 0, ::-1]  # OpenCV gives BGR
    lut = np.ascontiguousarray(lut)
    lut.setflags(write=False)
    return lut


def _robust_range(values: np.ndarray) -> tuple[float, float]:
    """Robust (low, high) of values (K,): percentiles of at most :data:`MAX_RANGE_SAMPLES` of them."""
    stride = max(1, values.size // MAX_RANGE_SAMPLES)
    lo, hi = np.percentile(values[::stride], ROBUST_PERCENTILES)
    return float(lo), float(hi)


def colorize(
    values: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: str = DISPARITY_CMAP,
    log_scale: bool = False,
) -> np.ndarray:
    """Map ``values`` (*) to colours (*, 3) uint8 RGB; invalid values → :data:`INVALID_RGB`.

    valid (*) bool: pixels to colour (also required: finite, and > 0 with ``log_scale``).
    vmin, vmax: value range mapped to the darkest and lightest colour (clipped outside);
    None = robust percentiles of the valid values.  log_scale: map log(value) instead.
    """
    values = np.asarray(values, dtype=np.float32)
    ok = np.isfinite(values)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    if log_scale:
        ok &= values > 0
    lut = colormap_lut(cmap)
    if not ok.any():
        out = np.empty(values.shape + (3,), dtype=np.uint8)
        out[...] = INVALID_RGB
        return out
    x = np.where(ok, values, 1.0 if log_scale else 0.0)
    if log_scale:
        x = np.log(x)
    lo, hi = _robust_range(x[ok]) if vmin is None or vmax is None else (0.0, 0.0)
    if vmin is not None:
        lo = float(np.log(vmin)) if log_scale else float(vmin)
    if vmax is not None:
        hi = float(np.log(vmax)) if log_scale else float(vmax)
    top = len(lut) - 1
    if hi > lo:
        index = np.clip((x - lo) * (top / (hi - lo)), 0, top)
        index = np.rint(index, out=index).astype(np.intp)
    else:
        index = np.full(x.shape, round(0.5 * top), dtype=np.intp)
    out = lut.take(index, axis=0)
    out[~ok] = INVALID_RGB
    return out


def colorize_disparity(
    disparity_px: np.ndarray, valid: np.ndarray | None = None, vmax: float | None = None
) -> np.ndarray:
    """Disparity (H, W) px → (H, W, 3) uint8; 0 px is the darkest colour, lighter = closer."""
    return colorize(disparity_px, valid=valid, vmin=0.0, vmax=vmax, cmap=DISPARITY_CMAP)


def colorize_depth(
    depth_m: np.ndarray, min_depth_m: float | None = None, max_depth_m: float | None = None
) -> np.ndarray:
    """Radial depth (H, W) m (0 = invalid) → (H, W, 3) uint8; lighter = closer (linear in 1/depth)."""
    depth_m = np.asarray(depth_m, dtype=np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(depth_m > 0, 1.0 / depth_m, np.nan)
    return colorize(
        inverse,
        vmin=None if max_depth_m is None else 1.0 / max_depth_m,
        vmax=None if min_depth_m is None else 1.0 / min_depth_m,
        cmap=DEPTH_CMAP,
    )


def colorize_uncertainty(
    uncertainty_px: np.ndarray,
    valid: np.ndarray | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
) -> np.ndarray:
    """Disparity uncertainty (H, W) px → (H, W, 3) uint8, log scale; lighter = more uncertain."""
    return colorize(uncertainty_px, valid=valid, vmin=vmin, vmax=vmax, cmap=UNCERTAINTY_CMAP, log_scale=True)
