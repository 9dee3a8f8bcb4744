"""ERP rendering of a scene with Open3D's ``RaycastingScene``: one ray per pixel.

``render_view`` casts the rays of ``omnivo.geometry.erp.ray_grid`` from a camera pose and shades
the hits: solid-texture albedo (``materials``) × (ambient + Lambertian point/directional lights
with ray-traced shadows); misses show the sky.  Shading depends on the 3D point only, so both
cameras of a rig agree.  ``render_rig`` renders the bottom and top cameras and adds the ground
truth (radial depth = t_hit of the unit rays, disparity, validity, top visibility, normals) and a
camera model per camera: shared auto-exposure, then per-camera gain and white balance, optional
blur, a soft tone curve, gamma and sensor noise, so top and bottom are never identical.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from ..geometry.erp import lat_range, ray_grid
from ..geometry.normals import cam_to_heading_aligned_map
from ..geometry.spherical_stereo import depth_to_disparity_px
from ..io.pairs import PairSample
from .materials import albedo
from .rig import Rig
from .sky import radiance as sky_radiance
from .vec import apply3, dot3

SHADOW_BIAS = (1e-3, 1e-3)
"""Shadow-ray origin offset along the normal: absolute (m) + relative to the hit distance."""
VISIBILITY_BIAS = (3e-3, 2e-3)
"""The top-visibility ray stops this far (absolute m + relative) short of the bottom's hit point."""
DIRECTIONAL_FAR = 1e4
"""Length (m) of shadow rays towards directional lights."""
POINT_LIGHT_SOFTENING = 1.0
"""Point-light falloff 1 / (d² + s²) · (1 + s²): irradiance at 1 m = intensity, no hot spots."""
MIN_LIGHT_SHARE = 0.02
"""Light contributions below this share of the ambient are dropped (no shadow ray cast for them)."""
MIN_INCIDENCE_COS = 0.15
"""Footprint of grazing pixels is capped at 1 / this times the head-on footprint."""
LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
DISPLAY_GAMMA = 2.2
TONE_KNEE = 0.8
"""Tone curve: linear below the knee, an exponential shoulder above (no hard clipping)."""
BLUR_PAD = 8
"""Columns wrapped around before blurring (the ERP's longitude seam has no border)."""


@dataclass(frozen=True)
class CameraEffects:
    """Per-camera photometric differences (each camera draws its own)."""

    gain_spread: float = 0.12
    """Gain factor log-uniform in [1/(1+s), 1+s]."""
    white_balance_spread: float = 0.04
    """Per-channel factor log-uniform in [1/(1+s), 1+s]."""
    read_noise: tuple[float, float] = (0.5 / 255, 2.5 / 255)
    """Signal-independent noise std (display units), uniform."""
    shot_noise: tuple[float, float] = (0.0, 4e-4)
    """Signal-dependent noise variance per unit signal, uniform."""
    blur_probability: float = 0.25
    blur_sigma: tuple[float, float] = (0.3, 1.0)
    """Gaussian blur std (px) when a camera is blurred."""


@dataclass(frozen=True)
class RenderConfig:
    """ERP rendering settings."""

    width: int = 512
    height: int = 256
    fov_deg: tuple[float, float, float, float] | None = None
    """Field of view [lon_min, lon_max, lat_min, lat_max] (None = full sphere)."""
    shadows: bool = True
    visibility: bool = True
    """Compute the top-visibility (non-occlusion) mask with one extra ray per pixel."""
    exposure_percentile: float = 92.0
    exposure_target: float = 0.75
    """Auto exposure maps this luminance percentile of the bottom image to this value."""
    effects: CameraEffects = field(default_factory=CameraEffects)
    nthreads: int = 0
    """Open3D ray-casting threads (0 = all cores; worker processes use 1)."""


@dataclass
class View:
    """One camera's render: linear radiance (H, W, 3), radial depth (H, W) (0 = miss), hit (H, W),
    normals (H, W, 3) in the camera frame towards the camera (0 on misses), world hit points (H, W, 3)."""

    radiance: np.ndarray
    depth: np.ndarray
    hit: np.ndarray
    normals: np.ndarray
    points: np.ndarray


@lru_cache(maxsize=8)
def _rays(height: int, width: int, fov_deg) -> np.ndarray:
    return ray_grid(height, width, fov_deg, np.float32).reshape(-1, 3)


def _tensor(a: np.ndarray):
    import open3d as o3d

    return o3d.core.Tensor(np.ascontiguousarray(a, dtype=np.float32))


