"""Evaluate trajectory files: load both (any supported format) and call :func:`evaluate`."""

from __future__ import annotations

from pathlib import Path

from omnivo.eval.segments import DEFAULT_SEGMENT_LENGTHS_M
from omnivo.eval.trajectory import DEFAULT_DELTA, DEFAULT_MAX_DIFF, TrajectoryMetrics, evaluate
from omnivo.io.trajectory import AUTO, load_trajectory


def evaluate_files(
    gt_path: str | Path,
    est_path: str | Path,
    *,
    fmt: str = AUTO,
    delta: float = DEFAULT_DELTA,
    delta_unit: str = "f",
    align: str = "se3",
    max_diff: float = DEFAULT_MAX_DIFF,
    segment_lengths: tuple[float, ...] = DEFAULT_SEGMENT_LENGTHS_M,
) -> TrajectoryMetrics:
    """Metrics of the estimate file against the ground-truth file.

    fmt: ``"auto"`` (each file's format recognised on its own, e.g. EuRoC csv ground truth with a TUM
    estimate) or one format name for both files.  Other arguments as :func:`evaluate`.
    Raises :class:`InputError` naming the file when one is missing or malformed.
    """
    traj_ref = load_trajectory(gt_path, fmt)
    traj_est = load_trajectory(est_path, fmt)
    return evaluate(
        traj_ref, traj_est, delta=delta, delta_unit=delta_unit, align=align, max_diff=max_diff,
        segment_lengths=segment_lengths,
    )
