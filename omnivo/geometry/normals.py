"""Surface normals: heading-aligned ↔ camera frame, normals from an ERP depth map.

Normals are unit vectors in the bottom camera frame oriented towards the camera (n · d < 0).
Heading-aligned normal (``shared/CONVENTIONS.md``): n_HA = R_y(λ)ᵀ · n_cam with
R_y(a) = [[cos a, 0, sin a], [0, 1, 0], [−sin a, 0, cos a]].
"""

from __future__ import annotations

import numpy as np

from ._backend import as_float, ns
from .erp import is_full_sphere, lonlat_grid, ray_grid


def heading_rotation(lon):
    """R_y(λ) for longitudes (*) → rotation matrices (*, 3, 3)."""
    xp = ns(lon)
    lon = as_float(lon)
    c, s = xp.cos(lon), xp.sin(lon)
    z, o = 0 * c, 0 * c + 1
    rows = [xp.stack([c, z, s], axis=-1), xp.stack([z, o, z], axis=-1), xp.stack([-s, z, c], axis=-1)]
    return xp.stack(rows, axis=-2)


def cam_to_heading_aligned(normals_cam, lon):
    """Camera-frame normals (*, 3) at pixel longitudes (*) → heading-aligned normals (*, 3)."""
    xp = ns(normals_cam, lon)
    n = as_float(normals_cam)
    c, s = xp.cos(as_float(lon)), xp.sin(as_float(lon))
    x, y, z = xp.unbind(n, axis=-1)
    return xp.stack([c * x - s * z, y, s * x + c * z], axis=-1)


def heading_aligned_to_cam(normals_ha, lon):
    """Heading-aligned normals (*, 3) at pixel longitudes (*) → camera-frame normals (*, 3)."""
    xp = ns(normals_ha, lon)
    n = as_float(normals_ha)
    c, s = xp.cos(as_float(lon)), xp.sin(as_float(lon))
    x, y, z = xp.unbind(n, axis=-1)
    return xp.stack([c * x + s * z, y, -s * x + c * z], axis=-1)


def cam_to_heading_aligned_map(normals_cam: np.ndarray, fov_deg=None) -> np.ndarray:
    """(H, W, 3) camera-frame normal map → heading-aligned normal map (H, W, 3)."""
    h, w = normals_cam.shape[:2]
    lon, _ = lonlat_grid(h, w, fov_deg)
    return cam_to_heading_aligned(normals_cam, lon).astype(normals_cam.dtype)


def heading_aligned_to_cam_map(normals_ha: np.ndarray, fov_deg=None) -> np.ndarray:
    """(H, W, 3) heading-aligned normal map → camera-frame normal map (H, W, 3)."""
    h, w = normals_ha.shape[:2]
    lon, _ = lonlat_grid(h, w, fov_deg)
    return heading_aligned_to_cam(normals_ha, lon).astype(normals_ha.dtype)


def normals_from_depth(depth: np.ndarray, fov_deg=None, max_relative_jump: float = 0.1):
    """Camera-frame normals of an ERP radial depth map by central differences of 3D points.

    depth: (H, W) metres, 0 = invalid.  Columns wrap around for a full sphere.  A pixel is
    invalid when it or a neighbour has no depth or a neighbour's depth differs by more than
    ``max_relative_jump`` (relative): depth discontinuities have no normal.
    Returns ``(normals (H, W, 3) float32, valid (H, W) bool)``; invalid normals are 0.
    """
    r = np.asarray(depth, dtype=np.float64)
    h, w = r.shape
    rays = ray_grid(h, w, fov_deg)
    ok = np.isfinite(r) & (r > 0)
    p = rays * np.where(ok, r, 0.0)[..., None]
    wrap = is_full_sphere(fov_deg)

    def shifted(a, dv, du):
        out = np.roll(a, (-dv, -du), axis=(0, 1))
        return out

    pr, pl = shifted(p, 0, 1), shifted(p, 0, -1)
    pd, pu = shifted(p, 1, 0), shifted(p, -1, 0)
    rr, rl, rd, ru = (shifted(r, 0, 1), shifted(r, 0, -1), shifted(r, 1, 0), shifted(r, -1, 0))
    okn = ok & shifted(ok, 0, 1) & shifted(ok, 0, -1) & shifted(ok, 1, 0) & shifted(ok, -1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        for q in (rr, rl, rd, ru):
            okn &= np.abs(q - r) <= max_relative_jump * r
    okn[0, :] = okn[-1, :] = False
    if not wrap:
        okn[:, 0] = okn[:, -1] = False
    n = np.cross(pr - pl, pd - pu)
    norm = np.linalg.norm(n, axis=-1)
    okn &= norm > 1e-12
    n = n / np.where(norm > 0, norm, 1.0)[..., None]
    flip = np.sum(n * rays, axis=-1) > 0
    n[flip] *= -1
    n[~okn] = 0
    return n.astype(np.float32), okn
