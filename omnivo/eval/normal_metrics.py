"""Surface-normal accuracy (paper, "Normal Evaluation"; the PanoNormal protocol): pure numpy.

Per valid pixel the angular error δ = ∠(n_pred, n_gt) in degrees; over all valid pixels (pooled
over images): mean δ, RMSE of δ, and the share (%) of pixels with δ < 5°, 7.5°, 11.5°, 22.5°, 30°.
The angle is a common-rotation invariant, so camera-frame or heading-aligned normals give the same
figures as long as prediction and ground truth are in the same frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

THRESHOLDS_DEG: tuple[float, ...] = (5.0, 7.5, 11.5, 22.5, 30.0)
"""δ thresholds of the accuracy shares."""
MAX_ERROR_DEG = 180.0
"""Error counted for a valid pixel whose prediction is the zero vector (no prediction)."""
PERCENT = 100.0


def angular_error_deg(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Angle in degrees between vectors: pred, gt (*, 3), any non-zero length → (*).

    A zero-length ``pred`` gives :data:`MAX_ERROR_DEG`.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    sin = np.linalg.norm(np.cross(pred, gt), axis=-1)
    cos = np.sum(pred * gt, axis=-1)
    err = np.degrees(np.arctan2(sin, cos))
    return np.where(np.linalg.norm(pred, axis=-1) > 0, err, MAX_ERROR_DEG)


@dataclass
class NormalMetrics:
    """Pooled accuracy over ``count`` pixels."""

    mean_deg: float
    rmse_deg: float
    within_pct: dict[float, float]
    """Threshold (deg) → share of pixels with δ < threshold, in percent."""
    count: int

    def to_dict(self) -> dict[str, float]:
        out = {"mean_deg": self.mean_deg, "rmse_deg": self.rmse_deg, "count": self.count}
        out.update({f"within_{t:g}_pct": v for t, v in self.within_pct.items()})
        return out


@dataclass
class NormalMetricsAccumulator:
    """Sums over images; ``add`` each image, then ``result()``."""

    thresholds: tuple[float, ...] = THRESHOLDS_DEG
    count: int = 0
    sum_err: float = 0.0
    sum_sq: float = 0.0
    below: list[int] = field(init=False)
    """Pixel count under each threshold."""

    def __post_init__(self) -> None:
        self.below = [0] * len(self.thresholds)

    def add(self, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> None:
        """pred, gt: (*, 3); valid: (*) bool or None.  Pixels whose gt is the zero vector are skipped."""
        gt = np.asarray(gt)
        ok = np.linalg.norm(gt, axis=-1) > 0
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool)
        err = angular_error_deg(np.asarray(pred)[ok], gt[ok])
        self.count += int(err.size)
        self.sum_err += float(err.sum())
        self.sum_sq += float(np.square(err).sum())
        for i, t in enumerate(self.thresholds):
            self.below[i] += int(np.count_nonzero(err < t))

    def merge(self, other: "NormalMetricsAccumulator") -> None:
        """Add the sums of ``other`` (same thresholds): pooling the pixels of both."""
        if tuple(other.thresholds) != tuple(self.thresholds):
            raise ValueError(f"thresholds differ: {other.thresholds} vs {self.thresholds}")
        self.count += other.count
        self.sum_err += other.sum_err
        self.sum_sq += other.sum_sq
        self.below = [a + b for a, b in zip(self.below, other.below)]

    def result(self) -> NormalMetrics:
        """Pooled metrics; NaN figures when no pixel was valid."""
        n = self.count
        if n == 0:
            return NormalMetrics(float("nan"), float("nan"), {t: float("nan") for t in self.thresholds}, 0)
        return NormalMetrics(self.sum_err / n, float(np.sqrt(self.sum_sq / n)),
                             {t: PERCENT * b / n for t, b in zip(self.thresholds, self.below)}, n)


def normal_metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> NormalMetrics:
    """Metrics of one prediction: pred, gt (*, 3), valid (*) bool or None."""
    acc = NormalMetricsAccumulator()
    acc.add(pred, gt, valid)
    return acc.result()
