"""Lift matched rays to 3D with a frame's stereo depth, with per-point covariances and the filter.

A ray's depth r is read bilinearly from the ERP depth map (rejected when its four neighbours are
not all valid or straddle a depth discontinuity).  The depth standard deviation comes from the
disparity uncertainty σ_d (px) through the stereo geometry, σ_r = |∂r/∂d| · σ_d, and the point's
covariance is

    Σ = σ_r² · r̂r̂ᵀ + σ_⊥² · (I − r̂r̂ᵀ),    σ_⊥ = r · σ_match · (lat_range / H)

(long along the viewing ray, thin across it).  The uncertainty filter of the paper drops points
with σ_r above ``max_depth_sigma_m`` or σ_r / r above ``max_relative_depth_sigma`` (keeping at
least the ``min_kept`` most certain ones); with ``filter: false`` (the ablation) only invalid and
out-of-range depths are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnivo.geometry.bilinear import bilinear_taps
from omnivo.geometry.erp import is_full_sphere, lat_range, ray_to_lonlat, ray_to_pixel
from omnivo.geometry.spherical_stereo import ddepth_ddisparity, depth_to_disparity
from .config import LiftingConfig

MAX_INCIDENCE_DEG = 80.0
"""A surface seen more obliquely than this is treated as a depth edge: four depth neighbours whose
spread exceeds ``tan(80°) · pixel angle`` of their minimum straddle an edge."""


@dataclass
class LiftedPoints:
    """3D points of rays in one camera frame.

    points: (N, 3); covariances: (N, 3, 3); depth, depth_sigma: (N,) m; valid: (N,) bool
    (usable for alignment).  ``invalid``: rays with no usable depth (no stereo, an edge, out of
    range); ``filtered``: valid depth dropped by the uncertainty filter.
    """

    points: np.ndarray
    covariances: np.ndarray
    depth: np.ndarray
    depth_sigma: np.ndarray
    valid: np.ndarray
    invalid: int
    filtered: int


def sample_depth(rays: np.ndarray, depth: np.ndarray, sigma: np.ndarray, fov_deg=None,
                 baseline: float | None = None, noise_sigmas: float = 0.0, min_sigma: float = 0.0):
    """Bilinear depth and disparity σ of an ERP map at rays (:mod:`omnivo.geometry.bilinear`, the
    weighted-sum form; u wraps around a full sphere).

    rays: (N, 3); depth: (H, W) m (0 = invalid); sigma: (H, W) px, floored at ``min_sigma`` where read.
    Returns (depth (N,), sigma (N,), ok (N,) bool); ``ok`` False where a neighbour is invalid or
    the neighbours straddle a depth discontinuity: their spread exceeds what a surface at
    ``MAX_INCIDENCE_DEG`` gives, plus ``noise_sigmas`` times the relative depth σ (σ_r / r, from σ_d
    with ``baseline``) that stereo noise alone puts between neighbours (far points: a 0.1 px disparity
    noise at 1 px disparity is 10 % of the depth).
    """
    h, w = depth.shape
    u, v = ray_to_pixel(rays, w, h, fov_deg)
    taps = bilinear_taps(u, v, h, w, wrap=is_full_sphere(fov_deg))
    d = taps.corners(depth)
    s = np.maximum(taps.corners(sigma), min_sigma)
    ok = taps.inside & (d > 0).all(0) & np.isfinite(d).all(0) & np.isfinite(s).all(0)
    d_min = np.where(ok, d.min(0), 1.0)
    r = taps.combine(np.where(ok, d, 0.0))
    sig = taps.combine(np.where(ok, s, 0.0))
    allowed = math.tan(math.radians(MAX_INCIDENCE_DEG)) * lat_range(fov_deg) / h
    if baseline is not None and noise_sigmas > 0:
        rel = depth_sigma(rays, np.where(ok, r, 1.0), sig, baseline, h, fov_deg) / np.where(ok, r, 1.0)
        allowed = allowed + noise_sigmas * np.where(np.isfinite(rel), rel, 0.0)
    ok &= (d.max(0) - d_min) <= allowed * d_min
    return np.where(ok, r, 0.0), np.where(ok, sig, 0.0), ok


def depth_sigma(rays: np.ndarray, depth: np.ndarray, disparity_sigma_px: np.ndarray, baseline: float,
                erp_height: int, fov_deg=None) -> np.ndarray:
    """σ_r = |∂r/∂d| · σ_d for radial depths (N,) along rays (N, 3) → (N,) metres."""
    _, lat = ray_to_lonlat(rays)
    theta = np.pi / 2 - lat
    d = depth_to_disparity(depth, theta, baseline)
    px = lat_range(fov_deg) / erp_height
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.abs(ddepth_ddisparity(d, theta, baseline)) * px
    return np.where(np.isfinite(g), g * disparity_sigma_px, np.inf)


def direction_sigma(cfg: LiftingConfig, erp_height: int, fov_deg=None) -> float:
    """The σ (rad) of a matched ray's direction: ``cfg.match_sigma_px`` pixels of an ERP map
    ``erp_height`` rows high (σ_⊥ = r · this)."""
    return cfg.match_sigma_px * lat_range(fov_deg) / erp_height


def ray_covariances(rays: np.ndarray, sigma_along: np.ndarray, sigma_across: np.ndarray) -> np.ndarray:
    """Covariances (N, 3, 3) with σ_along on the unit rays (N, 3) and σ_across (N,) perpendicular."""
    rr = rays[:, :, None] * rays[:, None, :]
    a = (sigma_along ** 2)[:, None, None]
    c = (sigma_across ** 2)[:, None, None]
    return a * rr + c * (np.eye(3) - rr)


def lift(rays: np.ndarray, depth: np.ndarray, disparity_sigma: np.ndarray, rig,
         cfg: LiftingConfig = LiftingConfig()) -> LiftedPoints:
    """Lift unit rays (N, 3) with an ERP depth map (H, W) and its disparity σ map (H, W) px.

    rig: the :class:`~omnivo.geometry.rig.Rig` (its ``baseline`` and ``fov_deg``)."""
    rays = np.asarray(rays, dtype=np.float64)
    baseline, fov_deg = rig.baseline, rig.fov_deg
    r, s_d, ok = sample_depth(rays, depth, disparity_sigma, fov_deg, baseline, cfg.edge_noise_sigmas,
                              cfg.min_disparity_sigma_px)
    ok &= (r >= cfg.min_depth_m) & (r <= cfg.max_depth_m)
    s_d = np.maximum(s_d, cfg.min_disparity_sigma_px)
    s_r = np.where(ok, depth_sigma(rays, np.where(ok, r, 1.0), s_d, baseline, depth.shape[0], fov_deg), np.inf)
    ok &= np.isfinite(s_r)
    keep = ok.copy()
    if cfg.filter:
        keep &= (s_r <= cfg.max_depth_sigma_m) & (s_r <= cfg.max_relative_depth_sigma * r)
        if keep.sum() < cfg.min_kept:
            rel = np.where(ok, s_r / np.where(ok, r, 1.0), np.inf)
            best = np.argsort(rel)[:cfg.min_kept]
            keep[best[np.isfinite(rel[best])]] = True
    across = r * direction_sigma(cfg, depth.shape[0], fov_deg)
    cov = ray_covariances(rays, np.where(ok, s_r, 1.0), np.where(ok, across, 1.0))
    return LiftedPoints(rays * r[:, None], cov, r, s_r, keep, invalid=int((~ok).sum()),
                        filtered=int((ok & ~keep).sum()))
