"""Bilinear point samples of ERP and cubemap-face maps: the one bilinear sampler of omnivo.

Positions are index coordinates as in :mod:`omnivo.geometry.erp` (integer = pixel centre; u =
column, v = row).  :func:`bilinear_taps` finds, for N positions into an H × W map, the four pixels
each one reads and their weights (:class:`BilinearTaps`, all arrays (N,)); the taps then read any
maps of that size: one map (H, W[, C]) or a batch (B, H, W[, C]) with a map index per position.

- ``interpolate(maps)``: the interpolated values, along u and then along v, in the form
  a + f·(b − a) (``form="lerp"``) or (1 − f)·a + f·b (``form="weights"``);
- ``corners(maps)``, ``weights()`` and ``combine(corners)``: the four pixel values (4, N[, C]),
  their weights (4, N) and their weighted sum, for callers that check the pixels first (validity,
  depth edges) or sum several maps with the same weights.

The three forms agree up to rounding (about one unit in the last place); ``form`` only picks the
rounding, so that each caller (photometric: lerp; flow at the keypoints: weights; depth: combine)
gives bit for bit the numbers it was tuned with.

Edge policy (``H, W ≥ 2``):

- rows: a position needs 0 ≤ v ≤ H − 1 (from the first row's centre to the last one's); v = H − 1
  is read from the last cell, rows H − 2 and H − 1, with fraction 1;
- columns with ``wrap`` (a full-longitude ERP): any finite u, wrapped across the ±180° seam, so
  u in (W − 1, W) and in (−1, 0) read columns W − 1 and 0;
- columns without ``wrap``: 0 ≤ u ≤ W − 1, the last cell as for rows;
- ``outside="invalid"``: a position out of these ranges, or not finite, has ``inside`` False and
  reads pixel (0, 0): mask its result with ``inside``;
- ``outside="clamp"``: a finite position is first clamped into the ranges (cubemap faces: a match
  just off its face reads the border); only a non-finite one is outside.

Whole images warped through fixed lookup maps (ERP → cubemap faces, rectification) are
:class:`omnivo.geometry.resample.ErpSampler`'s job instead: one ``cv2.remap`` of an image padded
across the seam and over the poles, in OpenCV's 1/32-pixel fixed point — fast for millions of
pixels, not for a few thousand float64 samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OUTSIDE_POLICIES = ("invalid", "clamp")
"""What :func:`bilinear_taps` does with a position outside the map (see the module docstring)."""
INTERPOLATION_FORMS = ("lerp", "weights")
"""The rounding forms of :meth:`BilinearTaps.interpolate`."""


@dataclass(frozen=True)
class BilinearTaps:
    """The four pixels (rows v0, v1 and columns u0, u1) and fractions of N bilinear samples.

    rows, cols: pairs of (N,) int64 arrays; fu, fv: (N,) float64 fractions towards u1 and v1
    (0 at u0 / v0, 1 at u1 / v1); inside: (N,) bool (see the module docstring).
    """

    rows: tuple[np.ndarray, np.ndarray]
    cols: tuple[np.ndarray, np.ndarray]
    fu: np.ndarray
    fv: np.ndarray
    inside: np.ndarray

    def corners(self, maps: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """(4, N[, C]) values at (v0, u0), (v0, u1), (v1, u0), (v1, u1) of ``maps`` (H, W[, C]), or of
        ``maps[index]`` for a batch (B, H, W[, C]) with ``index`` (N,) int; the maps' dtype."""
        (v0, v1), (u0, u1) = self.rows, self.cols
        maps = np.asarray(maps)
        lead = 1 if index is None else 2
        if not maps.flags.c_contiguous:
            batch = () if index is None else (index,)
            return np.stack([maps[batch + (v0, u0)], maps[batch + (v0, u1)], maps[batch + (v1, u0)],
                             maps[batch + (v1, u1)]])
        h, w = maps.shape[lead - 1:lead + 1]
        base0, base1 = v0 * w, v1 * w
        if index is not None:
            offset = index * (h * w)
            base0, base1 = base0 + offset, base1 + offset
        flat = np.stack([base0 + u0, base0 + u1, base1 + u0, base1 + u1])     # (4, N) pixel indices
        pixels = maps.reshape((-1,) + maps.shape[lead + 1:])
        return pixels.take(flat, axis=0)                                       # one gather

    def weights(self) -> np.ndarray:
        """(4, N) float64 weights of the corners: (1−fv)(1−fu), (1−fv)·fu, fv·(1−fu), fv·fu."""
        fu, fv = self.fu, self.fv
        return np.stack([(1 - fv) * (1 - fu), (1 - fv) * fu, fv * (1 - fu), fv * fu])

    def combine(self, corners: np.ndarray) -> np.ndarray:
        """Σ weight · corner over the four corners (4, N[, C]) → (N[, C]) float64."""
        w = self.weights()
        return (w.reshape(w.shape + (1,) * (corners.ndim - 2)) * corners).sum(0)

    def interpolate(self, maps: np.ndarray, index: np.ndarray | None = None, form: str = "lerp") -> np.ndarray:
        """Interpolated values (N[, C]) of ``maps`` (as :meth:`corners`), float64 for float32 maps: along
        each row, then between the rows, as a + f·(b − a) (``form="lerp"``) or (1 − f)·a + f·b
        (``form="weights"``)."""
        if form not in INTERPOLATION_FORMS:
            raise ValueError(f"form must be one of {INTERPOLATION_FORMS}, got {form!r}")
        a, b, c, d = self.corners(maps, index)
        shape = self.fu.shape + (1,) * (a.ndim - 1)
        fu, fv = self.fu.reshape(shape), self.fv.reshape(shape)
        if form == "weights":
            return (1 - fv) * ((1 - fu) * a + fu * b) + fv * ((1 - fu) * c + fu * d)
        top = a + fu * (b - a)
        bottom = c + fu * (d - c)
        return top + fv * (bottom - top)


def bilinear_taps(u, v, height: int, width: int, *, wrap: bool = False, outside: str = "invalid") -> BilinearTaps:
    """The bilinear taps of positions u, v (N,) (index coordinates) into an H × W map.

    wrap: u wraps around (a full-longitude ERP); outside: one of :data:`OUTSIDE_POLICIES`.
    Edge policy in the module docstring.
    """
    if outside not in OUTSIDE_POLICIES:
        raise ValueError(f"outside must be one of {OUTSIDE_POLICIES}, got {outside!r}")
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    inside = np.isfinite(u) & np.isfinite(v)
    if outside == "clamp":
        v = np.clip(v, 0, height - 1)
        u = u if wrap else np.clip(u, 0, width - 1)
    else:
        inside &= (v >= 0) & (v <= height - 1)
        if not wrap:
            inside &= (u >= 0) & (u <= width - 1)
    u = np.where(inside, u, 0.0)
    v = np.where(inside, v, 0.0)
    v0 = np.clip(np.floor(v), 0, max(height - 2, 0))
    u0 = np.floor(u) if wrap else np.clip(np.floor(u), 0, max(width - 2, 0))
    fu, fv = u - u0, v - v0
    v0, u0 = v0.astype(np.int64), u0.astype(np.int64)
    if wrap:
        cols = (u0 % width, (u0 + 1) % width)
    else:
        cols = (u0, np.minimum(u0 + 1, width - 1))
    return BilinearTaps((v0, np.minimum(v0 + 1, height - 1)), cols, fu, fv, inside)
