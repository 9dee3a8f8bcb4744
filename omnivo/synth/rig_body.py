"""What a real top-bottom rig sees of itself: the other camera's body as a cap on the sphere.

The bottom camera sees the top camera (and its mount) around its zenith, the top camera sees the
bottom one around its nadir.  The body moves with the rig, so its pixels stay the same in every
frame: a fixed, textured radiance pattern (so that, unmasked, it does yield corners and flow,
as a real rig's body does) inside a cap of ``cap_deg`` around the camera's vertical axis.
"""

from __future__ import annotations

import numpy as np

from omnivo.geometry.erp import ray_grid

UP = np.array([0.0, -1.0, 0.0])
"""Straight up in a camera frame (y points down)."""

BODY_RADIANCE = (0.05, 0.25)
"""Dark and light radiance of the body's checker pattern (linear units, before exposure)."""

BODY_CHECKS = 12
"""Checker cells around the cap (longitude) and across it."""

MASK_MARGIN_PX = 2.0
"""The masks cover the cap plus this margin (pixels of polar angle), as a user would draw them."""


def _angle_from(axis: np.ndarray, height: int, width: int, fov_deg=None) -> np.ndarray:
    """(H, W) angle (rad) of each pixel's ray from ``axis``."""
    return np.arccos(np.clip(ray_grid(height, width, fov_deg) @ axis, -1.0, 1.0))


def body_region(camera: str, cap_deg: float, height: int, width: int, fov_deg=None, margin_px: float = 0.0):
    """(H, W) bool: pixels of ``camera`` ("top" or "bottom") inside the other camera's cap."""
    axis = UP if camera == "bottom" else -UP
    angle = _angle_from(axis, height, width, fov_deg)
    return angle < np.radians(cap_deg) + margin_px * np.pi / height


def body_radiance(camera: str, cap_deg: float, height: int, width: int, fov_deg=None) -> np.ndarray:
    """(H, W, 3) float32 radiance of the body pattern (valid inside ``body_region``)."""
    axis = UP if camera == "bottom" else -UP
    rays = ray_grid(height, width, fov_deg)
    angle = np.arccos(np.clip(rays @ axis, -1.0, 1.0))
    around = np.arctan2(rays[..., 0], rays[..., 2])
    cells = np.floor(around / (2 * np.pi) * BODY_CHECKS) + np.floor(angle / np.radians(cap_deg) * BODY_CHECKS / 4)
    level = np.where(cells % 2 == 0, *BODY_RADIANCE).astype(np.float32)
    return np.repeat(level[..., None], 3, axis=-1)


def paint_body(radiance: np.ndarray, camera: str, cap_deg: float, fov_deg=None) -> np.ndarray:
    """Radiance (H, W, 3) with the body painted over its cap (a copy)."""
    h, w = radiance.shape[:2]
    region = body_region(camera, cap_deg, h, w, fov_deg)
    return np.where(region[..., None], body_radiance(camera, cap_deg, h, w, fov_deg), radiance)
