"""A textured sphere around a rig, ray-cast exactly: image pairs of known extrinsics for the
calibration tests (no renderer needed)."""

from __future__ import annotations

import numpy as np

from omnivo.geometry.erp import ray_grid

CENTRE = np.array([0.6, 0.2, -0.4])
"""Sphere centre (m) in the bottom camera frame: off the rig, so depth varies over the image."""
RADIUS = 3.0

_RNG = np.random.default_rng(7)
_WAVES = _RNG.normal(size=(24, 3)) * np.repeat([2.0, 5.0, 11.0, 23.0], 6)[:, None] / np.sqrt(3)
_PHASES = _RNG.uniform(0, 2 * np.pi, 24)
_AMPLITUDES = np.repeat([0.25, 0.15, 0.08, 0.05], 6)


def _cast(origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distances (H, W) from ``origin`` along unit ``dirs`` (H, W, 3) to the sphere (inside it)."""
    oc = origin - CENTRE
    b = dirs @ oc
    return -b + np.sqrt(b * b - (oc @ oc - RADIUS ** 2))


def sphere_image(height: int, width: int, R_bottom_cam=np.eye(3), t_bottom_cam=np.zeros(3), gain: float = 1.0):
    """uint8 (H, W, 3) ERP image of a camera at t_bottom_cam with orientation R_bottom_cam."""
    dirs = ray_grid(height, width) @ np.asarray(R_bottom_cam).T
    points = t_bottom_cam + _cast(np.asarray(t_bottom_cam, dtype=np.float64), dirs)[..., None] * dirs
    grey = 0.5 + np.sin(points @ _WAVES.T + _PHASES) @ _AMPLITUDES
    rgb = np.stack([grey, 0.9 * grey + 0.05, 1.1 * grey - 0.05], axis=-1) * gain
    return np.clip(np.rint(rgb * 255), 0, 255).astype(np.uint8)


def sphere_depth(height: int, width: int) -> np.ndarray:
    """(H, W) exact radial depth (m) of the bottom camera (at the origin, identity orientation)."""
    return _cast(np.zeros(3), ray_grid(height, width))
