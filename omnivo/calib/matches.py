"""Dense matches between the top and bottom images of one frame, for the rig calibration.

Both ERP images are projected onto the four side faces of a cubemap (pinhole views that look
horizontally): there the vertical baseline is parallel to the image plane, a scene point moves
between the bottom and the top face along the face's column by its disparity, and the two local
patches differ by little more than that shift.  (Matched directly in ERP, the latitude change of
the disparity stretches the top patch horizontally at mid latitudes.)  The up and down faces are
not used: there the baseline points at the viewer and a top-bottom rig sees its other camera.

Each face is normalised locally (zero mean, unit spread in a Gaussian window), so that a gain or
white-balance difference between the two cameras does not read as a shift on smooth shading.
Dense DIS optical flow runs from the bottom face to the top face and back; a pixel is a match
when the round trip closes within ``max_round_trip_px`` and its horizontal gradient (what fixes
the position across the epipolar line, the quantity the calibration measures) is strong.

Matching is most precise when the two images are already nearly rectified (no rotation between
the patches): ``calib.sequence`` matches rectified images with the current estimate and iterates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from omnivo.geometry.cubemap import CubemapConfig, CubemapProjector, face_pixel_to_ray

SIDE_FACES = (0, 1, 2, 3)
"""Cubemap faces used: front, right, back, left (``geometry.cubemap.FACE_NAMES``)."""

NORMALISED_MID, NORMALISED_GAIN = 128.0, 40.0
"""Locally normalised faces are stored as uint8 (what DIS takes): MID + GAIN · z, clipped."""

MIN_FLOW_SIDE = 12
"""DIS optical flow needs faces at least this many pixels wide (besides the borders)."""

NORMALISE_FLOOR = 4.0
"""Grey-level spread added to the local standard deviation (keeps flat, noisy areas flat)."""


@dataclass(frozen=True)
class RigMatchConfig:
    """Settings of ``match_top_bottom``."""

    face_fov_deg: float = 100.0
    """Field of view of each side face (degrees; > 90 makes neighbouring faces overlap)."""
    face_scale: float = 1.0
    """Face pixels per ERP pixel at the face centre (face side = scale · W · fov / 360)."""
    smooth_sigma_px: float = 0.7
    """Gaussian smoothing (face pixels) before matching (tames aliasing), 0 = none."""
    normalise_sigma_px: float = 6.0
    """Window (Gaussian σ, face pixels) of the local normalisation."""
    min_gradient: float = 20.0
    """Smallest |horizontal Sobel gradient| (normalised grey levels) of a matched pixel."""
    max_round_trip_px: float = 0.2
    """Largest bottom → top → bottom flow round-trip error (face pixels) of a match."""
    border_px: int = 8
    """Pixels this close to a face edge are not used."""
    step_px: int = 3
    """One candidate pixel per step × step block (neighbouring flow vectors are not independent)."""


def side_face_projector(height: int, width: int, fov_deg=None,
                        config: RigMatchConfig = RigMatchConfig()) -> CubemapProjector:
    """The cubemap projector ``match_top_bottom`` needs for H×W ERP images (build it once)."""
    size = int(round(config.face_scale * width * config.face_fov_deg / 360.0))
    return CubemapProjector(CubemapConfig(face_size=size, fov_deg=config.face_fov_deg), height, width, fov_deg)


def normalise_locally(grey: np.ndarray, sigma: float) -> np.ndarray:
    """Grey image (h, w) → uint8 (h, w) of its local z-score (Gaussian window ``sigma``)."""
    g = grey.astype(np.float32)
    mean = cv2.GaussianBlur(g, (0, 0), sigma)
    var = np.maximum(cv2.GaussianBlur(g * g, (0, 0), sigma) - mean * mean, 0.0)
    z = (g - mean) / np.sqrt(var + NORMALISE_FLOOR ** 2)
    return np.clip(NORMALISED_MID + NORMALISED_GAIN * z + 0.5, 0, 255).astype(np.uint8)


def _faces(img: np.ndarray, projector: CubemapProjector, config: RigMatchConfig) -> list[np.ndarray]:
    img = np.asarray(img)
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    faces = projector.erp_to_faces(grey)
    out = []
    for face in SIDE_FACES:
        f = cv2.GaussianBlur(faces[face], (0, 0), config.smooth_sigma_px) if config.smooth_sigma_px > 0 else faces[face]
        out.append(normalise_locally(f, config.normalise_sigma_px))
    return out


def _candidates(bottom_face: np.ndarray, valid: np.ndarray, config: RigMatchConfig) -> np.ndarray:
    """(n, n) bool: pixels of a face worth matching (strong horizontal gradient, inside, on the grid)."""
    gx = cv2.Sobel(bottom_face.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3)
    ok = (np.abs(gx) > config.min_gradient) & valid
    b = config.border_px
    ok[:b], ok[-b:], ok[:, :b], ok[:, -b:] = False, False, False, False
    grid = np.zeros_like(ok)
    grid[::config.step_px, ::config.step_px] = True
    return ok & grid


def _flow_matches(bottom_face, top_face, candidates, flow, config: RigMatchConfig):
    """Face pixels (x, y) (K,) of the bottom face and their positions (K,) in the top face."""
    n = bottom_face.shape[0]
    y, x = np.mgrid[0:n, 0:n].astype(np.float32)
    forward = flow.calc(bottom_face, top_face, None)
    backward = flow.calc(top_face, bottom_face, None)
    map_x, map_y = x + forward[..., 0], y + forward[..., 1]
    back_x = cv2.remap(backward[..., 0], map_x, map_y, cv2.INTER_LINEAR)
    back_y = cv2.remap(backward[..., 1], map_x, map_y, cv2.INTER_LINEAR)
    round_trip = np.hypot(forward[..., 0] + back_x, forward[..., 1] + back_y)
    inside = (map_x >= 0) & (map_x <= n - 1) & (map_y >= 0) & (map_y <= n - 1)
    keep = candidates & inside & (round_trip < config.max_round_trip_px)
    return x[keep], y[keep], map_x[keep], map_y[keep]


def match_top_bottom(top: np.ndarray, bottom: np.ndarray, projector: CubemapProjector, valid_bottom=None,
                     config: RigMatchConfig = RigMatchConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Top and bottom ERP images (H, W[, 3]) uint8 → matched unit rays (rays_top (N, 3) in the top
    camera frame, rays_bottom (N, 3) in the bottom camera frame).

    projector: ``side_face_projector`` for the images' size; valid_bottom: optional (H, W) bool,
    False where no match may be taken (a mask).  Images too small to match give no matches."""
    if projector.cfg.face_size < MIN_FLOW_SIDE + 2 * config.border_px:
        return np.zeros((0, 3)), np.zeros((0, 3))
    top_faces, bottom_faces = _faces(top, projector, config), _faces(bottom, projector, config)
    valid = projector.face_valid
    if valid_bottom is not None:
        valid = valid & (projector.erp_to_faces(np.asarray(valid_bottom, dtype=np.uint8), cv2.INTER_NEAREST) > 0)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    rays_top, rays_bottom = [], []
    for k, face in enumerate(SIDE_FACES):
        candidates = _candidates(bottom_faces[k], valid[face], config)
        x, y, x_top, y_top = _flow_matches(bottom_faces[k], top_faces[k], candidates, flow, config)
        rays_top.append(face_pixel_to_ray(face, x_top, y_top, projector.cfg))
        rays_bottom.append(face_pixel_to_ray(face, x, y, projector.cfg))
    return np.concatenate(rays_top), np.concatenate(rays_bottom)
