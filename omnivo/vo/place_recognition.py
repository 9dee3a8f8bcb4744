"""Place recognition for full-sphere ERP keyframes: a heading-invariant descriptor whose phase gives
the yaw, and a bounded keyframe database (pure numpy; groundwork of the loop-closure issue).

A revisit may face any way.  Turning the rig about its vertical axis (the camera's y axis) shifts
an ERP image along its columns, circularly, and leaves each row's Fourier magnitudes along
longitude unchanged: the descriptor is those magnitudes (harmonics 1 … ``harmonics``) of a small
grey image of the band ``|lat| ≤ max_abs_lat_deg``, each row's mean removed, L2-normalised.  The
phases tell the shift: the circular cross-correlation of two descriptors' spectra peaks at it
(``longitude_shift``), which initialises the verification's alignment (``yaw_rotation``).

Frames: for a camera ``b`` turned against ``a`` by R_a_b = R_y(ψ) (``geometry.normals`` /
CONVENTIONS.md's R_y), a scene point at longitude λ in ``a`` is at λ − ψ in ``b``: image b is
image a shifted by −ψ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from omnivo.geometry.erp import lat_range


@dataclass(frozen=True)
class DescriptorConfig:
    """Settings of ``describe``."""

    rows: int = 16
    """Rows of the small image (the latitude band)."""
    columns: int = 128
    """Columns of the small image (the full longitude)."""
    harmonics: int = 24
    """Fourier harmonics along longitude kept per row (1 … harmonics)."""
    max_abs_lat_deg: float = 60.0
    """The band used: the poles hold the rig's own body and little of the place."""
    upsample: int = 8
    """The cross-correlation of ``longitude_shift`` is evaluated on columns × upsample longitudes."""


@dataclass(frozen=True, eq=False)
class PlaceDescriptor:
    """magnitude: (rows · harmonics,) float32, L2-normalised, heading-invariant;
    spectrum: (rows, harmonics) complex64, the harmonics themselves (their phases give the yaw)."""

    magnitude: np.ndarray
    spectrum: np.ndarray


def describe(grey: np.ndarray, cfg: DescriptorConfig = DescriptorConfig()) -> PlaceDescriptor:
    """Full-sphere ERP grey image (H, W) (or RGB (H, W, 3)) → :class:`PlaceDescriptor`."""
    img = np.asarray(grey)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    h = img.shape[0]
    half_band = int(round(math.radians(cfg.max_abs_lat_deg) / lat_range() * h))
    band = img[h // 2 - half_band:h // 2 + half_band].astype(np.float32)
    small = cv2.resize(band, (cfg.columns, cfg.rows), interpolation=cv2.INTER_AREA)
    small -= small.mean(axis=1, keepdims=True)
    spectrum = np.fft.rfft(small, axis=1)[:, 1:cfg.harmonics + 1].astype(np.complex64)
    magnitude = np.abs(spectrum).ravel()
    norm = float(np.linalg.norm(magnitude))
    return PlaceDescriptor((magnitude / norm if norm > 0 else magnitude).astype(np.float32), spectrum)


def similarity(a: PlaceDescriptor, b: PlaceDescriptor) -> float:
    """Cosine similarity of two descriptors' magnitudes, in [0, 1] (1 = the same place, any heading)."""
    return float(a.magnitude @ b.magnitude)


def longitude_shift(a: PlaceDescriptor, b: PlaceDescriptor, cfg: DescriptorConfig = DescriptorConfig()) -> float:
    """The longitude shift s (rad, in (−π, π]) with b(λ) ≈ a(λ − s): the peak of the circular
    cross-correlation of the two images' bands, from their spectra (parabolic sub-sample peak)."""
    n = cfg.columns * cfg.upsample
    cross = np.zeros(n // 2 + 1, dtype=np.complex128)
    cross[1:cfg.harmonics + 1] = np.sum(np.conj(a.spectrum) * b.spectrum, axis=0)
    corr = np.fft.irfft(cross, n)
    k = int(np.argmax(corr))
    left, mid, right = corr[k - 1], corr[k], corr[(k + 1) % n]
    denom = left - 2 * mid + right
    offset = 0.5 * (left - right) / denom if denom != 0 else 0.0
    shift = (k + offset) * 2 * math.pi / n
    return float(math.remainder(shift, 2 * math.pi))


def yaw_rotation(shift_rad: float) -> np.ndarray:
    """R_a_b (3, 3) of a camera b turned about its vertical axis so that b(λ) = a(λ − shift): ψ = −shift."""
    psi = -shift_rad
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass
class KeyframeDatabase:
    """Descriptors of keyframes, searchable; memory is bounded by ``capacity`` (the oldest go first).

    ``add(index, descriptor)``; ``query(descriptor, before=i, skip_recent=n, top=k)`` → the k most
    similar keyframes older than ``i − n``, as (index, similarity), best first."""

    capacity: int = 100_000
    indices: list[int] = field(default_factory=list)
    descriptors: list[PlaceDescriptor] = field(default_factory=list)

    def add(self, index: int, descriptor: PlaceDescriptor) -> None:
        self.indices.append(int(index))
        self.descriptors.append(descriptor)
        if len(self.indices) > self.capacity:
            del self.indices[0], self.descriptors[0]

    def __len__(self) -> int:
        return len(self.indices)

    def nbytes(self) -> int:
        """Bytes held by the descriptors (magnitudes and spectra)."""
        return sum(d.magnitude.nbytes + d.spectrum.nbytes for d in self.descriptors)

    def query(self, descriptor: PlaceDescriptor, before: int, skip_recent: int = 0, top: int = 5) -> list:
        keep = [i for i, idx in enumerate(self.indices) if idx < before - skip_recent]
        if not keep:
            return []
        mags = np.stack([self.descriptors[i].magnitude for i in keep])
        scores = mags @ descriptor.magnitude
        order = np.argsort(-scores)[:top]
        return [(self.indices[keep[j]], float(scores[j])) for j in order]
