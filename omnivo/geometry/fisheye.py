"""Fisheye lens models: pixels ↔ unit rays, batched (numpy), in the conventions of Kalibr and OpenCV.

Lens frame: x right, y down, z along the optical axis (the OpenCV camera frame).  Pixel
coordinates are *index coordinates* (the integer value is a pixel centre, as in ``erp.py`` and
``cv2.remap``), which is what Kalibr's and OpenCV's principal points use.

- :class:`KannalaBrandt`: Kalibr's ``pinhole`` + ``equidistant`` (``equi``), OpenCV's
  ``cv2.fisheye``: r_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸), u = fx · r_d · x / r + cx.
- :class:`DoubleSphere`: Kalibr's ``ds`` (Usenko, Demmel, Cremers 2018), intrinsics
  [xi, alpha, fu, fv, pu, pv].
- :class:`ExtendedUnified`: Kalibr's ``eucm`` (Khomutenko et al. 2016), intrinsics
  [alpha, beta, fu, fv, pu, pv].

Each model has ``project(rays) -> (pixels, valid)`` and ``unproject(pixels) -> (rays, valid)``
(kornia's camera models are the pattern); ``valid`` marks rays the model maps one to one (and
pixels that come from such a ray), nothing about the image bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KB_NEWTON_ITERATIONS = 20
"""Newton steps solving r_d = θ (1 + k1 θ² + …) for θ in :meth:`KannalaBrandt.unproject`
(quadratic convergence from θ = r_d: 5–6 suffice for fisheye-sized coefficients)."""

KB_NEWTON_TOLERANCE = 1e-9
"""|r_d(θ) − r_d| (normalised image units) below which an unprojection counts as converged."""

KB_MONOTONIC_SAMPLES = 4096
"""θ samples in (0, π] searched for the end of the Kannala-Brandt polynomial's monotonic range."""


def angle_from_axis(rays: np.ndarray) -> np.ndarray:
    """Angle (radians) between rays (*, 3) (any non-zero length) and the optical axis +z → (*)."""
    rays = np.asarray(rays, dtype=np.float64)
    return np.arctan2(np.hypot(rays[..., 0], rays[..., 1]), rays[..., 2])


def _normalise(rays: np.ndarray) -> np.ndarray:
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def _to_pixels(lens: "LensModel", mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    """Normalised image-plane coordinates mx, my (*) of a lens → pixels (*, 2): (fx·mx + cx, fy·my + cy)."""
    return np.stack([lens.fx * mx + lens.cx, lens.fy * my + lens.cy], axis=-1)


def _to_plane(lens: "LensModel", pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (*, 2) → the lens's normalised image-plane coordinates (mx, my), (*) each (the inverse
    of :func:`_to_pixels`)."""
    pixels = np.asarray(pixels, dtype=np.float64)
    return (pixels[..., 0] - lens.cx) / lens.fx, (pixels[..., 1] - lens.cy) / lens.fy


@dataclass(frozen=True)
class KannalaBrandt:
    """Kannala-Brandt / equidistant fisheye: focal lengths fx, fy and principal point cx, cy
    (pixels), coefficients k = (k1, k2, k3, k4)."""

    fx: float
    fy: float
    cx: float
    cy: float
    k: tuple[float, float, float, float]

    def distort(self, theta: np.ndarray) -> np.ndarray:
        """θ (*) radians → r_d(θ) = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸) (*)."""
        t2 = theta * theta
        k1, k2, k3, k4 = self.k
        return theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _distort_slope(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        k1, k2, k3, k4 = self.k
        return 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))

    @property
    def max_angle(self) -> float:
        """Largest angle from the axis (radians, ≤ π) up to which r_d(θ) keeps increasing."""
        theta = np.linspace(0.0, math.pi, KB_MONOTONIC_SAMPLES + 1)[1:]
        falling = np.flatnonzero(self._distort_slope(theta) <= 0)
        return float(theta[falling[0] - 1]) if falling.size else math.pi

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rays (*, 3) in the lens frame, any non-zero length → (pixels (*, 2) index coordinates,
        valid (*) bool: angle from the axis within :attr:`max_angle`)."""
        rays = np.asarray(rays, dtype=np.float64)
        x, y = rays[..., 0], rays[..., 1]
        r = np.hypot(x, y)
        theta = np.arctan2(r, rays[..., 2])
        scale = np.where(r > 0, self.distort(theta) / np.where(r > 0, r, 1.0), 0.0)
        return _to_pixels(self, scale * x, scale * y), theta <= self.max_angle

    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (*, 2) index coordinates → (unit rays (*, 3), valid (*) bool: a θ within
        :attr:`max_angle` was found)."""
        mx, my = _to_plane(self, pixels)
        rd = np.hypot(mx, my)
        max_angle = self.max_angle
        theta = np.minimum(rd, max_angle)
        for _ in range(KB_NEWTON_ITERATIONS):
            theta = np.clip(theta - (self.distort(theta) - rd) / self._distort_slope(theta), 0.0, max_angle)
        valid = np.abs(self.distort(theta) - rd) < KB_NEWTON_TOLERANCE
        scale = np.where(rd > 0, np.sin(theta) / np.where(rd > 0, rd, 1.0), 0.0)
        rays = np.stack([scale * mx, scale * my, np.cos(theta)], axis=-1)
        return rays, valid


@dataclass(frozen=True)
class DoubleSphere:
    """Double sphere model: xi (ξ), alpha (α in [0, 1]), focal lengths fx, fy, principal point
    cx, cy (pixels); Kalibr's ``ds`` intrinsics in this order."""

    xi: float
    alpha: float
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def _w2(self) -> float:
        """The projection is valid for z > −w2 · |p| (the paper's eq. 43)."""
        a = self.alpha
        w1 = a / (1 - a) if a <= 0.5 else (1 - a) / a
        return (w1 + self.xi) / math.sqrt(2 * w1 * self.xi + self.xi ** 2 + 1)

    @property
    def max_angle(self) -> float:
        """Largest angle from the axis (radians) the model projects: acos(−w2)."""
        return math.acos(max(-1.0, min(1.0, -self._w2)))

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rays (*, 3) in the lens frame, any non-zero length → (pixels (*, 2), valid (*) bool)."""
        rays = np.asarray(rays, dtype=np.float64)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        d1 = np.linalg.norm(rays, axis=-1)
        zs = self.xi * d1 + z
        d2 = np.sqrt(x * x + y * y + zs * zs)
        denom = self.alpha * d2 + (1 - self.alpha) * zs
        valid = (z > -self._w2 * d1) & (denom > 0)
        denom = np.where(valid, denom, 1.0)
        return _to_pixels(self, x / denom, y / denom), valid

    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (*, 2) → (unit rays (*, 3), valid (*) bool: inside the model's image disc and
        unprojecting to a ray the model projects)."""
        a, xi = self.alpha, self.xi
        mx, my = _to_plane(self, pixels)
        r2 = mx * mx + my * my
        inside = np.ones(r2.shape, bool) if a <= 0.5 else r2 <= 1 / (2 * a - 1)
        root = np.sqrt(np.maximum(1 - (2 * a - 1) * r2, 0.0))
        mz = (1 - a * a * r2) / (a * root + 1 - a)
        factor = (mz * xi + np.sqrt(np.maximum(mz * mz + (1 - xi * xi) * r2, 0.0))) / (mz * mz + r2)
        rays = np.stack([factor * mx, factor * my, factor * mz - xi], axis=-1)
        rays = _normalise(rays)
        return rays, inside & (rays[..., 2] > -self._w2)


