"""Top-bottom spherical stereo: disparity ↔ radial depth, 3D points, warping grids.

Conventions (``shared/CONVENTIONS.md``): the BOTTOM camera is the reference; the top camera
centre is at (0, −B, 0) in the bottom frame.  Disparity d = θ_bottom − θ_top ≥ 0 (radians),
in pixels d_px = d · H / lat_range.  The bottom pixel (u, v) sees the same point as the top
image at (u, v + d_px).

    r = B · (sin θ / tan d − cos θ)        d = atan2(sin θ, r / B + cos θ)

Scalar functions accept numpy arrays or torch tensors; the ``*_px`` map functions take
(…, H, W) maps and the image's field of view.
"""

from __future__ import annotations

import numpy as np

from ._backend import as_float, ns
from .erp import lat_range, polar_angle_rows, ray_grid


def disparity_to_depth(disparity, theta, baseline: float):
    """Spherical disparity (rad) at bottom polar angle θ (rad) → radial depth r (m).

    disparity, theta: broadcastable (*).  Returns (*); +inf where disparity ≤ 0.
    """
    xp = ns(disparity, theta)
    d, th = as_float(disparity), as_float(theta)
    pos = d > 0
    safe = xp.where(pos, d, 1.0)
    r = baseline * (xp.sin(th) / xp.tan(safe) - xp.cos(th))
    return xp.where(pos, r, float("inf"))


def depth_to_disparity(depth, theta, baseline: float):
    """Radial depth r (m) of the bottom camera at polar angle θ → spherical disparity (rad), (*)."""
    xp = ns(depth, theta)
    r, th = as_float(depth), as_float(theta)
    return xp.atan2(xp.sin(th) + 0 * r, r / baseline + xp.cos(th))


def ddepth_ddisparity(disparity, theta, baseline: float):
    """∂r/∂d (m per rad) of ``disparity_to_depth``: −B · sin θ / sin² d, (*).

    Multiply by ``lat_range / H`` for metres per disparity pixel; |∂r/∂d| · σ_d is the
    first-order depth standard deviation.
    """
    xp = ns(disparity, theta)
    d, th = as_float(disparity), as_float(theta)
    s = xp.sin(d)
    return -baseline * xp.sin(th) / (s * s)


def point_disparity(points, baseline: float):
    """Spherical disparity (rad) of 3D points in the bottom camera frame, with its gradient.

    The disparity is the angle the baseline subtends at the point: between the rays from the bottom
    centre (the origin) and from the top centre (0, −B, 0), d = atan2(|X × b|, |X|² + X·b) with
    b = (0, B, 0); the same as ``depth_to_disparity(|X|, θ(X), B)``.

    points: (*, 3) numpy.  Returns (disparity (*), ∂d/∂X (*, 3)).
    """
    X = np.asarray(points, dtype=np.float64)
    y = X[..., 1]
    n2 = np.einsum("...i,...i->...", X, X)
    s = baseline * np.sqrt(np.maximum(n2 - y * y, 0.0))  # |X × b|
    c = n2 + baseline * y
    d = np.arctan2(s, c)
    safe_s = np.maximum(s, 1e-300)
    ds = baseline * baseline * X / safe_s[..., None]
    ds[..., 1] -= baseline * baseline * y / safe_s
    dc = 2.0 * X
    dc[..., 1] += baseline
    grad = (c[..., None] * ds - s[..., None] * dc) / (s * s + c * c)[..., None]
    return d, grad


def _theta_map(shape, height: int, fov_deg, dtype):
    theta = polar_angle_rows(height, fov_deg, np.float64)[:, None]
    return np.broadcast_to(theta, shape[-2:]).astype(dtype)


