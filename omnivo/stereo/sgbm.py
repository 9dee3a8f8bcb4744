"""``sgbm``: classical spherical top-bottom stereo on the CPU (the default backend).

Pipeline (on the bottom-referenced ERP grid unless said; shared steps in :mod:`.matching`):

1. **Rotate + pad.** The epipolar lines of a top-bottom ERP pair are image columns and the bottom
   pixel (u, v) matches the top at (u, v + d). Rotating both images 90° clockwise turns columns into
   rows and the ERP row v into the rotated column x' = H − 1 − v, so the match is at x' − d: the
   bottom image is OpenCV's reference "left" image and disparities are positive. The ERP is padded
   first — with wrapped columns across the longitude seam (``seam_pad``, they become rows of the
   rotated image) and, for a full sphere, with the true continuation over each pole (row H − 1 + k
   continues as row H − k at longitude + 180°) — so block windows and aggregation paths near the seam
   and the poles see real neighbours and the nadir side leaves room for the full disparity search.
2. **SGBM** (OpenCV) with its left-right consistency check, uniqueness and speckle filters, over
   [0, max disparity], the max being that of ``min_depth`` over all rows.
3. **Per-row range check**: a disparity above that of ``min_depth`` at its row's polar angle θ
   (the disparity of a depth depends on θ) is invalid, as are rows within ``polar_margin_deg`` of a pole.
4. **Hole filling** along each column (epipolar line) with the background of the nearest valid
   neighbours, so the output is dense wherever the geometry is defined.
5. **Sub-pixel refinement** by Gauss-Newton steps on the zero-mean SSD against the original images,
   then a median filter.
6. **Uncertainty** from the matching evidence (:func:`.matching.uncertainty_from_evidence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry.erp import fov_radians, is_full_sphere, lat_range, polar_angle_rows
from ..geometry.spherical_stereo import depth_to_disparity
from .base import RigGeometry, StereoMatcher, StereoResult, register, require
from .matching import (MatchingConfig, create_sgbm, fill_holes_along_columns, num_disparities, postprocess,
                       refine_subpixel, sgbm_disparity, uncertainty_from_evidence)

RANGE_TOLERANCE_PX = 1.0
"""Disparities up to this much above a row's ``min_depth`` limit are kept (sub-pixel slack)."""


@dataclass(frozen=True)
class SgbmConfig(MatchingConfig):
    """Settings of the ``sgbm`` backend: the shared matcher settings plus the spherical ones."""

    BACKEND = "sgbm"

    polar_margin_deg: float = 1.0
    """Rows closer than this to the zenith or nadir are invalid."""
    seam_pad: int = 16
    """Columns wrapped across the longitude seam on each side (360° images)."""
    pole_pad: int = 8
    """Rows continued over the zenith and, beyond the search range, over the nadir."""

    def __post_init__(self):
        super().__post_init__()
        require("sgbm", 0 <= self.polar_margin_deg < 90, "polar_margin_deg", "must be in [0, 90)")
        require("sgbm", self.seam_pad >= 0, "seam_pad", "must be ≥ 0")
        require("sgbm", self.pole_pad >= 0, "pole_pad", "must be ≥ 0")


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
    """Gather indices that build the padded, 90°-clockwise-rotated image from an ERP image.

    index: (W + 2·seam_pad, pad_zenith + H + pad_nadir) into ``img.reshape(H·W, -1)``; the ERP pixel
    (u, v) lands at rotated (row seam_pad + u, column pad_nadir + H − 1 − v).
    """

    index: np.ndarray
    seam_pad: int
    pad_nadir: int

    def apply(self, img: np.ndarray) -> np.ndarray:
        """(H, W) or (H, W, C) image → rotated padded image."""
        out = img.reshape(img.shape[0] * img.shape[1], -1)[self.index]
        return out[..., 0] if img.ndim == 2 else out

    def crop(self, rotated: np.ndarray, height: int, width: int) -> np.ndarray:
        """Rotated padded map → (H, W) ERP map (inverse of ``apply`` on the unpadded part)."""
        a = rotated[self.seam_pad:self.seam_pad + width, self.pad_nadir:self.pad_nadir + height]
        return np.ascontiguousarray(a[:, ::-1].T)


