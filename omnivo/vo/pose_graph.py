"""GTSAM pose graph: a prior on the first pose, robust ``BetweenFactorPose3`` edges, ISAM2 updates.

Poses are ``T_world_cam`` (4×4 numpy); an edge ``(a, b, T_a_b, covariance)`` measures
``T_a_b = T_world_a⁻¹ · T_world_b`` with a 6×6 covariance in GTSAM's Pose3 tangent order
(rotation, translation), as returned by :func:`omnivo.vo.alignment.align`.
Each :meth:`PoseGraph.update` hands the new factors and values to ISAM2, whose cost does not grow
with the length of a chain-like graph.

Bounded memory: the tracker retires (:meth:`~PoseGraph.retire`) the poses no new edge can reach: at
a new keyframe the frames since the last one, and the keyframe that no loop can match any more
(older than the recent keyframes and, with loop closure on, than the loop database).
``marginalise_after_keyframes`` updates-with-retirements later (the poses around them have settled)
an update marginalises them, one group (the keys of one ``retire``) per update.  The ISAM2 is GTSAM's ``IncrementalFixedLagSmoother`` with the "time" used only as
a label: every pose is stamped :data:`KEEP` when it comes (never leaves) and a retired one
:data:`LEAVE` in the update that marginalises it (the smoother orders it first and re-eliminates its
part of the Bayes tree, so that it is a leaf for ``ISAM2.marginalizeLeaves``; its information stays as
a linear factor on the poses around it).  From then on a retired pose is its anchor's estimate times
the relative pose it had just before (12 floats); a frame between two keyframes (``end``: the later
one) is that of both, blended by its place between them (:meth:`RetiredPoses.pose`), so that a later
correction (a loop) bends the path between them, instead of moving the frames rigidly with the
earlier keyframe (on a two-lap render with loop closure: RTE 2.50 mm rigidly, 2.37 mm blended, 2.28 mm
with every pose kept); a retired keyframe (anchored to the world) stays where it was.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..geometry.poses import exp_so3, log_so3, make_pose
from .config import PoseGraphConfig

ROT_DOF = 3
KEEP = 1e15
"""The smoother's timestamp of a pose that stays in the graph (far after any other, see the module
docstring); a pose to marginalise now gets :data:`LEAVE`."""
LEAVE = 0.0
SMOOTHER_LAG = 1.0
"""The smoother marginalises the poses stamped more than this before its latest (:data:`KEEP`)."""
MAX_EDGE_VARIANCE = 4.0
"""Largest eigenvalue of an edge covariance (rad² / m²; σ = 2 m or 115°: no information)."""


def _noise_from_covariance(cov: np.ndarray):
    import gtsam

    return gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=np.float64))


def _robust(base, kernel: str, scale: float):
    import gtsam

    if kernel == "none":
        return base
    estimators = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy}
    if kernel not in estimators:
        raise ValueError(f"unknown robust kernel '{kernel}' (huber, cauchy, none)")
    return gtsam.noiseModel.Robust.Create(estimators[kernel].Create(scale), base)


@dataclass
class RetiredPoses:
    """Poses marginalised out of ISAM2, kept relative to a pose that stays: T_world_key =
    T_world_anchor · T_anchor_key."""

    anchor: int | None
    """None: the world (the poses are kept as they were)."""
    keys: np.ndarray
    """(n,) int64, increasing."""
    T_anchor_key: np.ndarray
    """(n, 3, 4) the top rows of the relative poses."""
    end: int | None = None
    """The keyframe after ``keys`` (None: the poses follow ``anchor`` alone)."""
    T_end_key: np.ndarray | None = None
    """(n, 3, 4) the relative poses to ``end``."""

    def pose(self, key: int, T_world_anchor: np.ndarray, T_world_end: np.ndarray | None) -> np.ndarray:
        """T_world_key (4, 4) of one of ``keys`` from its anchors' poses (T_world_anchor: identity for the
        world).  With an ``end``: the two estimates T_world_anchor · T_anchor_key and T_world_end ·
        T_end_key (equal when retired), blended with the weight w = (key − anchor) / (end − anchor) of
        the end: rotation along the geodesic, translation linearly."""
        i = int(np.searchsorted(self.keys, key))
        T_a = T_world_anchor @ make_pose(self.T_anchor_key[i, :, :3], self.T_anchor_key[i, :, 3])
        if self.end is None:
            return T_a
        T_b = T_world_end @ make_pose(self.T_end_key[i, :, :3], self.T_end_key[i, :, 3])
        w = (key - self.anchor) / (self.end - self.anchor)
        out = T_a.copy()
        out[:3, :3] = T_a[:3, :3] @ exp_so3(w * log_so3(T_a[:3, :3].T @ T_b[:3, :3]))
        out[:3, 3] = (1.0 - w) * T_a[:3, 3] + w * T_b[:3, 3]
        return out


class PoseGraph:
    """Incremental pose graph over integer keys (frame indices)."""

    def __init__(self, cfg: PoseGraphConfig = PoseGraphConfig()):
        import gtsam

        self.cfg = cfg
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(cfg.relinearize_threshold)
        # QR: Cholesky reported an indeterminate system on a well-constrained chain (a rendered
        # outdoor sequence, uniform-weighted alignments); QR solves it.
        params.setFactorization("QR")
        self._isam = gtsam.IncrementalFixedLagSmoother(SMOOTHER_LAG, params)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._live: set[int] = set()
        """The keys that are ISAM2 variables (the others are retired)."""
        self._stamps: dict[int, float] = {}
        """The smoother's timestamps of the next update (the new poses, the poses to marginalise)."""
        self._retiring: list[tuple[list[int], int | None, int | None]] = []
        """(keys, anchor, end) retired since the last update."""
        self._round = 0
        """Updates so far that had retirements."""
        self._waiting: deque[tuple[int, list[int], int | None, int | None]] = deque()
        """Retired (round, keys, anchor, end) not yet marginalised, oldest first."""
        self._retired: list[RetiredPoses] = []
        self._retired_first: list[int] = []
        """The first key of each of ``_retired``, both in this order (the keys of one are a run of
        consecutive frames: they do not overlap)."""
        self._estimate = None
        self.num_edges = 0
        self.num_marginalised = 0
        floor = np.r_[np.full(ROT_DOF, math.radians(cfg.min_sigma_rot_deg)),
                      np.full(ROT_DOF, cfg.min_sigma_trans_m)]
        self._cov_floor = np.diag(floor ** 2)

    def __contains__(self, key: int) -> bool:
        return key in self._live or self._retired_of(key) is not None

    def add_pose(self, key: int, T_world_cam_init: np.ndarray, prior: bool = False) -> None:
        """Add a pose variable with its initial guess; ``prior`` pins it (the first pose)."""
        import gtsam

        pose = gtsam.Pose3(np.asarray(T_world_cam_init, dtype=np.float64))
        self._values.insert(key, pose)
        self._live.add(key)
        self._stamps[key] = KEEP
        if prior:
            self._graph.add(self.prior_factor(key, T_world_cam_init))

    def prior_factor(self, key: int, T_world_cam: np.ndarray):
        """The factor pinning the first pose (``prior_sigma``)."""
        import gtsam

        sigmas = np.full(2 * ROT_DOF, self.cfg.prior_sigma)
        return gtsam.PriorFactorPose3(key, gtsam.Pose3(np.asarray(T_world_cam, dtype=np.float64)),
                                      gtsam.noiseModel.Diagonal.Sigmas(sigmas))

    def between_factor(self, key_a: int, key_b: int, T_a_b: np.ndarray, covariance: np.ndarray,
                       robust: bool = True):
        """``BetweenFactorPose3(a, b, T_a_b)`` with covariance (6, 6) (conditioned, robust kernel);
        None for a non-finite covariance."""
        import gtsam

        cov = self.conditioned(covariance)
        if cov is None:
            return None
        noise = _noise_from_covariance(cov)
        if robust:
            noise = _robust(noise, self.cfg.robust_kernel, self.cfg.robust_scale)
        return gtsam.BetweenFactorPose3(key_a, key_b, gtsam.Pose3(np.asarray(T_a_b, float)), noise)

    def add_edge(self, key_a: int, key_b: int, T_a_b: np.ndarray, covariance: np.ndarray,
                 robust: bool = True) -> None:
        """Add :meth:`between_factor`; an edge with a non-finite covariance is skipped."""
        factor = self.between_factor(key_a, key_b, T_a_b, covariance, robust)
        if factor is None:
            return
        self._graph.add(factor)
        self.num_edges += 1

    def conditioned(self, covariance: np.ndarray) -> np.ndarray | None:
        """Symmetric, floored, with eigenvalues at most ``MAX_EDGE_VARIANCE`` (a nearly degenerate
        alignment must not make ISAM2's system indeterminate); None if not finite."""
        cov = 0.5 * (covariance + covariance.T)
        if not np.all(np.isfinite(cov)):
            return None
        w, V = np.linalg.eigh(cov)
        cov = (V * np.clip(w, 0.0, MAX_EDGE_VARIANCE)) @ V.T
        return cov + self._cov_floor

    def fallback_covariance(self) -> np.ndarray:
        """Covariance (6, 6) of a constant-velocity edge (lost frames)."""
        s = np.r_[np.full(ROT_DOF, math.radians(self.cfg.fallback_sigma_rot_deg)),
                  np.full(ROT_DOF, self.cfg.fallback_sigma_trans_m)]
        return np.diag(s ** 2)

    def retire(self, keys, anchor: int | None, end: int | None = None) -> None:
        """No new edge will reach the poses ``keys`` (the frames between two keyframes, or a keyframe
        no loop can match any more): they are marginalised ``marginalise_after_keyframes`` updates
        with retirements later and kept relative to ``anchor`` (a pose retired later than they are,
        if ever: their keyframe; None = the world: kept as they are then) and, given ``end`` (the
        keyframe after them; needs an ``anchor`` before them), to it too (:meth:`RetiredPoses.pose`)."""
        if self.cfg.marginalise_after_keyframes is not None and len(keys):
            keys = [int(k) for k in keys]
            if end is not None and (anchor is None or not anchor < min(keys) <= max(keys) < end):
                raise ValueError(f"retire: the poses {keys[0]}…{keys[-1]} are not between {anchor} and {end}")
            self._retiring.append((keys, None if anchor is None else int(anchor), None if end is None else int(end)))

    def update(self) -> None:
        """Run one ISAM2 update with the factors and values added since the last one (they are
        handed over even when GTSAM raises, so a later update does not add them twice); marginalise
        the oldest group of retired poses when its lag is over."""
        import gtsam

        graph, values, stamps = self._graph, self._values, self._stamps
        self._graph, self._values, self._stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        if self._retiring:
            self._round += 1
            self._waiting.extend((self._round, *group) for group in self._retiring)
            self._retiring = []
        kept = []
        lag = self.cfg.marginalise_after_keyframes
        if self._waiting and lag is not None and self._waiting[0][0] <= self._round - lag:
            # one group per update: the smoother's marginalisation failed ("no clique in the Bayes
            # tree") on a rendered run when a keyframe and another keyframe's frames left together
            _, keys, anchor, end = self._waiting.popleft()
            kept.append(self._as_retired(keys, anchor, end))
            stamps.update(dict.fromkeys(keys, LEAVE))
        try:
            self._isam.update(graph, values, stamps)
        finally:
            self._estimate = None  # the cached estimate was the one before this update
        for r in kept:
            self._live.difference_update(r.keys.tolist())
            i = bisect.bisect(self._retired_first, int(r.keys[0]))
            self._retired.insert(i, r)
            self._retired_first.insert(i, int(r.keys[0]))
            self.num_marginalised += len(r.keys)

    def _as_retired(self, keys: list[int], anchor: int | None, end: int | None = None) -> RetiredPoses:
        """The poses ``keys`` relative to ``anchor`` (and ``end``) as they are now."""
        poses = np.stack([self.pose(k) for k in keys])  # not poses(): its full estimate costs O(graph)
        T_anchor_world = np.eye(4) if anchor is None else np.linalg.inv(self.pose(anchor))
        rel_end = None if end is None else np.linalg.inv(self.pose(end)) @ poses
        return RetiredPoses(anchor, np.asarray(keys, dtype=np.int64), (T_anchor_world @ poses)[:, :3], end,
                            None if rel_end is None else rel_end[:, :3])

    def _current(self):
        if self._estimate is None:
            self._estimate = self._isam.calculateEstimate()
        return self._estimate

    def _retired_of(self, key: int) -> RetiredPoses | None:
        """The retired poses holding ``key`` (None when it was never retired)."""
        i = bisect.bisect_right(self._retired_first, key) - 1
        return self._retired[i] if i >= 0 and key in self._retired[i].keys else None

    def _retired_pose(self, key: int, pose_of) -> np.ndarray:
        r = self._retired_of(key)
        if r is None:
            raise KeyError(f"the pose graph has no pose {key}")
        return r.pose(key, np.eye(4) if r.anchor is None else pose_of(r.anchor),
                      None if r.end is None else pose_of(r.end))

    def pose(self, key: int) -> np.ndarray:
        """Current estimate of one pose, T_world_cam (4, 4)."""
        if key in self._live:
            return self._isam.calculateEstimatePose3(key).matrix()
        return self._retired_pose(key, self.pose)

    def poses(self, keys) -> np.ndarray:
        """Current estimates (N, 4, 4) of ``keys``."""
        est = self._current()

        def one(k):
            return est.atPose3(k).matrix() if k in self._live else self._retired_pose(k, one)

        return np.stack([one(k) for k in keys]) if len(keys) else np.zeros((0, 4, 4))

    @property
    def num_variables(self) -> int:
        """Poses that are ISAM2 variables now (the others are marginalised)."""
        return len(self._live)

