"""Trajectory metrics on evo trajectories: RTE, RRE, RPE (relative), ATE (absolute), segment drift.

The figures equal those of evo's command-line tools with their defaults (evo 1.38; see
``evo/cli/rpe.py``, ``evo/cli/ape.py``, ``evo/main_rpe.py``, ``evo/main_ape.py``):

- Association: two timed trajectories are matched with ``evo.core.sync.associate_trajectories``
  (nearest timestamp, ``max_diff`` seconds, as ``evo_* tum --t_max_diff``).  When either side has no
  timestamps (KITTI), poses are associated by index and both must have the same number of poses.
- RTE = ``evo_rpe tum GT EST -r trans_part -d DELTA -u f|m``: for consecutive pose pairs (i, j)
  ``DELTA`` apart, E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) with Q = ground truth, P = estimate; RTE = ‖t(E)‖ (m).
  With ``delta_unit="m"`` the pairs are cut every ``DELTA`` metres of the *estimate's* path (evo's
  default, ``pairs_from_reference=False``).
- RRE = the same pairs with ``-r angle_deg``: the rotation angle of E in degrees.
- RPE (full) = the same pairs with ``-r full``: ‖E − I‖ (Frobenius norm of the 4×4 difference, unitless);
  ‖E − I‖² = ‖t(E)‖² + 4 (1 − cos θ(E)) ≈ RTE² + 2 θ², θ in radians.
- ATE = ``evo_ape tum GT EST -a`` (``align="se3"``), ``-as`` (``"sim3"``) or no flag (``"none"``):
  the Umeyama-aligned estimate's position error ‖p_est − p_gt‖ (m) at every matched pose.
- Segment drift = the KITTI odometry benchmark's t_rel (%) and r_rel (deg / 100 m) over segments of
  ``segment_lengths`` metres of ground-truth path (:mod:`omnivo.eval.segments`).
- The relative errors (RTE, RRE, RPE, segment drift) do not change under an SE(3) alignment, so for
  ``"se3"`` and ``"none"`` they are computed on the estimate as given (= ``evo_rpe`` without ``-a``);
  with ``"sim3"`` they are computed after the scale correction (= ``evo_rpe ... -as``).

Statistics are evo's: rmse = √mean(e²), mean, median, max, over the per-pair (RTE, RRE, RPE) or
per-pose (ATE) errors.  Nothing here reads files or plots; the caller's trajectories are not modified.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from omnivo.errors import InputError
from omnivo.eval.segments import DEFAULT_SEGMENT_LENGTHS_M, SegmentDrift, segment_drift

if TYPE_CHECKING:
    from evo.core.trajectory import PosePath3D

ALIGN_METHODS = ("se3", "sim3", "none")
DELTA_UNITS = ("f", "m")
"""``f``: delta in frames (pose indices after association); ``m``: metres of travelled path."""
DEFAULT_DELTA = 1
DEFAULT_MAX_DIFF = 0.01
"""Largest timestamp difference (s) of associated poses; evo's ``--t_max_diff`` default."""


@dataclass(frozen=True)
class ErrorStats:
    """Summary of an error series (the unit is the series' unit)."""

    rmse: float
    mean: float
    median: float
    max: float
    count: int
    """Number of errors: pose pairs (RTE, RRE, RPE) or poses (ATE)."""

    @classmethod
    def from_values(cls, values: np.ndarray) -> ErrorStats:
        """values: (M,), M ≥ 1."""
        values = np.asarray(values, dtype=np.float64)
        return cls(
            rmse=float(np.sqrt(np.mean(values**2))),
            mean=float(np.mean(values)),
            median=float(np.median(values)),
            max=float(np.max(values)),
            count=int(values.size),
        )

    def to_dict(self) -> dict[str, float | int]:
        return {"rmse": self.rmse, "mean": self.mean, "median": self.median, "max": self.max, "count": self.count}


