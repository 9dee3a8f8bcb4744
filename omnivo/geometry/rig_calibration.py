"""Top-bottom rig self-calibration from matched rays: ``R_bottom_top`` and the baseline direction.

A scene point seen along ``rays_top`` (top camera frame) and ``rays_bottom`` (bottom camera frame)
satisfies, with ``p_bottom = R_bottom_top · p_top + t_bottom_top`` (``shared/CONVENTIONS.md``),
the spherical epipolar (coplanarity) constraint

    ray_bottom · (t × R · ray_top) = 0,

that is ``ray_bottomᵀ E ray_top = 0`` with the essential matrix ``E = [t]× R``.  Images fix the
rotation (3 degrees of freedom) and the direction of t (2); its length is the measured baseline.

The residual of a match is the signed angle (rad, small-angle: its sine) between the bottom ray
and the epipolar plane spanned by t and ``R · ray_top``.  For a point at infinity the two rays
are parallel after rotation and the residual is zero for every t: a scene that is all far away
fixes the rotation but not the baseline direction, which the estimate's covariance then shows.

Pipeline: ``ransac_essential`` (8-point on unit rays, the candidate nearest the ideal rig) →
``refine_rig`` (Gauss-Newton on the 5 degrees of freedom, Cauchy-weighted, with a covariance) →
``check_observable``.  ``column_misalignment_px`` validates: the longitude difference of the
matched rays after rectification, in ERP pixels (zero for a perfect calibration and exact matches).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .erp import ray_to_lonlat
from .poses import exp_so3, log_so3, rotation_angle
from .rectify import rectifying_rotations

IDEAL_BASELINE_DIRECTION = np.array([0.0, -1.0, 0.0])
"""Direction of t_bottom_top of the ideal rig: the top camera straight above (y points down)."""

MIN_SAMPLE = 8
"""Matches per RANSAC sample (the linear 8-point solution)."""

JACOBIAN_STEP = 1e-6
"""Central-difference step (rad) of the refinement's Jacobian."""


class RigCalibrationError(ValueError):
    """The matches cannot determine the rig: too few, or a part of the answer is unobservable."""


@dataclass(frozen=True)
class RigCalibrationConfig:
    """Settings of the rig self-calibration (angles in radians unless named otherwise)."""

    ransac_iterations: int = 300
    """8-point samples drawn by ``ransac_essential``."""
    inlier_threshold: float = 6e-3
    """Largest |epipolar residual| (rad) of an inlier; 6e-3 rad is about 0.5 px at 512×256."""
    kernel_scale: float = 2e-3
    """Cauchy kernel scale (rad) of the refinement's weights."""
    max_iterations: int = 30
    """Gauss-Newton iterations at most."""
    tolerance: float = 1e-10
    """Stop when the step's norm (rad) falls below this."""
    min_matches: int = 100
    """Fewer inlier matches than this: refuse."""
    max_rotation_std_deg: float = 0.05
    """Refuse when the rotation's standard deviation (largest axis, degrees) exceeds this."""
    max_direction_std_deg: float = 0.5
    """Refuse when the baseline direction's standard deviation (largest axis, degrees) exceeds this."""
    min_pole_angle_deg: float = 10.0
    """Matches whose rays lie within this angle of the baseline axis are dropped: the epipolar
    plane is undefined along the baseline."""
    seed: int = 0
    """RANSAC's random seed (the estimate is reproducible)."""


@dataclass(frozen=True, eq=False)
class RigEstimate:
    """An estimated rig.

    R_bottom_top (3, 3); t_direction (3,) unit vector of t_bottom_top; covariance (5, 5) of the
    right perturbation (δω (rad, R ← R · Exp(δω)), δt (rad, along ``tangent_basis``)); inliers
    (N,) bool over the input matches; residuals (N,) rad at the estimate.
    """

    R_bottom_top: np.ndarray
    t_direction: np.ndarray
    covariance: np.ndarray
    inliers: np.ndarray
    residuals: np.ndarray
    tangent_basis: np.ndarray = field(repr=False)

    @property
    def rotation_std_deg(self) -> float:
        """Largest standard deviation (degrees) of the rotation over any axis."""
        return float(np.degrees(np.sqrt(np.linalg.eigvalsh(self.covariance[:3, :3]).max())))

    @property
    def direction_std_deg(self) -> float:
        """Largest standard deviation (degrees) of the baseline direction."""
        return float(np.degrees(np.sqrt(np.linalg.eigvalsh(self.covariance[3:, 3:]).max())))

    @property
    def rotation_deg(self) -> float:
        """Angle (degrees) by which the top camera is turned against the bottom one."""
        return float(np.degrees(rotation_angle(self.R_bottom_top)))

    def t_bottom_top(self, baseline: float) -> np.ndarray:
        """t_bottom_top (3,) for a baseline length (metres)."""
        return baseline * self.t_direction