def pad_rotation(rig: RigGeometry, seam_pad: int, pad_zenith: int, pad_nadir: int) -> PadRotation:
    """:class:`PadRotation` for ``rig``: wrap across the seam (360° images) and continue over a pole
    where the image reaches it and covers 360°; elsewhere the border pixel is replicated."""
    h, w = rig.height, rig.width
    full_lon = is_full_sphere(rig.fov_deg)
    _, _, lat0, lat1 = fov_radians(rig.fov_deg)
    u = np.arange(-seam_pad, w + seam_pad)
    v = np.arange(h - 1 + pad_nadir, -pad_zenith - 1, -1)  # rotated column x' ↔ ERP row
    uu, vv = np.meshgrid(u, v, indexing="ij")
    if full_lon:
        over_top = (vv < 0) & math.isclose(lat0, -math.pi / 2)
        over_bottom = (vv >= h) & math.isclose(lat1, math.pi / 2)
        vv = np.where(over_top, -1 - vv, np.where(over_bottom, 2 * h - 1 - vv, vv))
        uu = np.where(over_top | over_bottom, uu + w // 2, uu) % w
    vv, uu = np.clip(vv, 0, h - 1), np.clip(uu, 0, w - 1)
    return PadRotation(index=(vv * w + uu).astype(np.intp), seam_pad=seam_pad, pad_nadir=pad_nadir)


@dataclass
class SgbmTables:
    """Geometry lookup tables of one rig (cached per (H, W, fov, baseline))."""

    pad: PadRotation
    max_disp_rows: np.ndarray  # (H, 1) float32: row limit incl. RANGE_TOLERANCE_PX
    rows_ok: np.ndarray  # (H,) bool
    map_x: np.ndarray  # (H, W) float32 column index grid
    map_y: np.ndarray  # (H, W) float32 row index grid
    matcher: cv2.StereoSGBM


@register("sgbm")
class SgbmMatcher(StereoMatcher):
    """Spherical SGBM on the rotated, seam- and pole-padded pair (see the module docstring)."""

    Config = SgbmConfig

    def build_tables(self, rig: RigGeometry) -> SgbmTables:
        cfg = self.config
        dmax = max_disparity_rows(rig, cfg.min_depth)
        ndisp = num_disparities(float(dmax.max()))
        x, y = np.meshgrid(np.arange(rig.width, dtype=np.float32), np.arange(rig.height, dtype=np.float32))
        return SgbmTables(
            pad=pad_rotation(rig, cfg.seam_pad, cfg.pole_pad, ndisp + cfg.pole_pad),
            max_disp_rows=(dmax[:, None] + RANGE_TOLERANCE_PX).astype(np.float32),
            rows_ok=polar_valid_rows(rig, cfg.polar_margin_deg), map_x=x, map_y=y,
            matcher=create_sgbm(cfg, ndisp))

    def match(self, top, bottom, rig, tables: SgbmTables) -> StereoResult:
        cfg = self.config
        grey_t = cv2.cvtColor(top, cv2.COLOR_RGB2GRAY)
        grey_b = cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY)
        raw = tables.matcher.compute(tables.pad.apply(grey_b), tables.pad.apply(grey_t))
        disp, valid = sgbm_disparity(tables.pad.crop(raw, rig.height, rig.width))
        valid &= disp <= tables.max_disp_rows
        disp, filled, fill_spread = fill_holes_along_columns(disp, valid, tables.rows_ok)
        valid = (valid | filled) & tables.rows_ok[:, None]
        disp = np.where(valid, disp, 0.0).astype(np.float32)
        refinement = None
        if cfg.refine_iterations:
            refinement = refine_subpixel(grey_b.astype(np.float32), grey_t.astype(np.float32), disp,
                                         tables.map_x, tables.map_y, cfg)
            disp = refinement.disparity
        disp = np.clip(postprocess(disp, cfg), 0.0, tables.max_disp_rows)
        sigma = uncertainty_from_evidence(disp, refinement, fill_spread, cfg)
        return StereoResult.from_disparity(disp, sigma, valid, rig.baseline, rig.fov_deg)
