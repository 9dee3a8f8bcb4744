"""Resampling ERP images at arbitrary index coordinates with ``cv2.remap``, seam- and pole-aware.

An ERP image is first padded with ``ERP_PAD`` pixels on every side whose content is what the
sphere really has there:

- columns: wrapped around (longitude seam) when the image covers 360° of longitude, else the
  edge column replicated;
- rows above the top edge of a full sphere: the rows below the north pole seen half a turn away
  (row −1−i at column u is row i at column u + W/2), and likewise below the bottom edge; rows
  of a partial field of view replicate the edge row.

Bilinear (or bicubic) sampling of the padded image is then correct across the seam and the
poles.  Sample positions outside a partial field of view give 0 and are flagged invalid.
Index coordinates follow ``erp.py`` (integer = pixel centre), as ``cv2.remap`` expects.  Float64
point samples at arbitrary positions (keypoints, rays, warped pixels) are :mod:`omnivo.geometry.bilinear`.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .erp import fov_radians, is_full_sphere

ERP_PAD = 4
"""Pixels of wrapped / pole / replicated border added around an ERP image before remapping
(bilinear needs 1, bicubic 2, Lanczos 4)."""

CV_MAX_SIDE = 32767
"""``cv2.remap`` asserts every side of its source and destination is below SHRT_MAX."""

REMAP_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)
"""Image dtypes ``cv2.remap`` accepts."""

_OUTSIDE = -64.0
"""Map coordinate far enough outside the padded image that every interpolation reads the 0 border."""


@lru_cache(maxsize=8)
def index_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y): the column and row index of every pixel, each (H, W) float32, read-only and cached per
    size (the identity maps of ``cv2.remap``, to which a warp adds its offsets)."""
    x, y = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def _half_turn(rows: np.ndarray) -> np.ndarray:
    """rows: (n, W[, C]) of a full-longitude ERP → the same rows rotated by 180° of longitude.

    Output column u holds input position u + W/2 (an average of two columns for odd W).
    """
    w = rows.shape[1]
    if w % 2 == 0:
        return np.roll(rows, -(w // 2), axis=1)
    a = np.roll(rows, -(w // 2), axis=1).astype(np.float64)
    b = np.roll(rows, -(w // 2 + 1), axis=1).astype(np.float64)
    mid = 0.5 * (a + b)
    if np.issubdtype(rows.dtype, np.integer):
        mid = np.rint(mid)
    return mid.astype(rows.dtype)


def pad_erp(img: np.ndarray, pad: int = ERP_PAD, fov_deg=None) -> np.ndarray:
    """Pad an ERP image by ``pad`` pixels on every side with its true spherical neighbourhood.

    img: (H, W[, C]).  Returns (H + 2·pad, W + 2·pad[, C]); original pixel (u, v) lands at
    (u + pad, v + pad).  See the module docstring for what the border holds.
    """
    img = np.asarray(img)
    h, w = img.shape[:2]
    if pad > min(h, w):
        raise ValueError(f"pad {pad} larger than the ERP image {h}x{w}")
    full_lon = is_full_sphere(fov_deg)
    _, _, lat0, lat1 = fov_radians(fov_deg)
    out = np.empty((h + 2 * pad, w + 2 * pad) + img.shape[2:], img.dtype)
    out[pad:pad + h, pad:pad + w] = img
    north = full_lon and lat0 == -np.pi / 2
    south = full_lon and lat1 == np.pi / 2
    out[:pad, pad:pad + w] = _half_turn(img[:pad])[::-1] if north else img[:1]
    out[pad + h:, pad:pad + w] = _half_turn(img[h - pad:][::-1]) if south else img[h - 1:]
    if full_lon:
        out[:, :pad] = out[:, w:w + pad]
        out[:, pad + w:] = out[:, pad:2 * pad]
    else:
        out[:, :pad] = out[:, pad:pad + 1]
        out[:, pad + w:] = out[:, pad + w - 1:pad + w]
    return out


def remap(img: np.ndarray, map1: np.ndarray, map2: np.ndarray, interpolation: int = cv2.INTER_LINEAR,
          border_mode: int = cv2.BORDER_CONSTANT) -> np.ndarray:
    """``cv2.remap`` that keeps a trailing channel axis of size 1 and checks the dtype.

    img: (h, w[, C]) of a dtype in ``REMAP_DTYPES``; map1, map2: float32 (H', W') x and y index
    coordinates into img, or OpenCV's fixed-point pair from ``cv2.convertMaps``.
    Returns (H', W'[, C]); outside positions read 0 with BORDER_CONSTANT.
    """
    img = np.asarray(img)
    if img.dtype.type not in REMAP_DTYPES:
        raise ValueError(f"image dtype {img.dtype} not supported by cv2.remap; use one of "
                         f"{[np.dtype(t).name for t in REMAP_DTYPES]}")
    if np.may_share_memory(map1, map2):
        map2 = map2.copy()   # cv2.remap (OpenCV 5.1) misreads the tail when both maps alias
    out = cv2.remap(np.ascontiguousarray(img), map1, map2, interpolation, borderMode=border_mode,
                    borderValue=0)
    return out.reshape(map2.shape[:2] + img.shape[2:])


class RemapMaps:
    """Precomputed ``cv2.remap`` lookup: float32 index maps and their fixed-point version.

    map_x, map_y: (H', W') index coordinates.  With ``fixed_point`` (default) every
    interpolation but nearest uses OpenCV's fixed-point maps (positions rounded to 1/32 pixel,
    several times faster); nearest, or ``fixed_point=False``, uses the float32 maps.
    """

    def __init__(self, map_x, map_y, fixed_point: bool = True):
        self.map_x = np.ascontiguousarray(map_x, dtype=np.float32)
        self.map_y = np.ascontiguousarray(map_y, dtype=np.float32)
        self.fixed = cv2.convertMaps(self.map_x, self.map_y, cv2.CV_16SC2) if fixed_point else None

    def __call__(self, img: np.ndarray, interpolation: int = cv2.INTER_LINEAR,
                 border_mode: int = cv2.BORDER_CONSTANT) -> np.ndarray:
        """img (h, w[, C]) → samples (H', W'[, C]) (see ``remap``)."""
        if self.fixed is None or interpolation == cv2.INTER_NEAREST:
            return remap(img, self.map_x, self.map_y, interpolation, border_mode)
        return remap(img, *self.fixed, interpolation, border_mode)


def _layout_2d(shape: tuple[int, ...]) -> tuple[int, int]:
    """Shape (*) of sample positions → the 2D (rows, cols) layout handed to ``cv2.remap``."""
    if len(shape) == 0:
        rows, cols = 1, 1
    elif len(shape) == 1:
        rows, cols = 1, shape[0]
    else:
        rows, cols = int(np.prod(shape[:-1])), shape[-1]
    if rows >= CV_MAX_SIDE or cols >= CV_MAX_SIDE:
        raise ValueError(f"{shape} sample positions do not fit cv2.remap's {CV_MAX_SIDE} pixel limit")
    return rows, cols


class ErpSampler:
    """Precomputed lookup that samples an H×W ERP image at fixed index coordinates (u, v).

    u, v: (*) index coordinates into the ERP image (``erp.ray_to_pixel`` output).  For a
    full-longitude image u wraps around; positions outside a partial field of view are invalid
    and sample 0.  ``sampler(img)`` costs one padding copy and one ``cv2.remap``.

    Attributes: ``shape`` (*), ``valid`` (*) bool, ``maps`` (RemapMaps into the padded image,
    2D layout for cv2; ``fixed_point`` as in RemapMaps).
    """

    def __init__(self, height: int, width: int, u, v, fov_deg=None, fixed_point: bool = True):
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        u, v = np.broadcast_arrays(u, v)
        self.height, self.width, self.fov_deg = int(height), int(width), fov_deg
        self.shape = u.shape
        if is_full_sphere(fov_deg):
            u = np.mod(u + 0.5, width) - 0.5
            in_u = np.isfinite(u)
        else:
            in_u = (u >= -0.5) & (u <= width - 0.5)
        self.valid = in_u & (v >= -0.5) & (v <= height - 0.5)
        layout = _layout_2d(self.shape)
        self.maps = RemapMaps(np.where(self.valid, u + ERP_PAD, _OUTSIDE).reshape(layout),
                              np.where(self.valid, v + ERP_PAD, _OUTSIDE).reshape(layout), fixed_point)

    def __call__(self, img: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """img: (H, W[, C]) → samples (*shape[, C]) of img's dtype; invalid positions are 0."""
        img = np.asarray(img)
        if img.shape[:2] != (self.height, self.width):
            raise ValueError(f"ERP image of shape {img.shape} does not match the sampler's "
                             f"{self.height}x{self.width}")
        out = self.maps(pad_erp(img, ERP_PAD, self.fov_deg), interpolation)
        return out.reshape(self.shape + img.shape[2:])
