"""Segment drift: the KITTI odometry benchmark's t_rel (%) and r_rel (deg / 100 m).

The definition is the KITTI odometry devkit's (``evaluate_odometry.cpp``: ``trajectoryDistances``,
``lastFrameFromSegmentLength``, ``calcSequenceErrors``, ``saveStats``), which the common Python
toolboxes (``kitti-odom-eval``'s ``calc_sequence_errors``) reimplement line for line:

- ``dist[i]``: path length of the ground truth from pose 0 to pose i, summed step by step
  (``dist[0] = 0``, ``dist[i] = dist[i−1] + ‖p_i − p_{i−1}‖``).
- Start poses ``first = 0, 10, 20, …`` (``step``; the benchmark's "every second" at 10 Hz).
- For each start and each length L: the segment ends at the FIRST pose ``last ≥ first`` with
  ``dist[last] > dist[first] + L`` (strictly greater; a pause, i.e. repeated positions, does not end
  it); no such pose → no segment for that start and length.
- With Q the ground truth and P the estimate: E = (P_first⁻¹ P_last)⁻¹ (Q_first⁻¹ Q_last);
  t_err = ‖translation(E)‖ / L (m/m), r_err = acos(clamp((trace R(E) − 1) / 2, −1, 1)) / L (rad/m).
- t_rel = 100 · mean(t_err) (%), r_rel = 100 · mean(r_err) · 180/π (deg / 100 m): plain means over
  ALL segments of all lengths pooled (the devkit's ``saveStats``), not a mean of per-length means.
- Per length: the same means over the segments of that length (the devkit's ``tl`` / ``rl`` plots).

E is the inverse of evo's RPE error (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j); both have the same rotation angle and
the same translation norm.  Pure maths on (N, 4, 4) arrays: no I/O, no plotting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnivo.errors import InputError
from omnivo.geometry.poses import rotation_angle

DEFAULT_SEGMENT_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
"""The KITTI odometry benchmark's segment lengths (metres of ground-truth path)."""
SEGMENT_STEP = 10
"""A segment starts at every 10th pose (0, 10, 20, …), as in the benchmark."""


@dataclass(frozen=True)
class LengthDrift:
    """Mean drift over the segments of one length."""

    length_m: float
    count: int
    t_rel_pct: float
    r_rel_deg_per_100m: float

    def to_dict(self) -> dict[str, float | int]:
        return {"length_m": self.length_m, "count": self.count, "t_rel_pct": self.t_rel_pct,
                "r_rel_deg_per_100m": self.r_rel_deg_per_100m}


@dataclass(frozen=True)
class SegmentDrift:
    """Every segment of :func:`segment_drift` (K of them, possibly none) and the pooled figures."""

    lengths_m: tuple[float, ...]
    """The requested segment lengths (m), ascending."""
    step: int
    """Start poses are 0, step, 2·step, …"""
    path_length_m: float
    """Ground-truth path length of the matched poses, ``dist[-1]``."""
    first: np.ndarray
    """(K,) start pose index of each segment (matched-pose indices)."""
    last: np.ndarray
    """(K,) end pose index of each segment."""
    length_m: np.ndarray
    """(K,) the segment length L of each segment."""
    t_err: np.ndarray
    """(K,) ‖translation(E)‖ / L (m/m)."""
    r_err: np.ndarray
    """(K,) rotation angle(E) / L (rad/m)."""

    @property
    def available(self) -> bool:
        """False when the path is not longer than the shortest length (no segment at all)."""
        return self.first.size > 0

    @property
    def t_rel_pct(self) -> float:
        return _t_rel_pct(self.t_err)

    @property
    def r_rel_deg_per_100m(self) -> float:
        return _r_rel(self.r_err)

    def per_length(self) -> list[LengthDrift]:
        """One entry per requested length that has at least one segment, ascending."""
        out = []
        for length in self.lengths_m:
            sel = self.length_m == length
            if sel.any():
                out.append(LengthDrift(length, int(sel.sum()), _t_rel_pct(self.t_err[sel]), _r_rel(self.r_err[sel])))
        return out

    def to_dict(self) -> dict:
        """``{"lengths_m", "step", "path_length_m", "count", "t_rel_pct", "r_rel_deg_per_100m",
        "per_length": [{"length_m", "count", "t_rel_pct", "r_rel_deg_per_100m"}, ...]}`` (JSON-ready);
        only meaningful when :attr:`available`."""
        return {
            "lengths_m": list(self.lengths_m),
            "step": self.step,
            "path_length_m": self.path_length_m,
            "count": int(self.first.size),
            "t_rel_pct": self.t_rel_pct,
            "r_rel_deg_per_100m": self.r_rel_deg_per_100m,
            "per_length": [p.to_dict() for p in self.per_length()],
        }