def disparity_px_to_depth(disparity_px, baseline: float, fov_deg=None, min_disparity_px: float = 1e-6):
    """Disparity map in pixels (…, H, W) → radial depth (m), 0 where invalid (numpy).

    Invalid: disparity ≤ ``min_disparity_px``, not finite, or a negative depth (beyond the
    geometry: a top ray that cannot meet the bottom ray).
    """
    disp = np.asarray(disparity_px, dtype=np.float64)
    h = disp.shape[-2]
    theta = _theta_map(disp.shape, h, fov_deg, np.float64)
    d_rad = disp * (lat_range(fov_deg) / h)
    ok = np.isfinite(d_rad) & (disp > min_disparity_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = disparity_to_depth(np.where(ok, d_rad, 1.0), theta, baseline)
    ok &= np.isfinite(r) & (r > 0)
    return np.where(ok, r, 0.0).astype(np.float32)


def depth_to_disparity_px(depth, baseline: float, fov_deg=None):
    """Radial depth map (…, H, W) in metres (0 / non-finite = invalid) → disparity px; 0 where invalid."""
    r = np.asarray(depth, dtype=np.float64)
    h = r.shape[-2]
    theta = _theta_map(r.shape, h, fov_deg, np.float64)
    ok = np.isfinite(r) & (r > 0)
    d = depth_to_disparity(np.where(ok, r, 1.0), theta, baseline)
    return np.where(ok, d * (h / lat_range(fov_deg)), 0.0).astype(np.float32)


def ddepth_ddisparity_px(disparity_px, baseline: float, fov_deg=None):
    """∂r/∂d_px (m per disparity pixel) per pixel of a disparity map (…, H, W); −inf where d ≤ 0.

    The derivative is negative (depth falls as disparity grows) and tends to −inf as d → 0⁺.
    """
    disp = np.asarray(disparity_px, dtype=np.float64)
    h = disp.shape[-2]
    scale = lat_range(fov_deg) / h
    theta = _theta_map(disp.shape, h, fov_deg, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = ddepth_ddisparity(disp * scale, theta, baseline) * scale
    return np.where(disp > 0, g, -np.inf)


def depth_to_points(depth, fov_deg=None) -> np.ndarray:
    """Radial depth (H, W) → 3D points (H, W, 3) in the bottom camera frame (invalid depth → 0)."""
    r = np.asarray(depth, dtype=np.float64)
    rays = ray_grid(r.shape[0], r.shape[1], fov_deg)
    r = np.where(np.isfinite(r) & (r > 0), r, 0.0)
    return rays * r[..., None]


def disparity_to_points(disparity_px, baseline: float, fov_deg=None) -> np.ndarray:
    """Disparity px (H, W) → 3D points (H, W, 3) in the bottom camera frame (invalid → 0)."""
    return depth_to_points(disparity_px_to_depth(disparity_px, baseline, fov_deg), fov_deg)


def top_to_bottom_grid(disparity_px):
    """Sampling grid that warps the TOP image onto the BOTTOM image for a disparity map.

    disparity_px: (H, W) (numpy).  Returns ``(map_x, map_y)`` float32 (H, W) index coordinates for
    ``cv2.remap(top, map_x, map_y, ...)``: map_x = u, map_y = v + d_px.  Columns that run past the
    longitude seam are left to the caller's border mode (use BORDER_WRAP for a full sphere).
    """
    d = np.asarray(disparity_px, dtype=np.float32)
    h, w = d.shape
    u = np.broadcast_to(np.arange(w, dtype=np.float32)[None, :], (h, w))
    v = np.arange(h, dtype=np.float32)[:, None]
    return np.ascontiguousarray(u), (v + d).astype(np.float32)


def top_to_bottom_grid_normalized(disparity_px):
    """Same grid for ``torch.nn.functional.grid_sample(..., align_corners=False)``.

    disparity_px: (B, H, W) tensor or array.  Returns (B, H, W, 2) with x, y in [−1, 1].
    """
    xp = ns(disparity_px)
    d = as_float(disparity_px)
    h, w = d.shape[-2], d.shape[-1]
    if xp.name == "torch":
        import torch

        u = torch.arange(w, dtype=d.dtype, device=d.device).view(1, 1, w).expand_as(d)
        v = torch.arange(h, dtype=d.dtype, device=d.device).view(1, h, 1)
    else:
        u = np.broadcast_to(np.arange(w, dtype=d.dtype)[None, None, :], d.shape)
        v = np.arange(h, dtype=d.dtype)[None, :, None]
    x = (u + 0.5) / w * 2 - 1
    y = (v + d + 0.5) / h * 2 - 1
    return xp.stack([x, y], axis=-1)
