"""Sky and background styles: radiance of rays that hit nothing, a function of direction only.

World frame: y points DOWN (like the camera frame), so elevation = asin(−d_y).  Because the sky
depends on the direction only, both cameras of a rig see it at zero disparity (infinite depth).
Radiance is linear RGB; lit surfaces have radiance ≈ albedo × irradiance (order 0.1–1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import noise
from .materials import ANY, DARK, PASTEL, _hsv_color
from .vec import dot3

SKY_STYLES = ("clear", "sunset", "overcast", "cloudy", "night", "studio", "solid", "bands",
              "lonlat_checker", "nebula", "dusk", "hazy")
"""The sky/background styles (12)."""
REALISTIC_STYLES = ("clear", "sunset", "overcast", "cloudy", "dusk", "hazy")
"""Styles that look like a real outdoor sky."""
SUN_ANGULAR_RADIUS = 0.03
"""Sun disc radius (rad)."""
STAR_FREQ = 120.0
"""Star lattice frequency on the unit sphere (cells per radian, roughly)."""
STAR_SHARE = 0.015
"""Share of star-lattice cells that hold a star."""
STAR_SALT = 7
STAR_BRIGHTNESS = 0.8
MAX_STAR_PIXELS = 1.5
"""Stars are drawn only when a star cell spans fewer pixels than this (no aliasing)."""
CLOUD_WHITE = 0.9
CLOUD_SCALE = 0.3
"""Cloud feature units per unit of the cloud plane (× the sky's frequency)."""
CLOUD_HEIGHT = 0.15
"""Clouds are noise on a plane above the camera, seen at d / (elevation + CLOUD_HEIGHT)."""


@dataclass(frozen=True)
class Sky:
    """A sky instance: style, linear colours, sun direction (world, unit, pointing to the sun)."""

    style: str
    zenith: np.ndarray
    horizon: np.ndarray
    ground: np.ndarray
    accent: np.ndarray
    sun_dir: np.ndarray
    brightness: float
    freq: float


def _lin(rgb: np.ndarray) -> np.ndarray:
    return (np.asarray(rgb, dtype=np.float64) ** 2.2).astype(np.float32)


_STYLE_COLORS = {
    "clear": (((0.56, 0.62), (0.55, 0.8), (0.55, 0.8)), ((0.55, 0.6), (0.1, 0.3), (0.8, 0.95))),
    "sunset": (((0.62, 0.75), (0.4, 0.7), (0.3, 0.55)), ((0.02, 0.1), (0.5, 0.8), (0.85, 1.0))),
    "overcast": (((0.0, 1.0), (0.0, 0.06), (0.6, 0.8)), ((0.0, 1.0), (0.0, 0.05), (0.75, 0.9))),
    "cloudy": (((0.56, 0.62), (0.5, 0.75), (0.5, 0.75)), ((0.55, 0.6), (0.1, 0.25), (0.8, 0.95))),
    "night": (((0.6, 0.7), (0.5, 0.8), (0.03, 0.1)), ((0.6, 0.7), (0.3, 0.6), (0.1, 0.2))),
    "studio": (((0.0, 1.0), (0.0, 0.1), (0.7, 0.9)), ((0.0, 1.0), (0.0, 0.1), (0.5, 0.7))),
    "solid": (ANY, ANY),
    "bands": (ANY, ANY),
    "lonlat_checker": (ANY, PASTEL),
    "nebula": (ANY, ANY),
    "dusk": (ANY, PASTEL),
    "hazy": (((0.5, 0.65), (0.05, 0.2), (0.7, 0.85)), ((0.1, 0.15), (0.05, 0.15), (0.8, 0.95))),
}


def make_sky(rng: np.random.Generator, style: str | None = None, realistic: bool = False) -> Sky:
    """Draw a sky; a random style (from the realistic ones if ``realistic``) unless ``style`` is given."""
    styles = REALISTIC_STYLES if realistic else SKY_STYLES
    style = style or styles[rng.integers(len(styles))]
    zen_spec, hor_spec = _STYLE_COLORS[style]
    elev = rng.uniform(0.02, 0.12) if style in ("sunset", "dusk") else rng.uniform(0.3, 1.3)
    az = rng.uniform(-np.pi, np.pi)
    sun = np.array([np.cos(elev) * np.sin(az), -np.sin(elev), np.cos(elev) * np.cos(az)], dtype=np.float32)
    return Sky(style=style, zenith=_lin(_hsv_color(rng, zen_spec)), horizon=_lin(_hsv_color(rng, hor_spec)),
               ground=_lin(_hsv_color(rng, ((0.05, 0.15), (0.1, 0.4), (0.15, 0.35)))),
               accent=_lin(_hsv_color(rng, DARK if style == "night" else ANY)), sun_dir=sun,
               brightness=float(rng.uniform(0.8, 1.4)), freq=float(rng.uniform(2.0, 6.0)))


def _gradient(sky: Sky, elevation: np.ndarray) -> np.ndarray:
    """Zenith–horizon gradient above the horizon, ground colour below (soft transition)."""
    up = np.clip(elevation / (np.pi / 2), 0.0, 1.0)[:, None] ** 0.6
    above = sky.horizon * (1 - up) + sky.zenith * up
    below_w = np.clip(-elevation / 0.05, 0.0, 1.0)[:, None]
    return above * (1 - below_w) + sky.ground * below_w


def _sun(sky: Sky, dirs: np.ndarray) -> np.ndarray:
    cosang = dot3(dirs, sky.sun_dir)
    ang = np.arccos(np.clip(cosang, -1.0, 1.0))
    disc = np.clip((SUN_ANGULAR_RADIUS * 1.2 - ang) / (SUN_ANGULAR_RADIUS * 0.4), 0.0, 1.0) * 8.0
    glow = 0.5 * np.exp(-ang / 0.25)
    return (disc + glow)[:, None] * np.array([1.0, 0.95, 0.85], dtype=np.float32)


def _clouds(sky: Sky, dirs: np.ndarray, elevation: np.ndarray, pixel_angle: float) -> np.ndarray:
    denom = np.maximum(elevation, 0.0) + CLOUD_HEIGHT
    k = sky.freq * CLOUD_SCALE / denom
    p3 = np.stack([dirs[:, 0] * k, dirs[:, 2] * k, np.zeros_like(k)], axis=0)
    fw = pixel_angle * sky.freq * CLOUD_SCALE / denom ** 2
    c = np.clip((noise.fbm(p3, fw) - 0.1) * 0.9, 0.0, 1.0)
    return c * np.clip(elevation / 0.05, 0.0, 1.0)


def _with_sun(sky, d, elev, pixel_angle):
    return _gradient(sky, elev) + _sun(sky, d) * (elev > 0)[:, None]


def _hazy(sky, d, elev, pixel_angle):
    return _gradient(sky, elev)


def _cloudy(sky, d, elev, pixel_angle):
    c = _clouds(sky, d, elev, pixel_angle)[:, None]
    return _gradient(sky, elev) * (1 - c) + c * np.float32(CLOUD_WHITE) + _sun(sky, d) * (1 - c) * 0.5


def _overcast(sky, d, elev, pixel_angle):
    return _gradient(sky, elev) * (1 + 0.15 * noise.smooth(d.T * sky.freq))[:, None]


def _night(sky, d, elev, pixel_angle):
    cells = np.floor(d.T * STAR_FREQ).astype(np.int64)
    star = (noise.cell_hash(cells, STAR_SALT) > 1 - STAR_SHARE) * (pixel_angle * STAR_FREQ < MAX_STAR_PIXELS)
    return _gradient(sky, elev) + star[:, None] * np.float32(STAR_BRIGHTNESS) * (elev > 0)[:, None]


def _studio(sky, d, elev, pixel_angle):
    return sky.zenith * (1 - 0.4 * (1 - np.abs(d[:, 1:2])))


def _solid(sky, d, elev, pixel_angle):
    return np.broadcast_to(sky.zenith, d.shape) * (1 + 0.05 * noise.smooth(d.T * sky.freq))[:, None]


def _bands(sky, d, elev, pixel_angle):
    t = (0.5 + 0.5 * np.sin(elev * sky.freq * 2 + noise.smooth(d.T * 2.0)))[:, None]
    return sky.zenith * t + sky.horizon * (1 - t)


def _lonlat_checker(sky, d, elev, pixel_angle):
    lon = np.arctan2(d[:, 0], d[:, 2])
    cells = np.floor(lon * sky.freq / np.pi * 2) + np.floor(elev * sky.freq / np.pi * 2)
    t = (cells.astype(np.int64) & 1)[:, None]
    return sky.zenith * t + sky.horizon * (1 - t)


def _nebula(sky, d, elev, pixel_angle):
    n = noise.fbm(d.T * sky.freq, np.full(d.shape[0], pixel_angle * sky.freq, np.float32))
    t = np.clip(0.5 + 0.4 * n, 0.0, 1.0)[:, None]
    return sky.zenith * t + sky.horizon * (1 - t) + sky.accent * np.clip(n - 1.0, 0.0, 1.0)[:, None]


_STYLES = {"clear": _with_sun, "sunset": _with_sun, "dusk": _with_sun, "hazy": _hazy, "cloudy": _cloudy,
           "overcast": _overcast, "night": _night, "studio": _studio, "solid": _solid, "bands": _bands,
           "lonlat_checker": _lonlat_checker, "nebula": _nebula}


def radiance(sky: Sky, dirs: np.ndarray, pixel_angle: float) -> np.ndarray:
    """Sky radiance (N, 3) float32 for world directions (N, 3) (unit); ``pixel_angle`` in rad."""
    d = np.asarray(dirs, dtype=np.float32)
    elevation = np.arcsin(np.clip(-d[:, 1], -1.0, 1.0))
    out = _STYLES[sky.style](sky, d, elevation, pixel_angle)
    return (np.asarray(out, dtype=np.float32) * np.float32(sky.brightness)).astype(np.float32)