def epipolar_residuals(R_bottom_top, t_direction, rays_top, rays_bottom) -> np.ndarray:
    """Signed angle (rad, sine) of each bottom ray from its epipolar plane.

    R_bottom_top: (3, 3); t_direction: (3,); rays_top, rays_bottom: (N, 3) unit rays → (N,).
    """
    normals = np.cross(np.asarray(t_direction, dtype=np.float64), rays_top @ np.asarray(R_bottom_top).T)
    norm = np.linalg.norm(normals, axis=-1)
    return np.einsum("ni,ni->n", rays_bottom, normals) / np.maximum(norm, np.finfo(float).tiny)


def essential_from_rays(rays_top, rays_bottom) -> np.ndarray:
    """Linear (8-point) essential matrix from N ≥ 8 matched unit rays (N, 3) → E (3, 3) with
    singular values (1, 1, 0), so that ray_bottomᵀ E ray_top ≈ 0."""
    A = np.einsum("ni,nj->nij", rays_bottom, rays_top).reshape(len(rays_top), 9)
    E = np.linalg.svd(A)[2][-1].reshape(3, 3)
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def decompose_essential(E) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four (R, t_direction) pairs with E ∝ [t]× R."""
    U, _, Vt = np.linalg.svd(E)
    U = U * np.sign(np.linalg.det(U))
    Vt = Vt * np.sign(np.linalg.det(Vt))
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    rotations = (U @ W @ Vt, U @ W.T @ Vt)
    return [(R, sign * U[:, 2]) for R in rotations for sign in (1.0, -1.0)]


def _nearest_to_ideal(E) -> tuple[np.ndarray, np.ndarray]:
    """Of E's four decompositions, the one nearest the ideal rig (small rotation, t ≈ (0, −1, 0)).

    A rig that is off by a few degrees is far nearer the ideal than any of the other three
    (turned by 180°, or with t reversed), which stands in for the cheirality test."""
    def distance(candidate):
        R, t = candidate
        return rotation_angle(R) + np.arccos(np.clip(t @ IDEAL_BASELINE_DIRECTION, -1.0, 1.0))
    return min(decompose_essential(E), key=distance)


def ransac_essential(rays_top, rays_bottom, config: RigCalibrationConfig = RigCalibrationConfig()):
    """RANSAC over 8-point samples → (R_bottom_top (3, 3), t_direction (3,), inliers (N,) bool).

    Raises RigCalibrationError with fewer than ``config.min_matches`` matches or inliers."""
    n = len(rays_top)
    if n < max(config.min_matches, MIN_SAMPLE):
        raise RigCalibrationError(f"too few matches: {n} (at least {config.min_matches} needed)")
    rng = np.random.default_rng(config.seed)
    best = (-1, None, None, None)
    for _ in range(config.ransac_iterations):
        sample = rng.choice(n, MIN_SAMPLE, replace=False)
        R, t = _nearest_to_ideal(essential_from_rays(rays_top[sample], rays_bottom[sample]))
        inliers = np.abs(epipolar_residuals(R, t, rays_top, rays_bottom)) < config.inlier_threshold
        if inliers.sum() > best[0]:
            best = (int(inliers.sum()), R, t, inliers)
    count, R, t, inliers = best
    if count < config.min_matches:
        raise RigCalibrationError(f"too few matches agree on one rig: {count} inliers of {n} "
                                  f"(at least {config.min_matches} needed)")
    return R, t, inliers


def tangent_basis(direction) -> np.ndarray:
    """Two orthonormal vectors (2, 3) perpendicular to the unit vector ``direction`` (3,)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    a = np.cross(direction, helper)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(direction, a)])


def _perturb(R, t, basis, delta):
    """(R · Exp(δω), t rotated by δt along the tangent basis) for δ = (δω, δt) (5,)."""
    t_new = t + basis.T @ delta[3:]
    return R @ exp_so3(delta[:3]), t_new / np.linalg.norm(t_new)


def _jacobian(R, t, basis, rays_top, rays_bottom) -> np.ndarray:
    """Central-difference Jacobian (N, 5) of the residuals at (R, t)."""
    columns = []
    for k in range(5):
        step = np.zeros(5)
        step[k] = JACOBIAN_STEP
        plus = epipolar_residuals(*_perturb(R, t, basis, step), rays_top, rays_bottom)
        minus = epipolar_residuals(*_perturb(R, t, basis, -step), rays_top, rays_bottom)
        columns.append((plus - minus) / (2 * JACOBIAN_STEP))
    return np.stack(columns, axis=-1)


def _cauchy_weights(residuals, scale: float) -> np.ndarray:
    return 1.0 / (1.0 + (residuals / scale) ** 2)


def robust_sigma(residuals) -> float:
    """Standard deviation of residuals from their median absolute deviation (1.4826 · MAD)."""
    return float(1.4826 * np.median(np.abs(residuals - np.median(residuals))))


