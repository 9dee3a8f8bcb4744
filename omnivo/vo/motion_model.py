"""The tracker's motion model: constant-velocity prediction of the next pose, and the gate that
rejects an alignment too far from a predicted motion (pyslam's ``motion_model.py`` is the model).

``predict()`` is the last pose moved by the last tracked frame-to-frame step; ``gate_scale()`` says
how much the gate widens around that prediction: :data:`CV_GATE_FACTOR` times the frames since the
last tracked one, infinite while the velocity is unknown (before the first tracked step, or after
an implausible one).  ``update`` takes each frame's pose after the pose graph update.
"""

from __future__ import annotations

import numpy as np

from omnivo.geometry.poses import invert, rotation_angle
from .config import KeyframeConfig, TrackingConfig

CV_GATE_FACTOR = 3.0
"""The constant-velocity prediction gets a gate this many times wider than a prediction from an
alignment (acceleration between frames)."""


class MotionModel:
    """Constant velocity between frames, and the gate of the alignments against a prediction.

    tracking: the gate widths; keyframes: the largest plausible step in one frame (a keyframe's
    motion, ``max_translation_m`` / ``max_rotation_deg``).  Starts at the identity (the first
    frame's pose) with an unknown velocity.
    """

    def __init__(self, tracking: TrackingConfig, keyframes: KeyframeConfig):
        self.tracking = tracking
        self.keyframes = keyframes
        self.T_world_prev = np.eye(4)
        """The previous frame's pose."""
        self.velocity = np.eye(4)
        """T_prev_cur of the last tracked step (identity when unknown)."""
        self.since_tracked = 1
        """Frames since the last tracked one (the gate's scale)."""
        self.velocity_known = False

    def predict(self) -> np.ndarray:
        """T_world_cur of the next frame at constant velocity."""
        return self.T_world_prev @ self.velocity

    def gate_scale(self) -> float:
        """Gate width factor for an alignment predicted by :meth:`predict` (staler after losses)."""
        return CV_GATE_FACTOR * self.since_tracked if self.velocity_known else np.inf

    def gate_rejection(self, T_ref_pred: np.ndarray, T_ref_cur: np.ndarray, gate_scale: float) -> str:
        """Why the alignment ``T_ref_cur`` is farther from the prediction ``T_ref_pred`` than the
        gate (``tracking`` widths × ``gate_scale``), or "" when it is within."""
        D = invert(T_ref_pred) @ T_ref_cur
        dt, dr = float(np.linalg.norm(D[:3, 3])), float(np.degrees(rotation_angle(D[:3, :3])))
        gate = self.tracking
        if dt > gate.gate_translation_m * gate_scale or dr > gate.gate_rotation_deg * gate_scale:
            return f"{dt:.2f} m / {dr:.1f} deg away from the predicted motion"
        return ""

    def update(self, T_world_cur: np.ndarray, tracked: bool) -> None:
        """Take the current frame's pose; a tracked frame's step becomes the velocity."""
        if tracked:
            self._set_velocity(invert(self.T_world_prev) @ T_world_cur)
        else:
            self.since_tracked += 1
        self.T_world_prev = T_world_cur

    def _set_velocity(self, T_prev_cur: np.ndarray) -> None:
        """Keep the last step for the constant-velocity prediction, unless it is implausible (more
        than a keyframe's motion in one frame): then the motion is taken as unknown."""
        kc = self.keyframes
        plausible = (np.linalg.norm(T_prev_cur[:3, 3]) <= kc.max_translation_m
                     and np.degrees(rotation_angle(T_prev_cur[:3, :3])) <= kc.max_rotation_deg)
        self.velocity = T_prev_cur if plausible else np.eye(4)
        self.since_tracked, self.velocity_known = 1, bool(plausible)
