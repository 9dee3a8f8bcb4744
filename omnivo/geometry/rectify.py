"""Rig rectification: rotate two ERP cameras of any relative pose into an ideal top-bottom pair.

A real (or deliberately rotated) rig has a top camera with orientation ``R_bottom_top`` and
centre ``t_bottom_top`` in the BOTTOM camera frame (``p_bottom = R_bottom_top · p_top +
t_bottom_top``).  Rectification rotates both cameras, about their own centres, into one common
frame "rect" whose +y axis points from the top camera centre to the bottom one, so that in the
rectified bottom frame the top camera sits at (0, −B, 0) with the same orientation — the
convention of ``shared/CONVENTIONS.md`` — and epipolar lines are image columns.  Of all such
frames, the one whose z axis is closest to the bottom camera's z axis is chosen (the rectified
images look the same way as the bottom image).

Frames:
- ``bottom``, ``top``: the original cameras.
- ``rect``: the rectified frame; the rectified bottom camera has the bottom camera's centre, the
  rectified top camera the top camera's centre, both with orientation ``rect``.

Because the rectified bottom camera has the same centre as the original bottom camera, the
radial depth of a point is the same in both: a rectified depth map maps back to the original
bottom image by sampling it along the rotated ray (``Rectifier.unrectify_depth``).  Disparity
does not carry over (it depends on the polar angle in the rectified frame): convert rectified
disparity to depth first (``spherical_stereo.disparity_px_to_depth``).  Vectors such as normals
or 3D points rotate with ``R_rect_bottom`` (``Rectifier.unrectify_vectors``).  A pose estimated
for the rectified bottom camera converts as T_world_bottom = T_world_rect · ``T_rect_bottom``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._backend import as_float, is_torch
from .erp import pixel_to_ray, ray_grid, ray_to_pixel
from .poses import is_rotation
from .resample import ErpSampler

CAMERAS = ("top", "bottom")
"""Camera names accepted by the ``camera`` arguments."""

DEGENERATE_SIN = 1e-6
"""If the baseline is within asin(DEGENERATE_SIN) of the bottom z axis, z cannot be kept and the
rectified x axis is kept as close as possible to the bottom x axis instead."""


def _check_rotation(R: np.ndarray, name: str) -> np.ndarray:
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"{name} must be a 3x3 rotation matrix, got shape {R.shape}")
    if not is_rotation(R):
        raise ValueError(f"{name} is not a rotation matrix (orthonormal with det +1)")
    return R


def _rotate(R: np.ndarray, vectors):
    """vectors (*, 3) (numpy or torch) → R · vectors (*, 3)."""
    vectors = as_float(vectors)
    if is_torch(vectors):
        import torch

        R = torch.as_tensor(R, dtype=vectors.dtype, device=vectors.device)
    return vectors @ R.T


@dataclass(frozen=True, eq=False)
class RigRectification:
    """Rotations that rectify a two-camera ERP rig (see the module docstring for the frames).

    R_rect_bottom (3, 3): maps bottom-camera vectors to the rect frame (v_rect = R · v_bottom).
    R_rect_top (3, 3): maps top-camera vectors to the rect frame.
    baseline: distance between the camera centres (metres); the rectified top camera is at
        (0, −baseline, 0) in the rectified bottom frame.
    """

    R_rect_bottom: np.ndarray
    R_rect_top: np.ndarray
    baseline: float

    def R_rect_cam(self, camera: str) -> np.ndarray:
        """R_rect_<camera> (3, 3) for camera "top" or "bottom"."""
        return self.R_rect_top if _camera(camera) == "top" else self.R_rect_bottom

    @property
    def T_rect_bottom(self) -> np.ndarray:
        """(4, 4) transform from the bottom camera frame to the rectified bottom frame (a pure rotation)."""
        T = np.eye(4)
        T[:3, :3] = self.R_rect_bottom
        return T

    def rays_to_rect(self, rays_cam, camera: str):
        """Rays (*, 3) of the original ``camera`` → rays (*, 3) of its rectified camera (numpy or torch).

        For the bottom camera this also maps 3D points (the two frames share their origin).
        """
        return _rotate(self.R_rect_cam(camera), rays_cam)

    def rays_from_rect(self, rays_rect, camera: str):
        """Rays (*, 3) of the rectified ``camera`` → rays (*, 3) of the original camera."""
        return _rotate(self.R_rect_cam(camera).T, rays_rect)

    def pixels_to_rect(self, u, v, camera: str, height: int, width: int, fov_deg=None):
        """ERP index coordinates (*) in the original ``camera`` → index coordinates (u, v) (*) in
        the rectified image of that camera (same size and field of view)."""
        rays = self.rays_to_rect(pixel_to_ray(u, v, width, height, fov_deg), camera)
        return ray_to_pixel(rays, width, height, fov_deg)

    def pixels_from_rect(self, u, v, camera: str, height: int, width: int, fov_deg=None):
        """ERP index coordinates (*) in the rectified ``camera`` image → those in the original image."""
        rays = self.rays_from_rect(pixel_to_ray(u, v, width, height, fov_deg), camera)
        return ray_to_pixel(rays, width, height, fov_deg)


def rectifying_rotations(R_bottom_top, t_bottom_top) -> RigRectification:
    """Rectification of a rig with top camera orientation R_bottom_top (3, 3) and centre
    t_bottom_top (3,) in the bottom camera frame.

    The rect frame has y = (bottom centre − top centre) / B = −t / ‖t‖, z = the bottom z axis
    made orthogonal to y, x = y × z.  Raises ValueError for a zero baseline or a non-rotation.
    """
    R_bottom_top = _check_rotation(R_bottom_top, "R_bottom_top")
    t = np.asarray(t_bottom_top, dtype=np.float64).reshape(3)
    baseline = float(np.linalg.norm(t))
    if not baseline > 0:
        raise ValueError(f"t_bottom_top {t.tolist()} gives a zero baseline")
    y = -t / baseline
    z = np.array([0.0, 0.0, 1.0]) - y[2] * y
    if np.linalg.norm(z) > DEGENERATE_SIN:
        z /= np.linalg.norm(z)
        x = np.cross(y, z)
    else:
        x = np.array([1.0, 0.0, 0.0]) - y[0] * y
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
    R_rect_bottom = np.stack([x, y, z])
    return RigRectification(R_rect_bottom, R_rect_bottom @ R_bottom_top, baseline)


class Rectifier:
    """Cached ERP resampling of a rig's image pairs into (and back from) its rectified pair.

    height, width: ERP image size, shared by inputs and rectified outputs; fov_deg: their field
    of view (None = full sphere).  With a partial field of view, rectified pixels whose ray
    falls outside the original image are 0 and False in ``valid[camera]``.  fixed_point: as in
    ``resample.RemapMaps`` (fast 1/32-pixel fixed-point maps by default).

    Attributes: ``rig`` (RigRectification), ``baseline`` (m), ``valid`` {camera: (H, W) bool}
    (rectified pixels with a source pixel), ``valid_unrectified`` {camera: (H, W) bool}.
    """

    def __init__(self, height: int, width: int, R_bottom_top, t_bottom_top, fov_deg=None,
                 fixed_point: bool = True):
        self.height, self.width, self.fov_deg = int(height), int(width), fov_deg
        self.fixed_point = fixed_point
        self.rig = rectifying_rotations(R_bottom_top, t_bottom_top)
        self.baseline = self.rig.baseline
        grid = ray_grid(self.height, self.width, fov_deg)
        self._to_rect = {c: self._sampler(self.rig.rays_from_rect(grid, c)) for c in CAMERAS}
        self._from_rect = {c: self._sampler(self.rig.rays_to_rect(grid, c)) for c in CAMERAS}
        self.valid = {c: s.valid for c, s in self._to_rect.items()}
        self.valid_unrectified = {c: s.valid for c, s in self._from_rect.items()}

    def _sampler(self, source_rays: np.ndarray) -> ErpSampler:
        u, v = ray_to_pixel(source_rays, self.width, self.height, self.fov_deg)
        return ErpSampler(self.height, self.width, u, v, self.fov_deg, self.fixed_point)

    def rectify(self, top: np.ndarray, bottom: np.ndarray, interpolation: int = cv2.INTER_LINEAR):
        """Original ERP pair (each (H, W[, C])) → rectified pair ``(top_rect, bottom_rect)``."""
        return self.rectify_image(top, "top", interpolation), self.rectify_image(bottom, "bottom", interpolation)

    def rectify_image(self, img: np.ndarray, camera: str, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """One original ERP image (H, W[, C]) of ``camera`` → its rectified image (H, W[, C])."""
        return self._to_rect[_camera(camera)](img, interpolation)

    def unrectify(self, img_rect: np.ndarray, camera: str, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """A rectified image (H, W[, C]) of ``camera`` → resampled in the original camera (H, W[, C])."""
        return self._from_rect[_camera(camera)](img_rect, interpolation)

    def unrectify_depth(self, depth_rect: np.ndarray, interpolation: int = cv2.INTER_NEAREST) -> np.ndarray:
        """Radial depth (H, W) of the rectified bottom camera → radial depth of the original bottom
        camera (H, W) float32, 0 = invalid.  The centres coincide, so values carry over unchanged;
        nearest sampling (default) never blends across depth edges or with invalid zeros."""
        return self.unrectify(np.asarray(depth_rect, dtype=np.float32), "bottom", interpolation)

    def unrectify_vectors(self, vectors_rect: np.ndarray, interpolation: int = cv2.INTER_NEAREST) -> np.ndarray:
        """Per-pixel vectors (H, W, 3) in the rectified bottom frame (normals, 3D points) → the
        original bottom camera's pixels and frame (H, W, 3) float32."""
        sampled = self.unrectify(np.asarray(vectors_rect, dtype=np.float32), "bottom", interpolation)
        return self.rig.rays_from_rect(sampled.astype(np.float64), "bottom").astype(np.float32)


def _camera(camera: str) -> str:
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
    return camera