def refine_rig(R0, t0, rays_top, rays_bottom, inliers,
               config: RigCalibrationConfig = RigCalibrationConfig()) -> RigEstimate:
    """Gauss-Newton refinement of (R, t direction) over the inlier matches, Cauchy-weighted.

    The covariance is σ² (JᵀWJ)⁻¹ at the estimate, with σ the robust spread of the inlier
    residuals (the Gauss-Newton approximation of the weighted least-squares covariance).
    """
    R, t = np.asarray(R0, dtype=np.float64), np.asarray(t0, dtype=np.float64) / np.linalg.norm(t0)
    top, bottom = rays_top[inliers], rays_bottom[inliers]
    for _ in range(config.max_iterations):
        basis = tangent_basis(t)
        r = epipolar_residuals(R, t, top, bottom)
        J = _jacobian(R, t, basis, top, bottom)
        w = _cauchy_weights(r, config.kernel_scale)
        H = J.T @ (w[:, None] * J)
        delta = -np.linalg.lstsq(H, J.T @ (w * r), rcond=None)[0]
        R, t = _perturb(R, t, basis, delta)
        if np.linalg.norm(delta) < config.tolerance:
            break
    basis = tangent_basis(t)
    r = epipolar_residuals(R, t, top, bottom)
    J = _jacobian(R, t, basis, top, bottom)
    H = J.T @ (_cauchy_weights(r, config.kernel_scale)[:, None] * J)
    covariance = robust_sigma(r) ** 2 * np.linalg.pinv(H)
    residuals = epipolar_residuals(R, t, rays_top, rays_bottom)
    return RigEstimate(R, t, covariance, inliers.copy(), residuals, basis)


def check_observable(estimate: RigEstimate, config: RigCalibrationConfig = RigCalibrationConfig()) -> None:
    """Raise RigCalibrationError naming the part the matches do not determine."""
    if estimate.rotation_std_deg > config.max_rotation_std_deg:
        raise RigCalibrationError(
            f"the rotation is not determined: its uncertainty is {estimate.rotation_std_deg:.3f}° "
            f"(at most {config.max_rotation_std_deg}° accepted); use more frames or more texture")
    if estimate.direction_std_deg > config.max_direction_std_deg:
        raise RigCalibrationError(
            f"the baseline direction is not determined: its uncertainty is "
            f"{estimate.direction_std_deg:.2f}° (at most {config.max_direction_std_deg}° accepted); "
            "the scene is too far away for the translation to show (use frames with near objects)")


def away_from_baseline(rays_top, rays_bottom, config: RigCalibrationConfig = RigCalibrationConfig()) -> np.ndarray:
    """(N,) bool: both rays further than ``min_pole_angle_deg`` from the (ideal) baseline axis."""
    limit = np.cos(np.radians(config.min_pole_angle_deg))
    return (np.abs(rays_top @ IDEAL_BASELINE_DIRECTION) < limit) & (np.abs(rays_bottom @ IDEAL_BASELINE_DIRECTION) < limit)


def calibrate_rig(rays_top, rays_bottom, config: RigCalibrationConfig = RigCalibrationConfig()) -> RigEstimate:
    """Matched unit rays (N, 3) of the top and bottom cameras → the checked ``RigEstimate``.

    Matches near the baseline axis are dropped (their ``inliers`` entry is False)."""
    rays_top = np.asarray(rays_top, dtype=np.float64)
    rays_bottom = np.asarray(rays_bottom, dtype=np.float64)
    usable = away_from_baseline(rays_top, rays_bottom, config)
    R, t, inliers_used = ransac_essential(rays_top[usable], rays_bottom[usable], config)
    inliers = np.zeros(len(rays_top), dtype=bool)
    inliers[np.flatnonzero(usable)[inliers_used]] = True
    estimate = refine_rig(R, t, rays_top, rays_bottom, inliers, config)
    check_observable(estimate, config)
    return estimate


def column_misalignment_px(R_bottom_top, t_direction, rays_top, rays_bottom, width: int) -> np.ndarray:
    """Longitude difference (ERP pixels of an image ``width`` wide) of matched rays (N, 3) after
    rectification with the given rig → (N,): the column misalignment that stereo sees."""
    rect = rectifying_rotations(R_bottom_top, t_direction)
    lon_top, _ = ray_to_lonlat(rect.rays_to_rect(rays_top, "top"))
    lon_bottom, _ = ray_to_lonlat(rect.rays_to_rect(rays_bottom, "bottom"))
    difference = np.angle(np.exp(1j * (lon_bottom - lon_top)))
    return difference * width / (2 * np.pi)


def axis_angle_deg(R) -> tuple[np.ndarray, float]:
    """Rotation (3, 3) → (unit axis (3,), angle in degrees); axis (0, 0, 0) for the identity."""
    omega = log_so3(np.asarray(R, dtype=np.float64))
    angle = float(np.linalg.norm(omega))
    return (omega / angle if angle > 0 else np.zeros(3)), float(np.degrees(angle))


def direction_error_deg(a, b) -> float:
    """Angle (degrees) between two directions (3,)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))

