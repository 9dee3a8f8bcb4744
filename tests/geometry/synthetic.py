"""Synthetic scenes for geometry tests: smooth textures on the sphere and a ray-cast box room."""

from __future__ import annotations

import numpy as np
from hypothesis import settings

from box_caster import cast_box
from omnivo.geometry.erp import ray_grid

# Smooth multi-frequency texture: wave vectors (rad per unit length of the argument), phases.
_RNG = np.random.default_rng(1234)
_WAVES = _RNG.normal(size=(3, 6, 3))
_WAVES *= np.array([1.5, 3.0, 4.5, 6.0, 7.5, 9.0])[None, :, None] / np.linalg.norm(_WAVES, axis=-1,
                                                                                  keepdims=True)
_PHASES = _RNG.uniform(0, 2 * np.pi, size=(3, 6))
_AMPLITUDES = np.array([0.16, 0.12, 0.08, 0.06, 0.04, 0.03])

ROOM_MIN = np.array([-3.0, -1.2, -4.0])
"""Box room corner (metres, camera-frame axes: y down, so the ceiling is at y = −1.2)."""
ROOM_MAX = np.array([2.5, 1.6, 3.5])
ROOM_TEXTURE_SCALE = 0.5
"""Texture wave-vector scale on room walls (rad per metre ≈ 0.75 … 4.5)."""


def texture(points: np.ndarray, channels: int = 3, scale: float = 1.0) -> np.ndarray:
    """Smooth texture in [0, 1] of 3D positions or unit rays: (*, 3) → (*, channels) float64.

    ``scale`` multiplies the wave vectors (the texture's frequency per unit of the argument).
    """
    arg = np.einsum("...k,cjk->...cj", points, _WAVES[:channels] * scale) + _PHASES[:channels]
    return 0.5 + np.sum(_AMPLITUDES * np.sin(arg), axis=-1)


def erp_texture(height: int, width: int, fov_deg=None, channels: int = 3) -> np.ndarray:
    """ERP image (H, W, channels) float32 of ``texture`` on the unit sphere."""
    return texture(ray_grid(height, width, fov_deg), channels).astype(np.float32)


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, peak: float = 1.0) -> float:
    """PSNR (dB) between two images (same shape), over the pixels where mask (H, W[, …]) is True."""
    err = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2
    if mask is not None:
        err = err[mask]
    return float(10 * np.log10(peak ** 2 / np.mean(err)))


def render_box_room(height: int, width: int, centre_world, R_world_cam=None, fov_deg=None):
    """Ray-cast the textured box room from an ERP camera.

    centre_world: (3,) camera centre; R_world_cam: (3, 3) camera orientation (identity default).
    Returns dict with ``image`` (H, W, 3) float32, ``depth`` (H, W) radial metres,
    ``normals`` (H, W, 3) camera-frame normals facing the camera, ``points_world`` (H, W, 3).
    """
    R = np.eye(3) if R_world_cam is None else np.asarray(R_world_cam, dtype=np.float64)
    rays_cam = ray_grid(height, width, fov_deg)
    dirs = rays_cam @ R.T
    origin = np.broadcast_to(np.asarray(centre_world, dtype=np.float64), dirs.shape)
    t, _, n_world = cast_box(origin, dirs, ROOM_MIN, ROOM_MAX)
    points = origin + t[..., None] * dirs
    return {
        "image": texture(points, 3, ROOM_TEXTURE_SCALE).astype(np.float32),
        "depth": t,
        "normals": n_world @ R,
        "points_world": points,
    }


FEW_EXAMPLES = settings(max_examples=25, deadline=None, database=None, derandomize=True)
"""Hypothesis settings of the geometry property tests: few, reproducible examples."""
