"""``cubemap``: pinhole SGBM on the four side faces of a cubemap (the paper's baseline).

What a user with a perspective stereo method would do with a top-bottom ERP rig: project both
images to cubemap faces and run pinhole stereo on each face pair. For a side face (front, right,
back, left) the face y axis is the camera's y axis, so the top face camera sits at (0, −B, 0) in
the bottom face frame: a vertical-baseline pinhole pair whose bottom pixel (x, y) sees a point at
depth Z along the face axis in the top face at (x, y + f·B/Z) — columns are the epipolar lines,
exactly as for the ERP, and the same matcher (:mod:`.matching`: gain normalisation, rotated SGBM,
hole filling, guided filter, Gauss-Newton refinement, median, evidence-based uncertainty) applies
(the ``sgbm`` backend's coarse range search and two-scale fusion are spherical-only). The face
canvases are extended below the face by the search range (and around by ``context_pad``) so that
pixels near the face's bottom edge can be matched and blocks at the face edges see real neighbours.

Pinhole disparity d → depth along the face axis Z = f·B/d → radial depth r = Z·|(a, b, 1)| with
(a, b) the normalised face coordinates → each ERP pixel reads the inverse radial depth of the side
face nearest in longitude (bilinear, only from valid face pixels) → spherical disparity px with
``depth_to_disparity_px``. The up and down faces have the baseline along their optical axis (the
epipole is the face centre): no pinhole stereo is possible there, so ERP pixels outside the side
faces (near the poles; how much depends on ``face_fov_deg``) are invalid.

Uncertainty: the pinhole disparity uncertainty of the shared evidence model, propagated to
spherical disparity px to first order (σ_sph = |∂d_sph/∂r| · r/d · σ_pin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry.cubemap import CubemapConfig, face_pixel_to_ray, ray_to_face_pixel
from ..geometry.erp import ray_grid, ray_to_pixel
from ..geometry.resample import ErpSampler
from ..geometry.spherical_stereo import ddepth_ddisparity_px, depth_to_disparity_px
from .base import RigGeometry, StereoMatcher, StereoResult, register, require
from .matching import (Evidence, StereoMatchingConfig, box, create_sgbm, epipolar_gradient, fill_holes_along_columns,
                       grey_pair, guided_filter, num_disparities, photometric_residual, postprocess,
                       refine_subpixel, rotate_ccw, rotate_cw, sgbm_disparity, uncertainty_from_evidence)

SIDE_FACES = (0, 1, 2, 3)
"""Cubemap face indices used for stereo: front, right, back, left (``geometry.cubemap.FACE_NAMES``)."""

FACE_LONGITUDE_STEP = math.pi / 2
"""Side face k looks at longitude k · 90° (front 0, right +90°, back 180°, left −90°)."""

VALID_WEIGHT = 0.999
"""An ERP pixel is valid only if (almost) all of its bilinear face taps are valid."""


@dataclass(frozen=True)
class CubemapStereoConfig(StereoMatchingConfig):
    """Settings of the ``cubemap`` backend: the shared matcher settings plus the face layout."""

    BACKEND = "cubemap"

    face_fov_deg: float = 90.0
    """Field of view of each face (90° = the plain cubemap of the paper's comparison)."""
    face_size: int | None = None
    """Face side (px); None: the ERP's equatorial resolution at the face centre, W·tan(fov/2)/π."""
    context_pad: int = 8
    """Extra face pixels rendered around each face (block and aggregation context)."""

    def __post_init__(self):
        super().__post_init__()
        require("cubemap", 90.0 <= self.face_fov_deg < 170.0, "face_fov_deg", "must be in [90, 170)")
        require("cubemap", self.face_size is None or self.face_size >= 16, "face_size", "must be ≥ 16")
        require("cubemap", self.context_pad >= 0, "context_pad", "must be ≥ 0")


@dataclass
class CubemapTables:
    """Lookup tables of one rig (cached per (H, W, fov, baseline))."""

    face: CubemapConfig
    sampler: ErpSampler  # ERP → rotated face canvases (4, Wc, Hc)
    crop: tuple[slice, slice]  # face area within an (unrotated) canvas (Hc, Wc)
    map_x: np.ndarray  # (N, N) float32: face pixel x in the canvas
    map_y: np.ndarray  # (N, N) float32: face pixel y in the canvas
    ray_norm: np.ndarray  # (N, N): |(a, b, 1)|, radial depth = Z · ray_norm
    max_disp: np.ndarray  # (N, N): pinhole disparity of min_depth (+ tolerance)
    erp_map_x: np.ndarray  # (H, W) float32 into the face atlas
    erp_map_y: np.ndarray
    erp_inside: np.ndarray  # (H, W) bool: the ERP pixel lies in its side face
    matcher: cv2.StereoSGBM


def _side_face_of_longitude(rays: np.ndarray) -> np.ndarray:
    """Index (*) of the side face nearest in longitude to each ray (*, 3)."""
    lon = np.arctan2(rays[..., 0], rays[..., 2])
    return np.mod(np.rint(lon / FACE_LONGITUDE_STEP), len(SIDE_FACES)).astype(np.int64)


@register("cubemap")
class CubemapMatcher(StereoMatcher):
    """Pinhole SGBM on four side faces, mapped back to the ERP grid (see the module docstring)."""

    Config = CubemapStereoConfig

    def _face_config(self, rig: RigGeometry) -> CubemapConfig:
        cfg = self.config
        n = cfg.face_size or int(math.ceil(rig.width * math.tan(math.radians(cfg.face_fov_deg) / 2) / math.pi))
        return CubemapConfig(face_size=n, fov_deg=cfg.face_fov_deg)

    def build_tables(self, rig: RigGeometry) -> CubemapTables:
        cfg = self.config
        face = self._face_config(rig)
        n, f, c, p = face.face_size, face.focal, face.center, cfg.context_pad
        grid = np.arange(n, dtype=np.float64)
        a, b = np.meshgrid((grid - c) / f, (grid - c) / f)
        ray_norm = np.sqrt(a * a + b * b + 1.0)
        max_disp = f * rig.baseline * ray_norm / cfg.min_depth
        ndisp = num_disparities(float(max_disp.max()))
        # canvas: the face plus p pixels around and the search range below
        xs = np.arange(-p, n + p, dtype=np.float64)
        ys = np.arange(-p, n + p + ndisp, dtype=np.float64)
        cx, cy = np.meshgrid(xs, ys)
        faces = np.asarray(SIDE_FACES)[:, None, None]
        rays = face_pixel_to_ray(faces, cx[None], cy[None], face)  # (4, Hc, Wc, 3)
        u, v = ray_to_pixel(rays, rig.width, rig.height, rig.fov_deg)
        u_rot = np.stack([rotate_cw(np.ascontiguousarray(x)) for x in u.astype(np.float32)])
        v_rot = np.stack([rotate_cw(np.ascontiguousarray(x)) for x in v.astype(np.float32)])
        sampler = ErpSampler(rig.height, rig.width, u_rot, v_rot, rig.fov_deg)
        fx, fy = np.meshgrid(grid + p, grid + p)
        erp_rays = ray_grid(rig.height, rig.width, rig.fov_deg)
        side = _side_face_of_longitude(erp_rays)
        _, ex, ey, inside = ray_to_face_pixel(erp_rays, face, face=np.asarray(SIDE_FACES)[side])
        # the atlas stacks the four faces vertically, each with a 1-px replicated border
        return CubemapTables(
            face=face, sampler=sampler, crop=(slice(p, p + n), slice(p, p + n)),
            map_x=fx.astype(np.float32), map_y=fy.astype(np.float32), ray_norm=ray_norm,
            max_disp=(max_disp + 1.0).astype(np.float32),
            erp_map_x=np.where(inside, ex + 1, 0).astype(np.float32),
            erp_map_y=np.where(inside, ey + 1 + side * (n + 2), 0).astype(np.float32),
            erp_inside=inside, matcher=create_sgbm(cfg, ndisp))

    def _match_face(self, rot_b: np.ndarray, rot_t: np.ndarray, tables: CubemapTables):
        """One rotated face pair → (pinhole disparity (N, N), valid, σ_pin) on the face proper."""
        cfg = self.config
        disp, sgbm_ok = sgbm_disparity(rotate_ccw(tables.matcher.compute(rot_b, rot_t)))
        bottom = rotate_ccw(rot_b)[tables.crop].astype(np.float32)
        top = rotate_ccw(rot_t).astype(np.float32)
        disp, sgbm_ok = disp[tables.crop], sgbm_ok[tables.crop] & (disp[tables.crop] <= tables.max_disp)
        disp, filled, spread = fill_holes_along_columns(disp, sgbm_ok)
        valid = sgbm_ok | filled
        if cfg.guided_radius:
            disp = guided_filter(bottom / 255.0, disp, cfg.guided_radius, cfg.guided_eps)
        if cfg.refine_iterations:
            disp = refine_subpixel(bottom, top, disp, tables.map_x, tables.map_y, cfg)
        disp = np.clip(postprocess(disp, cfg), 0.0, tables.max_disp)
        evidence = Evidence(
            disparity=disp, unmatched=~sgbm_ok, texture=box(epipolar_gradient(bottom) ** 2, cfg.refine_window),
            residual=photometric_residual(bottom, top, disp, tables.map_x, tables.map_y, cfg.refine_window),
            fill_spread=spread, scale_disagreement=np.zeros_like(disp))
        return disp, valid & (disp > 0), uncertainty_from_evidence(evidence, cfg)

    def _to_erp(self, faces: np.ndarray, tables: CubemapTables) -> np.ndarray:
        """(4, N, N[, C]) float32 face maps → (H, W[, C]) ERP maps (bilinear)."""
        atlas = np.concatenate([cv2.copyMakeBorder(x, 1, 1, 1, 1, cv2.BORDER_REPLICATE) for x in faces])
        return cv2.remap(atlas, tables.erp_map_x, tables.erp_map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)

    def match(self, top, bottom, rig, tables: CubemapTables) -> StereoResult:
        grey_t, grey_b = (tables.sampler(g) for g in grey_pair(top, bottom, self.config))
        f = tables.face.focal
        inv_depth, weight, sigma_pin_rel = [], [], []
        for rb, rt in zip(grey_b, grey_t):
            d, ok, sigma = self._match_face(rb, rt, tables)
            z = f * rig.baseline / np.where(ok, d, 1.0)
            inv_depth.append(np.where(ok, 1.0 / (z * tables.ray_norm), 0.0).astype(np.float32))
            weight.append(ok.astype(np.float32))
            sigma_pin_rel.append(np.where(ok, sigma / np.where(ok, d, 1.0), 0.0).astype(np.float32))
        stacked = np.stack([np.stack(inv_depth), np.stack(weight), np.stack(sigma_pin_rel)], axis=-1)
        erp = self._to_erp(stacked, tables)
        w = erp[..., 1]
        ok = tables.erp_inside & (w >= VALID_WEIGHT) & (erp[..., 0] > 0)
        depth = np.where(ok, 1.0 / np.where(ok, erp[..., 0], 1.0), 0.0)
        disp = depth_to_disparity_px(depth, rig.baseline, rig.fov_deg)
        # σ_r = r · σ_pin / d_pin; σ_sph = σ_r / |∂r/∂d_sph|
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = depth * erp[..., 2] / np.abs(ddepth_ddisparity_px(disp, rig.baseline, rig.fov_deg))
        ok &= np.isfinite(sigma)
        return StereoResult.from_disparity(disp, np.where(ok, sigma, 0.0), ok, rig.baseline, rig.fov_deg)