def _rays6(origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    out = np.empty((dirs.shape[0], 6), dtype=np.float32)
    out[:, :3] = origins
    out[:, 3:] = dirs
    return out


def _irradiance(scene, points: np.ndarray, normals: np.ndarray, t: np.ndarray, cfg: RenderConfig) -> np.ndarray:
    """Ambient + Σ lights (N, 3) at points (N, 3) with normals (N, 3) facing the viewer."""
    E = np.broadcast_to(scene.ambient, points.shape).astype(np.float32)
    rc = scene.raycaster()
    bias = (SHADOW_BIAS[0] + SHADOW_BIAS[1] * t)[:, None]
    floor = MIN_LIGHT_SHARE * max(float(scene.ambient.max()), 1e-3)
    for light in scene.lights:
        if light.position is not None:
            to_light = light.position[None, :] - points
            dist2 = dot3(to_light, to_light)
            l_dir = to_light / np.sqrt(dist2)[:, None]
            s2 = POINT_LIGHT_SOFTENING ** 2
            atten = (1 + s2) / (dist2 + s2)
        else:
            l_dir = light.direction
            atten = np.ones(points.shape[0], dtype=np.float32)
        cos = dot3(normals, l_dir)
        lit = np.flatnonzero(cos * atten * float(light.color.max()) > floor)
        if cfg.shadows and lit.size:
            origin = points[lit] + normals[lit] * bias[lit]
            if light.position is not None:
                seg = light.position[None, :] - origin
            else:
                seg = np.broadcast_to(l_dir * DIRECTIONAL_FAR, origin.shape)
            occluded = rc.test_occlusions(_tensor(_rays6(origin, seg)), tnear=0.0, tfar=1.0,
                                          nthreads=cfg.nthreads).numpy()
            lit = lit[~occluded]
        w = np.zeros(points.shape[0], dtype=np.float32)
        w[lit] = cos[lit] * atten[lit]
        E = E + w[:, None] * light.color[None, :]
    return E


def render_view(scene, T_world_cam: np.ndarray, cfg: RenderConfig) -> View:
    """Render one ERP camera at pose ``T_world_cam`` (4, 4) → ``View``."""
    h, w = cfg.height, cfg.width
    R = np.asarray(T_world_cam[:3, :3], dtype=np.float32)
    origin = np.asarray(T_world_cam[:3, 3], dtype=np.float32)
    dirs = apply3(_rays(h, w, cfg.fov_deg), R)
    out = scene.raycaster().cast_rays(_tensor(_rays6(origin, dirs)), nthreads=cfg.nthreads)
    t = out["t_hit"].numpy()
    hit = np.isfinite(t)
    idx = np.flatnonzero(hit)
    n = out["primitive_normals"].numpy()[idx]
    d = dirs[idx]
    cosd = dot3(n, d)
    n[cosd > 0] *= -1
    th = t[idx]
    pts = origin + d * th[:, None]
    pixel_angle = lat_range(cfg.fov_deg) / h
    footprint = th * np.float32(pixel_angle) / np.maximum(np.abs(cosd), MIN_INCIDENCE_COS)
    mats = scene.tri_material[out["primitive_ids"].numpy()[idx].astype(np.int64)]
    rad = np.empty((h * w, 3), dtype=np.float32)
    rad[idx] = albedo(scene.materials, mats, pts, footprint) * _irradiance(scene, pts, n, th, cfg)
    miss = np.flatnonzero(~hit)
    if miss.size:
        rad[miss] = sky_radiance(scene.sky, dirs[miss], pixel_angle)
    normals = np.zeros((h * w, 3), dtype=np.float32)
    normals[idx] = apply3(n, R.T)
    points = np.zeros((h * w, 3), dtype=np.float32)
    points[idx] = pts
    return View(radiance=rad.reshape(h, w, 3), depth=np.where(hit, t, 0.0).astype(np.float32).reshape(h, w),
                hit=hit.reshape(h, w), normals=normals.reshape(h, w, 3), points=points.reshape(h, w, 3))


def visible_from(scene, center: np.ndarray, view: View, cfg: RenderConfig) -> np.ndarray:
    """(H, W) bool: the view's hit points that are not occluded seen from ``center`` (3,)."""
    idx = np.flatnonzero(view.hit.reshape(-1))
    pts = view.points.reshape(-1, 3)[idx]
    seg = pts - np.asarray(center, dtype=np.float32)
    length = np.linalg.norm(seg, axis=1)
    stop = np.clip(1.0 - (VISIBILITY_BIAS[0] + VISIBILITY_BIAS[1] * length) / np.maximum(length, 1e-9), 0.0, 1.0)
    seg = seg * stop[:, None]
    occluded = scene.raycaster().test_occlusions(_tensor(_rays6(np.asarray(center, np.float32), seg)),
                                                 tnear=0.0, tfar=1.0, nthreads=cfg.nthreads).numpy()
    out = np.zeros(view.hit.size, dtype=bool)
    out[idx] = ~occluded
    return out.reshape(view.hit.shape)


def exposure(radiance: np.ndarray, cfg: RenderConfig) -> float:
    """Scale that maps the ``exposure_percentile`` luminance of an image to ``exposure_target``."""
    lum = dot3(radiance.reshape(-1, 3), LUMA)
    k = int(np.clip(cfg.exposure_percentile / 100.0 * (lum.size - 1), 0, lum.size - 1))
    ref = float(np.partition(lum, k)[k])
    return cfg.exposure_target / max(ref, 1e-6)


def _log_uniform(rng: np.random.Generator, spread: float, size=None):
    a = np.log1p(spread)
    return np.exp(rng.uniform(-a, a, size))


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    padded = np.concatenate([img[:, -BLUR_PAD:], img, img[:, :BLUR_PAD]], axis=1)
    return cv2.GaussianBlur(padded, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)[:, BLUR_PAD:-BLUR_PAD]


def tone_map(x: np.ndarray) -> np.ndarray:
    """Linear below TONE_KNEE, exponential shoulder to 1 above; then display gamma."""
    k = np.float32(TONE_KNEE)
    over = np.maximum(x - k, 0.0)
    y = np.minimum(x, k) + (1 - k) * (1 - np.exp(-over / (1 - k)))
    return np.maximum(y, 0.0) ** np.float32(1 / DISPLAY_GAMMA)


@dataclass(frozen=True)
class Camera:
    """One camera's photometric model, drawn from ``CameraEffects`` (see ``draw_camera``)."""

    gain: np.ndarray
    """(3,) per-channel gain (gain × white balance)."""
    blur_sigma: float
    """Gaussian blur std (px), 0 = sharp."""
    read_noise: float
    shot_noise: float


def draw_camera(rng: np.random.Generator, fx: CameraEffects) -> Camera:
    """Random gain, white balance, blur and noise levels for one camera."""
    gain = _log_uniform(rng, fx.gain_spread) * _log_uniform(rng, fx.white_balance_spread, 3)
    blur = float(rng.uniform(*fx.blur_sigma)) if rng.random() < fx.blur_probability else 0.0
    return Camera(gain=gain.astype(np.float32), blur_sigma=blur, read_noise=float(rng.uniform(*fx.read_noise)),
                  shot_noise=float(rng.uniform(*fx.shot_noise)))


def camera_image(radiance: np.ndarray, scale: float, camera: Camera, rng: np.random.Generator) -> np.ndarray:
    """Linear radiance (H, W, 3) → uint8 RGB through ``camera`` at exposure ``scale``; ``rng`` draws the noise."""
    img = radiance * (np.float32(scale) * camera.gain)
    if camera.blur_sigma > 0:
        img = _blur(img, camera.blur_sigma)
    y = tone_map(img)
    std = np.sqrt(np.float32(camera.read_noise ** 2) + np.float32(camera.shot_noise) * y)
    y = y + std * rng.standard_normal(y.shape, dtype=np.float32)
    return np.clip(np.rint(y * 255.0), 0, 255).astype(np.uint8)


def pair_ground_truth(scene, rig: Rig, bottom: View, cfg: RenderConfig) -> dict:
    """Ground truth of a rendered bottom view: depth, disparity, valid, visible, normals, normals_ha."""
    visible = visible_from(scene, rig.top_center, bottom, cfg) if cfg.visibility else bottom.hit.copy()
    return dict(depth=bottom.depth, disparity=depth_to_disparity_px(bottom.depth, rig.baseline, cfg.fov_deg),
                valid=bottom.hit, visible=visible & bottom.hit, normals=bottom.normals,
                normals_ha=cam_to_heading_aligned_map(bottom.normals, cfg.fov_deg).astype(np.float32))


def render_views(scene, rig: Rig, cfg: RenderConfig) -> tuple[View, View]:
    """(bottom, top) views of a rig."""
    T_top = rig.T_world_cam.copy()
    T_top[:3, 3] = rig.top_center
    return render_view(scene, rig.T_world_cam, cfg), render_view(scene, T_top, cfg)


def render_rig(scene, rig: Rig, cfg: RenderConfig, rng: np.random.Generator, meta: dict | None = None) -> PairSample:
    """Render a training pair: both images (each through its own random camera, auto exposure
    from the bottom image) and the bottom camera's ground truth → ``PairSample``."""
    bottom, top = render_views(scene, rig, cfg)
    scale = exposure(bottom.radiance, cfg)
    cams = draw_camera(rng, cfg.effects), draw_camera(rng, cfg.effects)
    return PairSample(bottom=camera_image(bottom.radiance, scale, cams[0], rng),
                      top=camera_image(top.radiance, scale, cams[1], rng),
                      meta=dict(meta or {}), **pair_ground_truth(scene, rig, bottom, cfg))