def check_lengths(lengths: tuple[float, ...] | list[float]) -> tuple[float, ...]:
    """Segment lengths as sorted floats; InputError unless all are finite, > 0 and distinct."""
    values = tuple(float(x) for x in lengths)
    if not values:
        raise InputError("segment lengths: give at least one length")
    bad = [x for x in values if not (np.isfinite(x) and x > 0)]
    if bad:
        raise InputError(f"segment lengths must be finite and > 0 m, got {bad[0]}")
    if len(set(values)) != len(values):
        raise InputError(f"segment lengths must be distinct, got {', '.join(f'{x:g}' for x in values)}")
    return tuple(sorted(values))


def parse_lengths(text: str) -> tuple[float, ...]:
    """``"1,2,4"`` → (1.0, 2.0, 4.0) (checked as :func:`check_lengths`); InputError otherwise."""
    try:
        values = [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise InputError(f"segment lengths: expected comma-separated metres such as 1,2,4, got {text!r}") from None
    return check_lengths(values)


def format_lengths(lengths: tuple[float, ...]) -> str:
    """(1.0, 2.0, 4.5) → ``"1,2,4.5"``: the form :func:`parse_lengths` reads."""
    return ",".join(f"{x:g}" for x in lengths)


def path_distances(positions: np.ndarray) -> np.ndarray:
    """(N, 3) positions → (N,) path length from the first, accumulated step by step (the devkit's
    ``trajectoryDistances``: ``dist[i] = dist[i−1] + sqrt(dx² + dy² + dz²)``)."""
    p = np.asarray(positions, dtype=np.float64)
    d = p[1:] - p[:-1]
    steps = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    return np.concatenate([[0.0], np.cumsum(steps)])


def segment_ends(dist: np.ndarray, first: np.ndarray, length: float) -> np.ndarray:
    """The devkit's ``lastFrameFromSegmentLength`` for many starts: the first index j ≥ first with
    ``dist[j] > dist[first] + length``, or −1 where there is none.  dist: (N,) non-decreasing."""
    dist = np.asarray(dist, dtype=np.float64)
    # dist never decreases, so the first index beyond a value is a right-sided binary search.
    ends = np.searchsorted(dist, dist[first] + length, side="right")
    return np.where(ends < dist.size, ends, -1)


def segment_drift(
    ref_poses: np.ndarray,
    est_poses: np.ndarray,
    lengths: tuple[float, ...] | list[float] = DEFAULT_SEGMENT_LENGTHS_M,
    step: int = SEGMENT_STEP,
) -> SegmentDrift:
    """Segment errors of matched trajectories (see the module doc).

    ref_poses, est_poses: (N, 4, 4) T_world_cam of the same N instants (ground truth, estimate).
    The segments are ordered as the devkit lists them: by start pose, then by length.
    """
    lengths = check_lengths(lengths)
    if int(step) != step or step < 1:
        raise InputError(f"segment step must be a positive integer, got {step}")
    Q, P = np.asarray(ref_poses, dtype=np.float64), np.asarray(est_poses, dtype=np.float64)
    if Q.shape != P.shape or Q.ndim != 3 or Q.shape[1:] != (4, 4) or len(Q) < 1:
        raise InputError(f"segment drift needs two (N, 4, 4) pose arrays of equal N ≥ 1, got {Q.shape} and {P.shape}")
    dist = path_distances(Q[:, :3, 3])
    starts = np.arange(0, len(Q), int(step))
    first = np.repeat(starts, len(lengths))
    length_m = np.tile(np.array(lengths), starts.size)
    last = np.stack([segment_ends(dist, starts, L) for L in lengths], axis=1).ravel()
    keep = last >= 0
    first, last, length_m = first[keep], last[keep], length_m[keep]
    delta_gt = np.linalg.inv(Q[first]) @ Q[last]
    delta_est = np.linalg.inv(P[first]) @ P[last]
    E = np.linalg.inv(delta_est) @ delta_gt
    return SegmentDrift(
        lengths_m=lengths,
        step=int(step),
        path_length_m=float(dist[-1]),
        first=first,
        last=last,
        length_m=length_m,
        t_err=np.linalg.norm(E[:, :3, 3], axis=-1) / length_m,
        r_err=rotation_angle(E[:, :3, :3]) / length_m,
    )


def _t_rel_pct(t_err: np.ndarray) -> float:
    """100 · mean (NaN for no segment)."""
    return float(100.0 * np.mean(t_err)) if t_err.size else float("nan")


def _r_rel(r_err: np.ndarray) -> float:
    """rad/m → deg / 100 m of the mean, as kitti-odom-eval writes it (NaN for no segment)."""
    return float(np.mean(r_err) / np.pi * 180.0 * 100.0) if r_err.size else float("nan")
