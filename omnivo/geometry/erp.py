"""Equirectangular (ERP) pixel ↔ longitude/latitude ↔ unit ray (``shared/CONVENTIONS.md``).

Pixel coordinates returned and accepted here are *index coordinates*: the integer value ``u``
is the centre of pixel column ``u`` (continuous position ``u + 0.5`` in the conventions), which
is also what ``cv2.remap`` samples.  All functions accept numpy arrays or torch tensors.

Camera frame: x right, y DOWN, z forward.  ``ray = (cos φ sin λ, sin φ, cos φ cos λ)``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ._backend import as_float, ns

FULL_FOV: tuple[float, float, float, float] = (-180.0, 180.0, -90.0, 90.0)
"""Full sphere: ``[lon_min, lon_max, lat_min, lat_max]`` in degrees (lat −90 = up)."""


def fov_radians(fov_deg: Sequence[float] | None = None) -> tuple[float, float, float, float]:
    """``fov_deg`` (degrees, ``None`` = full sphere) → ``(lon_min, lon_max, lat_min, lat_max)`` radians.

    Raises ValueError for a range outside [−180, 180] × [−90, 90] or an empty range.
    """
    f = FULL_FOV if fov_deg is None else tuple(float(x) for x in fov_deg)
    if len(f) != 4:
        raise ValueError(f"fov_deg needs 4 numbers [lon_min, lon_max, lat_min, lat_max], got {f}")
    lon0, lon1, lat0, lat1 = f
    if not (-180.0 <= lon0 < lon1 <= 180.0 and -90.0 <= lat0 < lat1 <= 90.0):
        raise ValueError(f"fov_deg {list(f)} is not within [-180, 180] x [-90, 90] with min < max")
    return tuple(math.radians(x) for x in f)  # type: ignore[return-value]


def is_full_sphere(fov_deg: Sequence[float] | None) -> bool:
    """True when ``fov_deg`` covers 360° of longitude (columns wrap around)."""
    if fov_deg is None:
        return True
    return float(fov_deg[0]) == -180.0 and float(fov_deg[1]) == 180.0


def lat_range(fov_deg: Sequence[float] | None = None) -> float:
    """Latitude span in radians (π for a full sphere); disparity px = rad · H / lat_range."""
    _, _, a, b = fov_radians(fov_deg)
    return b - a


def pixel_to_lonlat(u, v, width: int, height: int, fov_deg=None):
    """Index pixel coordinates → (longitude, latitude) in radians.

    u, v: (*) column and row index coordinates (integers are pixel centres).
    Returns lon, lat: (*).
    """
    lon0, lon1, lat0, lat1 = fov_radians(fov_deg)
    u, v = as_float(u), as_float(v)
    lon = (u + 0.5) / width * (lon1 - lon0) + lon0
    lat = (v + 0.5) / height * (lat1 - lat0) + lat0
    return lon, lat


def lonlat_to_pixel(lon, lat, width: int, height: int, fov_deg=None):
    """(longitude, latitude) radians → index pixel coordinates (u, v), each (*)."""
    lon0, lon1, lat0, lat1 = fov_radians(fov_deg)
    lon, lat = as_float(lon), as_float(lat)
    u = (lon - lon0) / (lon1 - lon0) * width - 0.5
    v = (lat - lat0) / (lat1 - lat0) * height - 0.5
    return u, v


def lonlat_to_ray(lon, lat):
    """(lon, lat): (*) radians → unit rays (*, 3) in the camera frame (x right, y down, z fwd)."""
    xp = ns(lon, lat)
    cl = xp.cos(lat)
    return xp.stack([cl * xp.sin(lon), xp.sin(lat), cl * xp.cos(lon)], axis=-1)


def ray_to_lonlat(rays):
    """rays: (*, 3), any non-zero length → (lon, lat): (*) radians, lon in (−π, π]."""
    xp = ns(rays)
    rays = as_float(rays)
    x, y, z = xp.unbind(rays, axis=-1)
    lon = xp.atan2(x, z)
    lat = xp.atan2(y, xp.sqrt(x * x + z * z))
    return lon, lat


def pixel_to_ray(u, v, width: int, height: int, fov_deg=None):
    """Index pixel coordinates (*) → unit rays (*, 3)."""
    return lonlat_to_ray(*pixel_to_lonlat(u, v, width, height, fov_deg))


def ray_to_pixel(rays, width: int, height: int, fov_deg=None):
    """rays (*, 3) → index pixel coordinates (u, v), each (*).

    Rays outside a partial field of view give coordinates outside ``[-0.5, W-0.5]`` etc.
    """
    return lonlat_to_pixel(*ray_to_lonlat(rays), width, height, fov_deg)


def lonlat_grid(height: int, width: int, fov_deg=None, dtype=np.float64):
    """Per-pixel longitude and latitude of an H×W ERP image: two (H, W) numpy arrays."""
    u = np.arange(width, dtype=dtype)
    v = np.arange(height, dtype=dtype)
    lon, lat = pixel_to_lonlat(u[None, :], v[:, None], width, height, fov_deg)
    return (np.broadcast_to(lon, (height, width)).astype(dtype),
            np.broadcast_to(lat, (height, width)).astype(dtype))


def ray_grid(height: int, width: int, fov_deg=None, dtype=np.float64) -> np.ndarray:
    """Unit rays of every pixel of an H×W ERP image: (H, W, 3) numpy array (``lonlat_to_ray`` of
    ``lonlat_grid``, its sines and cosines taken once per row and per column)."""
    lon, lat = pixel_to_lonlat(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64),
                               width, height, fov_deg)
    cos_lat = np.cos(lat)[:, None]
    rays = np.empty((height, width, 3))
    rays[..., 0] = cos_lat * np.sin(lon)
    rays[..., 1] = np.sin(lat)[:, None]
    rays[..., 2] = cos_lat * np.cos(lon)
    return rays.astype(dtype, copy=False)


def polar_angle(lat):
    """Polar angle from the nadir θ = π/2 − φ (θ = 0 straight down, π straight up). (*) → (*)."""
    return math.pi / 2 - as_float(lat)


def polar_angle_rows(height: int, fov_deg=None, dtype=np.float64) -> np.ndarray:
    """θ of each row of an ERP image: (H,) numpy array."""
    _, lat = pixel_to_lonlat(np.zeros(height), np.arange(height, dtype=np.float64), 1, height, fov_deg)
    return polar_angle(lat).astype(dtype)


def point_to_pixel_jacobian(points: np.ndarray, width: int, height: int, fov_deg=None):
    """Index pixel coordinates of 3D points and their derivatives (numpy).

    points: (N, 3) in the camera frame (any distance; not on the vertical axis x = z = 0).
    Returns (u (N,), v (N,), J (N, 2, 3)) with ``J = ∂(u, v)/∂(x, y, z)``: from λ = atan2(x, z),
    ∂λ/∂p = (z, 0, −x) / ρ², and φ = atan2(y, ρ), ∂φ/∂p = (−x y / ρ, ρ, −z y / ρ) / |p|²,
    with ρ = √(x² + z²).
    """
    lon0, lon1, lat0, lat1 = fov_radians(fov_deg)
    p = np.asarray(points, dtype=np.float64)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    rho2 = x * x + z * z
    rho = np.sqrt(rho2)
    n2 = rho2 + y * y
    su, sv = width / (lon1 - lon0), height / (lat1 - lat0)
    u, v = lonlat_to_pixel(np.arctan2(x, z), np.arctan2(y, rho), width, height, fov_deg)
    J = np.zeros((len(p), 2, 3))
    J[:, 0, 0] = su * z / rho2
    J[:, 0, 2] = -su * x / rho2
    J[:, 1, 0] = -sv * x * y / (rho * n2)
    J[:, 1, 1] = sv * rho / n2
    J[:, 1, 2] = -sv * z * y / (rho * n2)
    return u, v, J
