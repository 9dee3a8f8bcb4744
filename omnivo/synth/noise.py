"""Solid (3D) noise for procedural textures: periodic spectral volumes and lattice hashing.

Noise is looked up in small periodic volumes made once by spectral synthesis (filtered white
noise, fixed seed), so a lookup is one vectorised trilinear interpolation: fast enough to texture
every pixel of a 512×256 pair in a few milliseconds.  Points are (3, N) arrays (one contiguous
row per axis: fast); coordinates are in *feature units*: the ``low`` band has features of about
one unit, the ``high`` band about a quarter unit.  ``fbm(p, filter_width)`` fades the high band
out where a pixel covers more than a fraction of its features (anti-aliasing by band-limiting).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

VOLUME_SIZE = 64
"""Grid cells per side of a periodic noise volume (power of two)."""
UNITS_PER_PERIOD = 8.0
"""Feature units covered by one period of a volume (8 grid cells per unit)."""
NOISE_SEED = 0x5EED
"""Fixed seed of the noise volumes: textures depend only on the scene seed."""
LOW_BAND = (1.0, UNITS_PER_PERIOD)
"""Spatial frequencies (cycles per period) of the low band: features ≥ 1 unit."""
HIGH_BAND = (UNITS_PER_PERIOD, 3.5 * UNITS_PER_PERIOD)
"""Frequencies of the high band: features of ~0.3–1 unit (below the grid's Nyquist limit)."""
SPECTRAL_SLOPE = 1.8
"""Amplitude ∝ k^-slope: a natural (fractal) spectrum."""
HIGH_BAND_GAIN = 0.45
"""Weight of the high band in ``fbm`` relative to the unit-std low band."""
HIGH_BAND_FADE = (0.08, 0.3)
"""Filter widths (feature units) over which the high band fades from full to zero."""
_HASH_PRIMES = (73856093, 19349663, 83492791)


@dataclass(frozen=True)
class NoiseVolumes:
    """Periodic noise volumes, flattened: each (VOLUME_SIZE³,) float32 with zero mean, unit std."""

    low: np.ndarray
    high: np.ndarray
    warp: np.ndarray


def _spectral_volume(rng: np.random.Generator, band: tuple[float, float]) -> np.ndarray:
    n = VOLUME_SIZE
    spectrum = np.fft.rfftn(rng.standard_normal((n, n, n)))
    k = np.sqrt(np.fft.fftfreq(n, 1.0 / n)[:, None, None] ** 2
                + np.fft.fftfreq(n, 1.0 / n)[None, :, None] ** 2
                + np.fft.rfftfreq(n, 1.0 / n)[None, None, :] ** 2)
    in_band = (k >= band[0]) & (k <= band[1])
    amp = np.where(in_band, np.maximum(k, 1.0) ** -SPECTRAL_SLOPE, 0.0)
    vol = np.fft.irfftn(spectrum * amp, s=(n, n, n), axes=(0, 1, 2))
    vol = (vol - vol.mean()) / vol.std()
    return vol.astype(np.float32).ravel()


@lru_cache(maxsize=1)
def volumes() -> NoiseVolumes:
    """The process-wide noise volumes (built once, deterministic)."""
    rng = np.random.default_rng(NOISE_SEED)
    return NoiseVolumes(low=_spectral_volume(rng, LOW_BAND), high=_spectral_volume(rng, HIGH_BAND),
                        warp=_spectral_volume(rng, LOW_BAND))


def lookup(volume: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Trilinear periodic lookup.  volume: flat (VOLUME_SIZE³,); points: (3, N) feature units → (N,)."""
    n = VOLUME_SIZE
    q = np.asarray(points, dtype=np.float32) * np.float32(n / UNITS_PER_PERIOD)
    f = np.floor(q)
    w = q - f
    i0 = f.astype(np.int32) & (n - 1)
    i1 = (i0 + 1) & (n - 1)
    x0, x1 = i0[0] * (n * n), i1[0] * (n * n)
    y0, y1 = i0[1] * n, i1[1] * n
    z0, z1 = i0[2], i1[2]
    wx, wy, wz = w[0], w[1], w[2]

    def edge(xo, yo):
        base = xo + yo
        a = np.take(volume, base + z0)
        return a + (np.take(volume, base + z1) - a) * wz

    e00, e01, e10, e11 = edge(x0, y0), edge(x0, y1), edge(x1, y0), edge(x1, y1)
    c0 = e00 + (e01 - e00) * wy
    c1 = e10 + (e11 - e10) * wy
    return c0 + (c1 - c0) * wx


def high_band_weight(filter_width: np.ndarray) -> np.ndarray:
    """Weight (N,) in [0, 1] of the high band for a pixel footprint ``filter_width`` (feature units)."""
    lo, hi = HIGH_BAND_FADE
    return np.clip((hi - np.asarray(filter_width, dtype=np.float32)) / (hi - lo), 0.0, 1.0)


def fbm(points: np.ndarray, filter_width: np.ndarray, detail: float = 1.0) -> np.ndarray:
    """Fractal noise (N,) ≈ zero mean, std ≈ 1, at points (3, N) feature units.

    ``detail`` scales the high band; the band fades out where ``filter_width`` (N,) is large.
    """
    v = volumes()
    out = lookup(v.low, points)
    weight = high_band_weight(filter_width) * np.float32(HIGH_BAND_GAIN * detail)
    active = weight > 0
    if np.any(active):
        out[active] += weight[active] * lookup(v.high, points[:, active])
    return out


def smooth(points: np.ndarray) -> np.ndarray:
    """Low-band noise only (N,), for masks and smooth variations (never aliases at sane scales)."""
    return lookup(volumes().low, points)


def warp(points: np.ndarray, amount: float) -> np.ndarray:
    """Domain warp: points (3, N) displaced by ``amount`` × a smooth vector noise field → (3, N)."""
    v = volumes().warp
    p = np.asarray(points, dtype=np.float32)
    d = np.stack([lookup(v, p), lookup(v, p + np.float32(2.7)), lookup(v, p + np.float32(5.3))], axis=0)
    return p + np.float32(amount) * d


def cell_hash(cells: np.ndarray, salt: int = 0) -> np.ndarray:
    """Integer lattice cells (3, N) → pseudo-random values (N,) uniform in [0, 1)."""
    c = np.asarray(cells, dtype=np.int64)
    h = (c[0] * _HASH_PRIMES[0]) ^ (c[1] * _HASH_PRIMES[1]) ^ (c[2] * _HASH_PRIMES[2])
    h = h ^ np.int64(salt * 2654435761)
    h = (h ^ (h >> 13)) * np.int64(1274126177)
    h = h ^ (h >> 16)
    return ((h & 0xFFFFFF).astype(np.float32)) / np.float32(0x1000000)
