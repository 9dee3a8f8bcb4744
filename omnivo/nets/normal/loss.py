"""Training loss of the normal estimator (paper, "Normal Training Stage"): squared angular error.

L = mean over valid pixels of ∠(n, n̄)², the angle in radians.  The angle is
atan2(|n × n̄|, n · n̄) (accurate near 0 and π, unlike acos), with ``CROSS_EPS`` inside the
norm so that the gradient is finite at a perfect prediction.  The loss is invariant to a common
rotation of both normals, so heading-aligned and camera-frame normals give the same value.
"""

from __future__ import annotations

import torch

CROSS_EPS = 1e-8
"""Added (squared) under the cross-product norm; the loss of a perfect prediction is ≈ CROSS_EPS²."""


def angular_error(pred: torch.Tensor, gt: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """Angle (radians) between the vectors of ``pred`` and ``gt`` along ``dim`` (same shape) → (…)."""
    cross = torch.linalg.cross(pred, gt, dim=dim)
    sin = torch.sqrt((cross * cross).sum(dim) + CROSS_EPS ** 2)
    return torch.atan2(sin, (pred * gt).sum(dim))


def squared_angular_loss(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """pred, gt: (B, 3, H, W) unit normals; valid: (B, H, W) bool → scalar mean ∠² over valid pixels.

    Zero (with a zero gradient) when no pixel is valid.
    """
    err2 = angular_error(pred.float(), gt.float()) ** 2
    w = valid.to(err2.dtype)
    return (err2 * w).sum() / w.sum().clamp_min(1.0)