@dataclass(frozen=True)
class ExtendedUnified:
    """Extended unified camera model (Khomutenko, Garcia, Martinet 2016): alpha (α in [0, 1]),
    beta (β > 0), focal lengths fx, fy, principal point cx, cy (pixels); Kalibr's ``eucm``
    intrinsics in this order.  u = fx · x / (α ρ + (1 − α) z) + cx with ρ = √(β (x² + y²) + z²);
    β = 1 is the unified model, which is the double sphere with ξ = 0."""

    alpha: float
    beta: float
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def _w(self) -> float:
        """The projection is valid for z > −w · ρ."""
        a = self.alpha
        return a / (1 - a) if a <= 0.5 else (1 - a) / a

    def _rho(self, x, y, z):
        return np.sqrt(self.beta * (x * x + y * y) + z * z)

    @property
    def max_angle(self) -> float:
        """Largest angle from the axis (radians) the model projects (searched on a fine grid)."""
        theta = np.linspace(0.0, math.pi, KB_MONOTONIC_SAMPLES + 1)
        ok = np.cos(theta) > -self._w * self._rho(np.sin(theta), 0.0, np.cos(theta))
        return float(theta[ok][-1])

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rays (*, 3) in the lens frame, any non-zero length → (pixels (*, 2), valid (*) bool)."""
        rays = np.asarray(rays, dtype=np.float64)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        rho = self._rho(x, y, z)
        denom = self.alpha * rho + (1 - self.alpha) * z
        valid = (z > -self._w * rho) & (denom > 0)
        denom = np.where(valid, denom, 1.0)
        return _to_pixels(self, x / denom, y / denom), valid

    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (*, 2) → (unit rays (*, 3), valid (*) bool: inside the model's image disc and
        unprojecting to a ray the model projects)."""
        a, b = self.alpha, self.beta
        mx, my = _to_plane(self, pixels)
        r2 = mx * mx + my * my
        inside = np.ones(r2.shape, bool) if a <= 0.5 else r2 <= 1 / (b * (2 * a - 1))
        root = np.sqrt(np.maximum(1 - (2 * a - 1) * b * r2, 0.0))
        mz = (1 - b * a * a * r2) / (a * root + 1 - a)
        rays = _normalise(np.stack([mx, my, mz], axis=-1))
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        return rays, inside & (z > -self._w * self._rho(x, y, z))


LensModel = KannalaBrandt | DoubleSphere | ExtendedUnified
"""A lens model: anything with ``project``, ``unproject`` and ``max_angle``."""