@dataclass(frozen=True)
class ErrorSeries:
    """Per-pair or per-pose errors with the time of each (for plots) and their statistics."""

    values: np.ndarray
    """(M,) errors."""
    stamps: np.ndarray
    """(M,) time of each error: the estimate's timestamp (s) of the pose, or of the later pose of a
    pair; the pose index when the trajectories have no timestamps (see ``TrajectoryMetrics.timed``)."""
    stats: ErrorStats

    @classmethod
    def from_values(cls, values: np.ndarray, stamps: np.ndarray) -> ErrorSeries:
        values = np.asarray(values, dtype=np.float64)
        return cls(values=values, stamps=np.asarray(stamps, dtype=np.float64), stats=ErrorStats.from_values(values))


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Result of :func:`evaluate`.  ``to_dict()`` is the stable, serialisable summary."""

    rte: ErrorSeries
    """Relative translation error (m) per pose pair."""
    rre: ErrorSeries
    """Relative rotation error (deg) per pose pair."""
    rpe_full: ErrorSeries
    """Relative pose error ‖E − I‖ (unitless) per pose pair: evo's ``full_transformation``."""
    ate: ErrorSeries
    """Absolute translation error (m) per matched pose, after alignment."""
    matched_poses: int
    align: str
    scale: float
    """Scale of the Sim(3) alignment (1.0 for ``se3`` and ``none``)."""
    T_ref_est: np.ndarray
    """(4, 4) similarity applied to the estimate to align it (identity for ``none``)."""
    delta: float
    delta_unit: str
    stamps: np.ndarray
    """(N,) the estimate's timestamps of the matched poses (s), or indices when not ``timed``."""
    timed: bool
    """True when the poses were associated by timestamp, False when by index."""
    ref_xyz: np.ndarray
    """(N, 3) ground-truth positions of the matched poses."""
    est_xyz: np.ndarray
    """(N, 3) aligned estimate positions of the matched poses."""
    segments: SegmentDrift
    """KITTI segment drift; ``segments.available`` is False when the ground-truth path is not longer
    than the shortest segment length."""

    def to_dict(self) -> dict:
        """The summary stored in ``metrics.json`` and in ``run.json`` of ``omnivo run``::

            {"rte_m":    {"rmse", "mean", "median", "max", "count"},   # metres, per pose pair
             "rre_deg":  {"rmse", "mean", "median", "max", "count"},   # degrees, per pose pair
             "rpe_full": {"rmse", "mean", "median", "max", "count"},   # ‖E − I‖, unitless, per pose pair
             "ate_m":    {"rmse", "mean", "median", "max", "count"},   # metres, per matched pose
             "matched_poses": int, "align": "se3" | "sim3" | "none", "scale": float,
             "delta": int (frames) | float (metres), "delta_unit": "f" | "m",
             "segments": SegmentDrift.to_dict()}   # only when the path is longer than the shortest length

        Plain Python numbers only (JSON-ready); keys never change meaning.
        """
        out = {
            "rte_m": self.rte.stats.to_dict(),
            "rre_deg": self.rre.stats.to_dict(),
            "rpe_full": self.rpe_full.stats.to_dict(),
            "ate_m": self.ate.stats.to_dict(),
            "matched_poses": self.matched_poses,
            "align": self.align,
            "scale": self.scale,
            "delta": self.delta,
            "delta_unit": self.delta_unit,
        }
        if self.segments.available:
            out["segments"] = self.segments.to_dict()
        return out


def evaluate(
    traj_ref: PosePath3D,
    traj_est: PosePath3D,
    delta: float = DEFAULT_DELTA,
    delta_unit: str = "f",
    align: str = "se3",
    max_diff: float = DEFAULT_MAX_DIFF,
    segment_lengths: tuple[float, ...] = DEFAULT_SEGMENT_LENGTHS_M,
) -> TrajectoryMetrics:
    """RTE, RRE, RPE, ATE and segment drift of ``traj_est`` against the ground truth ``traj_ref``
    (see the module doc).

    traj_ref, traj_est: evo ``PoseTrajectory3D`` (associated by timestamp) or ``PosePath3D``
    (associated by index).  delta: pair distance in frames (integer) or metres.  segment_lengths:
    metres of ground-truth path for the segment drift.  Raises :class:`InputError` for bad
    arguments, no matched poses, or a degenerate alignment.
    """
    delta = _check_arguments(delta, delta_unit, align, max_diff)
    ref, est, stamps, timed = associate(traj_ref, traj_est, max_diff)
    aligned, T_ref_est, scale = align_trajectory(est, ref, align)
    relative_est = aligned if align == "sim3" else est
    rte, rre, rpe_full = relative_errors(ref, relative_est, delta, delta_unit, stamps)
    ate = ErrorSeries.from_values(np.linalg.norm(aligned.positions_xyz - ref.positions_xyz, axis=1), stamps)
    segments = segment_drift(np.array(ref.poses_se3), np.array(relative_est.poses_se3), segment_lengths)
    return TrajectoryMetrics(
        rte=rte,
        rre=rre,
        rpe_full=rpe_full,
        ate=ate,
        matched_poses=int(ref.num_poses),
        align=align,
        scale=scale,
        T_ref_est=T_ref_est,
        delta=delta,
        delta_unit=delta_unit,
        stamps=stamps,
        timed=timed,
        ref_xyz=np.array(ref.positions_xyz),
        est_xyz=np.array(aligned.positions_xyz),
        segments=segments,
    )


