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
2. **Gain normalisation**: the top image's grey levels are scaled to the bottom's mean.
3. **Search range**: a 3-way SGBM at 1/2^``coarse_levels`` resolution over the range of ``min_depth``
   (the largest disparity of that depth over all rows) finds this frame's range (its
   ``coarse_percentile`` + ``coarse_margin``), so a scene without near objects searches fewer disparities.
4. **SGBM** (OpenCV) at full resolution with its left-right consistency check, uniqueness and speckle
   filters; a disparity above that of ``min_depth`` at its row's polar angle θ (the disparity of a
   depth depends on θ) is invalid, as are rows within ``polar_margin_deg`` of a pole.
5. **Hole filling** along each column (epipolar line): background at occlusion edges, interpolation
   elsewhere (:func:`.matching.fill_holes_along_columns`), so the output is dense wherever the
   geometry is defined; then an edge-aware **guided filter** guided by the bottom image.
6. **Two-scale fusion**: low-texture pixels where the full- and half-resolution (8-path) estimates
   disagree take the half-resolution one.
7. **Sub-pixel refinement** by Gauss-Newton steps on the windowed zero-mean SSD against the original
   images (where the cost's curvature allows), then a median filter.
8. **Uncertainty** from the matching evidence (:func:`.matching.uncertainty_from_features`).

The window filters of steps 5–8 run on column-wrapped maps (:class:`.matching.ColumnPadding`), so the
longitude seam has no border.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from ..geometry.erp import fov_radians, is_full_sphere, lat_range, polar_angle_rows
from ..geometry.spherical_stereo import depth_to_disparity
from .base import RigGeometry, StereoMatcher, StereoResult, register, require
from .matching import (ColumnPadding, Evidence, StereoMatchingConfig, box, create_sgbm, epipolar_gradient,
                       evidence_features, fill_holes_along_columns, grey_pair, guided_filter,
                       iter_evidence_features, num_disparities,
                       photometric_residual, postprocess, refine_subpixel, rotate_ccw, rotate_cw,
                       sgbm_disparity, uncertainty_from_features)

RANGE_TOLERANCE_PX = 1.0
"""Disparities up to this much above a row's ``min_depth`` limit are kept (sub-pixel slack)."""

COARSE_BLOCK_SIZE = 3
"""SGBM block at the coarser scales (their pixels are already 2^scale wide)."""

FUSION_MODE = "hh"
"""SGBM variant of the half-resolution fusion pass: full 8-path aggregation (better on low texture, which is
what the fusion is for; 3-way there raises D1 by 2 % and AUSE by 6 % on held-out pairs)."""

RANGE_MODE = "3way"
"""SGBM variant of the range-finding pass (only a percentile of it is used: 3-way gives the same held-out
figures as 8-path, for about half its time)."""

FUSION_SCALE = 1
"""Pyramid scale of the second estimate used on low-texture pixels (half resolution)."""

FUSION_AGREEMENT_PX = 1.0
"""The scales agree when they differ by less than this (full-resolution px)."""

FILTER_PAD = 16
"""Columns added on each side (wrapped for 360° images) before the window filters at full resolution."""


@dataclass(frozen=True)
class SgbmConfig(StereoMatchingConfig):
    """Settings of the ``sgbm`` backend: the shared matcher settings plus the spherical ones."""

    BACKEND = "sgbm"

    polar_margin_deg: float = 1.0
    """Rows closer than this to the zenith or nadir are invalid."""
    seam_pad: int = 16
    """Columns wrapped across the longitude seam on each side (360° images)."""
    pole_pad: int = 8
    """Rows continued over the zenith and, beyond the search range, over the nadir."""
    coarse_levels: int = 2
    """Pyramid levels down of the range-finding pass (0 = always search min_depth's full range)."""
    coarse_percentile: float = 99.5
    """The full-resolution search stops at this percentile of the coarse disparities …"""
    coarse_margin: float = 8.0
    """… plus this margin (full-resolution px), capped by min_depth's range."""
    fusion_texture: float = 10.0
    """Low-texture pixels (windowed mean squared epipolar gradient ≤ this, grey levels²/px²) take the
    half-resolution estimate where the two scales disagree (0 = single scale)."""

    def __post_init__(self):
        super().__post_init__()
        require("sgbm", 0 <= self.polar_margin_deg < 90, "polar_margin_deg", "must be in [0, 90)")
        require("sgbm", self.seam_pad >= 0, "seam_pad", "must be ≥ 0")
        require("sgbm", self.pole_pad >= 0, "pole_pad", "must be ≥ 0")
        require("sgbm", 0 <= self.coarse_levels <= 4, "coarse_levels", "must be in [0, 4]")
        require("sgbm", 50 <= self.coarse_percentile <= 100, "coarse_percentile", "must be in [50, 100]")
        require("sgbm", self.coarse_margin >= 0, "coarse_margin", "must be ≥ 0")
        require("sgbm", self.fusion_texture >= 0, "fusion_texture", "must be ≥ 0")


@lru_cache(maxsize=16)
def _theta_rows(height: int, fov_deg) -> np.ndarray:
    theta = polar_angle_rows(height, fov_deg)
    theta.setflags(write=False)
    return theta


def max_disparity_rows(rig: RigGeometry, min_depth: float) -> np.ndarray:
    """Largest disparity (px) of each ERP row for points at ``min_depth`` or farther: (H,)."""
    theta = _theta_rows(rig.height, rig.fov_deg)
    return depth_to_disparity(min_depth, theta, rig.baseline) * (rig.height / lat_range(rig.fov_deg))


def polar_valid_rows(rig: RigGeometry, margin_deg: float) -> np.ndarray:
    """Rows farther than ``margin_deg`` from both poles: (H,) bool."""
    theta = _theta_rows(rig.height, rig.fov_deg)
    m = math.radians(margin_deg)
    return (theta > m) & (theta < math.pi - m)


@dataclass
class PadRotation:
    """How to build the padded, 90°-clockwise-rotated image from an ERP image: the ERP pixel (u, v)
    lands at rotated (row seam_pad + u, column pad_nadir + H − 1 − v).

    rows: (pad_zenith + H + pad_nadir,) the ERP row of each row of the vertically padded ERP (from the
    top); half_turn: the same shape, bool: rows continued over a pole, read half a turn away
    (longitude + 180°); wrap: columns wrap across the seam (360° images), else they are replicated.
    """

    rows: np.ndarray
    half_turn: np.ndarray
    wrap: bool
    seam_pad: int
    pad_nadir: int

    def apply(self, img: np.ndarray) -> np.ndarray:
        """(H, W) or (H, W, C) image (a dtype OpenCV takes) → rotated padded image (row copies, one
        border and one rotation: much faster than a per-pixel gather)."""
        ext = img[self.rows]
        if self.half_turn.any():
            ext[self.half_turn] = np.roll(ext[self.half_turn], -(img.shape[1] // 2), axis=1)
        border = cv2.BORDER_WRAP if self.wrap else cv2.BORDER_REPLICATE
        return rotate_cw(cv2.copyMakeBorder(ext, 0, 0, self.seam_pad, self.seam_pad, border))

    def crop(self, rotated: np.ndarray, height: int, width: int) -> np.ndarray:
        """Rotated padded map → (H, W) ERP map (inverse of ``apply`` on the unpadded part)."""
        return rotate_ccw(rotated[self.seam_pad:self.seam_pad + width, self.pad_nadir:self.pad_nadir + height])


def pad_rotation(rig: RigGeometry, seam_pad: int, pad_zenith: int, pad_nadir: int) -> PadRotation:
    """:class:`PadRotation` for ``rig``: wrap across the seam (360° images) and continue over a pole
    where the image reaches it and covers 360°; elsewhere the border pixel is replicated."""
    h = rig.height
    full_lon = is_full_sphere(rig.fov_deg)
    _, _, lat0, lat1 = fov_radians(rig.fov_deg)
    v = np.arange(-pad_zenith, h + pad_nadir)  # ERP row of each padded row, before the pole continuation
    half_turn = np.zeros(v.shape, bool)
    if full_lon:
        over_top = (v < 0) & math.isclose(lat0, -math.pi / 2)
        over_bottom = (v >= h) & math.isclose(lat1, math.pi / 2)
        v = np.where(over_top, -1 - v, np.where(over_bottom, 2 * h - 1 - v, v))
        half_turn = over_top | over_bottom
    return PadRotation(rows=np.clip(v, 0, h - 1), half_turn=half_turn, wrap=full_lon, seam_pad=seam_pad,
                       pad_nadir=pad_nadir)


@dataclass
class SgbmLevel:
    """SGBM with a given disparity count on one image size, and its rotation/padding gather table."""

    pad: PadRotation
    matcher: cv2.StereoSGBM
    height: int
    width: int

    def compute(self, grey_t: np.ndarray, grey_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grey pair → (disparity px (H, W) float32, SGBM-valid bool) on the ERP grid."""
        raw = self.matcher.compute(self.pad.apply(grey_b), self.pad.apply(grey_t))
        return sgbm_disparity(self.pad.crop(raw, self.height, self.width))


@dataclass
class ScaleTables:
    """Lookup tables of the rig at one pyramid scale (``scale`` levels down from full resolution).

    ``levels`` maps (scale, disparity count) to an :class:`SgbmLevel`, filled on demand and shared by
    all rigs of a matcher with the same image geometry (an SGBM level does not depend on the baseline,
    which may change from pair to pair); the coarse pass picks the count per frame, a multiple of 16,
    so only a few ever exist.
    """

    scale: int
    rig: RigGeometry
    cfg: SgbmConfig
    max_disp_rows: np.ndarray  # (h, 1) float32: the rows' min_depth limit + RANGE_TOLERANCE_PX
    rows_ok: np.ndarray  # (h,) bool
    columns: ColumnPadding  # for the window filters at this scale
    levels: dict[tuple[int, int], SgbmLevel]

    def level(self, ndisp: int) -> SgbmLevel:
        key = (self.scale, ndisp)
        if key not in self.levels:
            s = 2 ** self.scale
            pad = pad_rotation(self.rig, max(1, self.cfg.seam_pad // s), max(1, self.cfg.pole_pad // s),
                               ndisp + max(1, self.cfg.pole_pad // s))
            self.levels[key] = SgbmLevel(pad, create_sgbm(self.cfg, ndisp), self.rig.height, self.rig.width)
        return self.levels[key]

    def dense(self, grey_t: np.ndarray, grey_b: np.ndarray, ndisp: int, bottom_padded: np.ndarray | None = None):
        """SGBM → per-row range check → hole filling → guided filter, at this scale.

        bottom_padded: ``self.columns.apply(grey_b.astype(np.float32))`` if the caller has it.
        Returns (disparity (h, w) float32 in this scale's px, valid, SGBM-valid, fill spread).
        """
        disp, sgbm_ok = self.level(ndisp).compute(grey_t, grey_b)
        sgbm_ok &= disp <= self.max_disp_rows
        disp, filled, spread = fill_holes_along_columns(disp, sgbm_ok, self.rows_ok)
        valid = (sgbm_ok | filled) & self.rows_ok[:, None]
        disp *= valid  # 0 where invalid (disp is finite and the filling's own copy)
        if self.cfg.guided_radius:
            radius = max(1, self.cfg.guided_radius // 2 ** self.scale)
            cols = self.columns
            if bottom_padded is None:
                bottom_padded = cols.apply(grey_b.astype(np.float32))
            guide = bottom_padded / np.float32(255.0)
            disp = cols.crop(guided_filter(guide, cols.apply(disp), radius, self.cfg.guided_eps))
        return disp, valid, sgbm_ok, spread


def scale_tables(rig: RigGeometry, cfg: SgbmConfig, scale: int, levels: dict) -> ScaleTables:
    """:class:`ScaleTables` of ``rig`` downsampled ``scale`` times by 2 (cv2.pyrDown sizes); ``cfg`` is
    the scale's config, ``levels`` the SGBM level cache shared by rigs of this image geometry."""
    h, w = rig.height, rig.width
    for _ in range(scale):
        h, w = (h + 1) // 2, (w + 1) // 2
    small = RigGeometry(h, w, rig.fov_deg, rig.baseline)
    dmax = max_disparity_rows(small, cfg.min_depth)
    columns = ColumnPadding(max(1, FILTER_PAD // 2 ** scale), is_full_sphere(rig.fov_deg))
    return ScaleTables(scale=scale, rig=small, cfg=cfg,
                       max_disp_rows=(dmax[:, None] + RANGE_TOLERANCE_PX).astype(np.float32),
                       rows_ok=polar_valid_rows(small, cfg.polar_margin_deg), columns=columns, levels=levels)


@dataclass
class SgbmTables:
    """Geometry lookup tables of one rig (cached per (H, W, fov, baseline)): one :class:`ScaleTables`
    per pyramid scale used, and the pixel grids of the sub-pixel refinement."""

    scales: dict[int, ScaleTables]
    map_x: np.ndarray  # (H, W + 2·FILTER_PAD) float32 column index grid of the column-padded images
    map_y: np.ndarray  # same, row index grid


@register("sgbm")
class SgbmMatcher(StereoMatcher):
    """Spherical SGBM on the rotated, seam- and pole-padded pair (see the module docstring)."""

    Config = SgbmConfig

    def __init__(self, config=None):
        super().__init__(config)
        self._levels: dict[tuple, dict] = {}  # (H, W, fov) → SGBM levels shared across baselines

    def build_tables(self, rig: RigGeometry) -> SgbmTables:
        cfg = self.config
        used = {0, cfg.coarse_levels} | ({FUSION_SCALE} if cfg.fusion_texture > 0 else set())
        levels = self._levels.setdefault((rig.height, rig.width, rig.fov_deg), {})
        scales = {k: scale_tables(rig, self._scale_config(k), k, levels) for k in sorted(used)}
        width = rig.width + 2 * scales[0].columns.pad
        x, y = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(rig.height, dtype=np.float32))
        return SgbmTables(scales=scales, map_x=x, map_y=y)

    def _scale_config(self, scale: int) -> SgbmConfig:
        """The SGBM settings at pyramid ``scale``: the config at full resolution, a small block and the
        fusion's or the range pass's variant below (the fusion's where both use one scale)."""
        cfg = self.config
        if scale == 0:
            return cfg
        fusion = cfg.fusion_texture > 0 and scale == FUSION_SCALE
        return replace(cfg, block_size=COARSE_BLOCK_SIZE, mode=FUSION_MODE if fusion else RANGE_MODE)

    def _search_range(self, pyramid: list, tables: SgbmTables) -> float:
        """Largest full-resolution disparity searched (px): min_depth's, or less when the coarse pass finds
        no near point."""
        cfg = self.config
        full = tables.scales[0]
        limit = float(full.max_disp_rows.max())
        if cfg.coarse_levels:
            coarse = tables.scales[cfg.coarse_levels]
            small_t, small_b = pyramid[cfg.coarse_levels]
            d, ok = coarse.level(num_disparities(float(coarse.max_disp_rows.max()))).compute(small_t, small_b)
            ok &= d <= coarse.max_disp_rows
            if ok.any():
                found = float(np.percentile(d[ok], cfg.coarse_percentile)) * 2 ** cfg.coarse_levels
                limit = min(limit, found + cfg.coarse_margin)
        return limit

    def _fuse(self, disp, valid, pyramid, limit, tables, texture):
        """Take the half-resolution estimate where the scales disagree on low-texture pixels; its search
        covers the same range as the full-resolution one (``limit`` px), in half as many disparities.

        Returns (fused disparity, scale disagreement |d_full − d_half| (px)).
        """
        half = tables.scales[FUSION_SCALE]
        d1, v1, _, _ = half.dense(*pyramid[FUSION_SCALE], num_disparities(limit / 2 ** FUSION_SCALE))
        h, w = disp.shape
        up = cv2.resize(d1, (w, h), interpolation=cv2.INTER_LINEAR) * 2 ** FUSION_SCALE
        up_ok = cv2.resize(v1.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
        disagree = np.abs(up - disp)
        disagree *= up_ok & valid  # 0 where either scale is invalid
        take = (disagree >= FUSION_AGREEMENT_PX) & (texture <= self.config.fusion_texture)
        fused = disp.copy()
        np.copyto(fused, up, where=take)
        return fused, disagree

    def match(self, top, bottom, rig, tables: SgbmTables) -> StereoResult:
        disp, valid, evidence = self._match(top, bottom, tables)
        sigma = uncertainty_from_features(iter_evidence_features(evidence, tables.scales[0].columns), self.config)
        del evidence  # its maps are freed before the result's are made
        return StereoResult.from_disparity(disp, sigma, valid, rig.baseline, rig.fov_deg)

    def match_with_features(self, top, bottom, rig, tables: SgbmTables) -> tuple[StereoResult, list[np.ndarray]]:
        """:meth:`match`, also returning the uncertainty model's evidence features, (H, W) maps in
        ``matching.EVIDENCE_FEATURES`` order (used to calibrate the model)."""
        disp, valid, evidence = self._match(top, bottom, tables)
        features = evidence_features(evidence, tables.scales[0].columns)
        sigma = uncertainty_from_features(features, self.config)
        return StereoResult.from_disparity(disp, sigma, valid, rig.baseline, rig.fov_deg), features

    def _match(self, top, bottom, tables: SgbmTables) -> tuple[np.ndarray, np.ndarray, Evidence]:
        """Steps 1–7: (disparity (H, W), valid (H, W), the evidence of step 8 as column-padded maps)."""
        cfg = self.config
        pyramid = [grey_pair(top, bottom, cfg)]
        for _ in range(max(tables.scales)):
            pyramid.append(tuple(cv2.pyrDown(g) for g in pyramid[-1]))
        grey_t, grey_b = pyramid[0]
        limit = self._search_range(pyramid, tables)
        full = tables.scales[0]
        # window filters from here on run on column-padded maps (seam-free), cropped at the end
        cols = full.columns
        bottom_f, top_f = cols.apply(grey_b.astype(np.float32)), cols.apply(grey_t.astype(np.float32))
        disp, valid, sgbm_ok, fill_spread = full.dense(grey_t, grey_b, num_disparities(limit), bottom_f)
        gradient = epipolar_gradient(bottom_f)
        texture = box(np.multiply(gradient, gradient, out=gradient), cfg.refine_window)
        del gradient
        disagree = np.zeros_like(disp)
        if cfg.fusion_texture > 0:
            disp, disagree = self._fuse(disp, valid, pyramid, limit, tables, cols.crop(texture))
        del pyramid, grey_t, grey_b  # fewer maps alive at once: fresh large arrays cost page faults
        disp = cols.apply(disp)
        if cfg.refine_iterations:
            disp = refine_subpixel(bottom_f, top_f, disp, tables.map_x, tables.map_y, cfg)
        disp = postprocess(disp, cfg)
        np.clip(disp, 0.0, full.max_disp_rows, out=disp)
        residual = photometric_residual(bottom_f, top_f, disp, tables.map_x, tables.map_y, cfg.refine_window)
        del bottom_f, top_f
        evidence = Evidence(disparity=disp, unmatched=cols.apply(~sgbm_ok), texture=texture, residual=residual,
                            fill_spread=cols.apply(fill_spread), scale_disagreement=cols.apply(disagree))
        return cols.crop(disp), valid, evidence
