"""The rig: one value object for everything the cameras' geometry fixes, built once per sequence.

``Rig`` carries the ERP image size and field of view, the baseline, the extrinsics of the top
camera (``R_bottom_top``, ``t_bottom_top``; CONVENTIONS.md "Real rigs") and the masks of both
cameras, and owns the rectification: a non-ideal rig's pairs are rotated into an ideal top-bottom
pair (``geometry.rectify``) before stereo, with the remap tables built once.  ``Rig.ideal`` is
the rectified pair's geometry, what stereo matchers build their tables for.

Every output stays in the ORIGINAL bottom camera: the rectified bottom camera shares its centre,
so depth maps carry over by resampling (``unrectify_depth``) and poses need no change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from .erp import fov_radians
from .rectify import Rectifier

IDEAL_ROTATION_TOLERANCE = 1e-12
"""A rig whose extrinsics are this close to the ideal ones is the ideal rig (no rectification)."""


@dataclass(frozen=True)
class RigGeometry:
    """What per-geometry lookup tables depend on: image size, field of view (degrees or None),
    baseline (m) of an IDEAL top-bottom pair (hashable: a cache key)."""

    height: int
    width: int
    fov_deg: tuple[float, float, float, float] | None
    baseline: float


@dataclass(frozen=True, eq=False)
class Rig:
    """A top-bottom rig.

    height, width: ERP image size (pixels); baseline: |t_bottom_top| (m); fov_deg: [lon_min,
    lon_max, lat_min, lat_max] degrees or None (full sphere); R_bottom_top (3, 3), t_bottom_top (3,):
    the top camera in the bottom camera frame, None = the ideal rig (identity, (0, −baseline, 0));
    mask_top, mask_bottom: (H, W) bool valid pixels, None = every pixel valid.
    """

    height: int
    width: int
    baseline: float
    fov_deg: tuple[float, float, float, float] | None = None
    R_bottom_top: np.ndarray | None = None
    t_bottom_top: np.ndarray | None = None
    mask_top: np.ndarray | None = field(default=None, repr=False)
    mask_bottom: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.fov_deg is not None:
            fov_radians(self.fov_deg)
            object.__setattr__(self, "fov_deg", tuple(float(x) for x in self.fov_deg))
        for name in ("mask_top", "mask_bottom"):
            mask = getattr(self, name)
            if mask is not None:
                mask = np.asarray(mask, dtype=bool)
                if mask.shape != (self.height, self.width):
                    raise ValueError(f"{name} has shape {mask.shape}, the images are {(self.height, self.width)}")
                object.__setattr__(self, name, mask)

    @property
    def extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """(R_bottom_top (3, 3), t_bottom_top (3,)), the ideal ones when none were given."""
        R = np.eye(3) if self.R_bottom_top is None else np.asarray(self.R_bottom_top, dtype=np.float64)
        t = np.array([0.0, -self.baseline, 0.0]) if self.t_bottom_top is None else \
            np.asarray(self.t_bottom_top, dtype=np.float64)
        return R, t

    @property
    def is_ideal(self) -> bool:
        """True when no rectification is needed."""
        R, t = self.extrinsics
        ideal_t = np.array([0.0, -self.baseline, 0.0])
        return bool(np.abs(R - np.eye(3)).max() <= IDEAL_ROTATION_TOLERANCE
                    and np.abs(t - ideal_t).max() <= IDEAL_ROTATION_TOLERANCE * self.baseline)

    @property
    def has_masks(self) -> bool:
        return self.mask_top is not None or self.mask_bottom is not None

    @property
    def ideal(self) -> RigGeometry:
        """The geometry of the (rectified) ideal pair that stereo matches."""
        return RigGeometry(self.height, self.width, self.fov_deg, float(self.baseline))

    @cached_property
    def rectifier(self) -> Rectifier | None:
        """The rectification's remap tables (built on first use), None for the ideal rig."""
        if self.is_ideal:
            return None
        return Rectifier(self.height, self.width, *self.extrinsics, self.fov_deg)

    def valid(self, camera: str) -> np.ndarray:
        """(H, W) bool valid pixels of ``camera`` ("top" or "bottom") in its original image."""
        mask = self.mask_top if camera == "top" else self.mask_bottom
        return np.ones((self.height, self.width), dtype=bool) if mask is None else mask

    def rectify_pair(self, top: np.ndarray, bottom: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Original pair → the ideal pair stereo matches (the same arrays for the ideal rig)."""
        return (top, bottom) if self.rectifier is None else self.rectifier.rectify(top, bottom)

    @cached_property
    def rectified_valid(self) -> dict[str, np.ndarray]:
        """{camera: (H, W) bool} valid pixels of the rectified images: the masks carried over, and
        (partial field of view) only pixels with a source pixel."""
        if self.rectifier is None:
            return {c: self.valid(c) for c in ("top", "bottom")}
        out = {}
        for camera in ("top", "bottom"):
            carried = self.rectifier.rectify_image(self.valid(camera).astype(np.uint8), camera, cv2.INTER_NEAREST)
            out[camera] = (carried > 0) & self.rectifier.valid[camera]
        return out

    def unrectify_depth(self, depth_rect: np.ndarray) -> np.ndarray:
        """Radial depth (H, W) of the rectified bottom camera → that of the original bottom camera
        (same centre, so values carry over; nearest sampling, 0 = invalid)."""
        if self.rectifier is None:
            return depth_rect
        return self.rectifier.unrectify_depth(depth_rect)