def associate(
    traj_ref: PosePath3D, traj_est: PosePath3D, max_diff: float = DEFAULT_MAX_DIFF
) -> tuple[PosePath3D, PosePath3D, np.ndarray, bool]:
    """Matched copies ``(ref, est, stamps (N,), timed)`` of two trajectories (inputs untouched).

    By nearest timestamp (evo's ``associate_trajectories``) when both have timestamps, else by index
    (equal lengths required); ``stamps`` are the estimate's timestamps, or those of whichever side
    has them, or the indices 0…N−1 (``timed`` False only then).
    """
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    ref_timed, est_timed = isinstance(traj_ref, PoseTrajectory3D), isinstance(traj_est, PoseTrajectory3D)
    if ref_timed and est_timed:
        try:
            ref, est = sync.associate_trajectories(traj_ref, traj_est, max_diff=max_diff)
        except sync.SyncException as exc:
            raise InputError(
                f"no poses of {_name(traj_est, 'estimate')} match {_name(traj_ref, 'ground truth')} in time: {exc}"
            ) from exc
        return ref, est, np.array(est.timestamps, dtype=np.float64), True
    if traj_ref.num_poses != traj_est.num_poses:
        raise InputError(
            f"poses without timestamps are associated by index, but {_name(traj_ref, 'ground truth')} has "
            f"{traj_ref.num_poses} poses and {_name(traj_est, 'estimate')} has {traj_est.num_poses}"
        )
    timed_side = traj_est if est_timed else traj_ref if ref_timed else None
    stamps = np.arange(traj_ref.num_poses, dtype=np.float64) if timed_side is None else timed_side.timestamps
    return copy.deepcopy(traj_ref), copy.deepcopy(traj_est), np.array(stamps, dtype=np.float64), timed_side is not None


def align_trajectory(est: PosePath3D, ref: PosePath3D, align: str) -> tuple[PosePath3D, np.ndarray, float]:
    """Aligned copy of ``est`` (Umeyama on positions, as evo's ``-a`` / ``-as``), the (4, 4) similarity
    applied to it and its scale.  est, ref: matched trajectories of equal length."""
    from evo.core import geometry, lie_algebra

    aligned = copy.deepcopy(est)
    if align == "none":
        return aligned, np.eye(4), 1.0
    try:
        R, t, s = aligned.align(ref, correct_scale=align == "sim3")
    except geometry.GeometryException as exc:
        raise InputError(
            f"cannot {align}-align {_name(est, 'estimate')} to {_name(ref, 'ground truth')}: {exc}"
        ) from exc
    return aligned, lie_algebra.sim3(R, t, s), float(s)


RELATIVE_RELATIONS = ("translation_part", "rotation_angle_deg", "full_transformation")
"""evo ``PoseRelation`` names of RTE, RRE and RPE (full), in the order :func:`relative_errors` returns them."""


def relative_errors(
    ref: PosePath3D, est: PosePath3D, delta: float, delta_unit: str, stamps: np.ndarray
) -> tuple[ErrorSeries, ErrorSeries, ErrorSeries]:
    """(RTE (m), RRE (deg), RPE full (unitless)) of matched trajectories with evo's ``metrics.RPE``;
    stamps: (N,) per pose, each error gets the stamp of the later pose of its pair."""
    from evo.core import filters, metrics
    from evo.core.units import Unit

    unit = {"f": Unit.frames, "m": Unit.meters}[delta_unit]
    series = []
    for name in RELATIVE_RELATIONS:
        rpe = metrics.RPE(metrics.PoseRelation[name], delta, unit)
        try:
            rpe.process_data((ref, est))
        except (filters.FilterException, metrics.MetricsException) as exc:
            raise InputError(
                f"cannot compute relative errors of {_name(est, 'estimate')} with delta {delta} {delta_unit}: {exc}"
            ) from exc
        series.append(ErrorSeries.from_values(rpe.error, stamps[rpe.delta_ids]))
    return tuple(series)


def _check_arguments(delta: float, delta_unit: str, align: str, max_diff: float) -> float:
    if align not in ALIGN_METHODS:
        raise InputError(f"align must be one of {', '.join(ALIGN_METHODS)}, got {align!r}")
    if delta_unit not in DELTA_UNITS:
        raise InputError(f"delta_unit must be one of {', '.join(DELTA_UNITS)}, got {delta_unit!r}")
    if not delta > 0:
        raise InputError(f"delta must be > 0, got {delta}")
    if not max_diff >= 0:
        raise InputError(f"max_diff must be ≥ 0 s, got {max_diff}")
    if delta_unit == "f":
        if float(delta) != int(delta):
            raise InputError(f"delta in frames must be an integer, got {delta}")
        return int(delta)
    return float(delta)


def _name(traj: PosePath3D, role: str) -> str:
    return traj.name or f"the {role}"
