"""``gt``: the sequence's ground-truth depth as a stereo backend (an oracle for the odometry).

``omnivo run SEQ --stereo gt`` separates stereo error from odometry error.  The images cannot give
ground-truth depth, so this backend implements the *frame* protocol: a stereo backend with a
``from_frame(frame, calib)`` method is called with the whole :class:`~omnivo.io.sequence.Frame`
(see :func:`omnivo.stereo.rig_stereo.frame_stereo`); calling it with an image pair is an error.
Registered like the other built-in backends (``omnivo.stereo.load("gt")``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SequenceError
from ..geometry.spherical_stereo import depth_to_disparity_px
from .base import StereoMatcher, StereoResult, register


@dataclass
class GroundTruthConfig:
    uncertainty_px: float = 0.05
    """Disparity σ (px) reported for every valid pixel (rendered depth is exact up to quantisation)."""


@register("gt")
class GroundTruthDepth(StereoMatcher):
    """Returns ``frame.depth_gt`` as a :class:`StereoResult` (disparity from depth, constant σ)."""

    Config = GroundTruthConfig

    def __call__(self, top, bottom, calib) -> StereoResult:
        raise InputError("stereo backend 'gt' reads the sequence's ground-truth depth: it needs the frame "
                         "(use omnivo run --stereo gt, or frame_stereo(matcher, frame, rig))")

    def from_frame(self, frame, calib) -> StereoResult:
        depth = frame.depth_gt
        if depth is None:
            raise SequenceError(f"frame {frame.name}: --stereo gt needs ground-truth depth (depth/{frame.name}.npy)")
        depth = np.asarray(depth, dtype=np.float32)
        valid = np.isfinite(depth) & (depth > 0)
        disparity = depth_to_disparity_px(np.where(valid, depth, 0.0), calib.baseline, calib.fov_deg)
        valid &= disparity > 0
        return StereoResult(
            disparity=np.where(valid, disparity, 0.0).astype(np.float32),
            depth=np.where(valid, depth, 0.0).astype(np.float32),
            uncertainty=np.where(valid, self.config.uncertainty_px, np.inf).astype(np.float32),
            valid=valid,
        )

