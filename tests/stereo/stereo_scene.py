"""Analytic top-bottom ERP test scenes with exact ground truth (test helper, not a test module).

A textured box room with textured spheres inside, seen by a top-bottom rig (bottom camera at the
origin, top camera at (0, −B, 0), conventions of ``shared/CONVENTIONS.md``). Rays are intersected
with the planes and spheres in closed form and shaded by a band-limited procedural texture of the
3D point, so both views of a surface point get the same colour and the bottom depth is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from box_caster import cast_box
from omnivo.geometry.erp import ray_grid
from omnivo.geometry.spherical_stereo import depth_to_disparity_px

SUPERSAMPLE = 2
"""Render at this factor and box-downsample (anti-aliasing, as a real lens would)."""


@dataclass(frozen=True)
class Scene:
    """Box room ``[lo, hi]`` (bottom-camera frame, metres) with spheres ``(centre, radius)``."""

    lo: tuple[float, float, float] = (-3.0, -1.8, -4.0)
    hi: tuple[float, float, float] = (4.0, 1.2, 3.5)
    spheres: tuple[tuple[tuple[float, float, float], float], ...] = (((1.2, 0.2, 1.5), 0.5),
                                                                      ((-1.5, -0.3, -1.0), 0.6))
    texture_seed: int = 0
    texture_waves: int = 24
    texture_max_freq: float = 14.0
    """Highest spatial frequency of the texture in rad/m."""
    flat: bool = False
    """True: constant grey (a texture-less scene)."""


def _intersect_sphere(origin, rays, centre, radius):
    """Nearest positive hit distance of rays (N, 3) with a sphere, inf where missed."""
    oc = np.asarray(origin, float) - np.asarray(centre, float)
    b = rays @ oc
    c = oc @ oc - radius * radius
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0, t1 = -b - sq, -b + sq
    t = np.where(t0 > 1e-9, t0, np.where(t1 > 1e-9, t1, np.inf))
    return np.where(disc >= 0, t, np.inf)


def _texture(points, scene: Scene):
    """Band-limited colour (N, 3) in [0, 255] of 3D points (N, 3)."""
    if scene.flat:
        return np.full(points.shape, 128.0)
    rng = np.random.default_rng(scene.texture_seed)
    k = rng.normal(size=(3, scene.texture_waves, 3))
    k /= np.linalg.norm(k, axis=-1, keepdims=True)
    k *= rng.uniform(1.0, scene.texture_max_freq, size=(3, scene.texture_waves, 1))
    phase = rng.uniform(0, 2 * np.pi, size=(3, scene.texture_waves))
    amp = rng.uniform(0.3, 1.0, size=(3, scene.texture_waves))
    out = np.empty(points.shape)
    for c in range(3):
        s = np.sin(points @ k[c].T + phase[c]) @ amp[c]
        out[:, c] = 128 + 110 * np.tanh(s / np.sqrt(np.sum(amp[c] ** 2)))
    return out


def _hit_distance(scene: Scene, origin, rays):
    """Distance along rays (N, 3) from ``origin`` to the first surface."""
    t = cast_box(origin, rays, scene.lo, scene.hi)[0]
    for centre, radius in scene.spheres:
        t = np.minimum(t, _intersect_sphere(origin, rays, centre, radius))
    return t


def render_view(scene: Scene, origin, height: int, width: int, fov_deg=None):
    """Render one ERP view from ``origin``: colour (H, W, 3) float64 in [0, 255]."""
    hs, ws = height * SUPERSAMPLE, width * SUPERSAMPLE
    rays = ray_grid(hs, ws, fov_deg).reshape(-1, 3)
    t = _hit_distance(scene, origin, rays)
    colour = _texture(np.asarray(origin) + rays * t[:, None], scene).reshape(hs, ws, 3)
    return colour.reshape(height, SUPERSAMPLE, width, SUPERSAMPLE, 3).mean(axis=(1, 3))


def render_pair(scene: Scene, baseline: float, height: int = 128, width: int = 256, fov_deg=None):
    """Top-bottom pair: (top uint8 (H,W,3), bottom uint8, bottom radial depth, bottom disparity px).

    Ground truth is that of the bottom pixel-centre rays.
    """
    bottom = render_view(scene, (0.0, 0.0, 0.0), height, width, fov_deg)
    top = render_view(scene, (0.0, -baseline, 0.0), height, width, fov_deg)
    rays = ray_grid(height, width, fov_deg).reshape(-1, 3)
    depth = _hit_distance(scene, (0.0, 0.0, 0.0), rays).reshape(height, width).astype(np.float32)
    disp = depth_to_disparity_px(depth, baseline, fov_deg)
    to8 = lambda im: np.clip(np.round(im), 0, 255).astype(np.uint8)  # noqa: E731
    return to8(top), to8(bottom), depth, disp
