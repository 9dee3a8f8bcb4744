"""Loop closure and relocalisation: candidate → verification → gate, returning a :class:`LoopResult`.

- **Candidates**: every keyframe is described (:mod:`omnivo.vo.place_recognition`: heading-invariant,
  its phase gives the yaw) and kept, compactly, in a bounded :class:`LoopDatabase`; a new keyframe
  queries it, skipping the recent keyframes.
- **Verification** (:class:`Verifier`, in a worker thread): the query's bottom image and stereo are
  turned by the descriptor's yaw (a whole-column roll of the full-sphere ERP, exact for a turn about
  the vertical axis), matched to the candidate with the tracker's own cubemap flow, aligned 3D–3D
  and refined photometrically; the loop needs ``min_inliers`` inliers that are ``min_inlier_ratio``
  of the lifted matches, and its own translation σ must be at most ``max_sigma_trans_m`` (a
  precision requirement that does not rely on the graph's prediction).
- **Gate** (:func:`gate`, in the tracking thread, against the graph): the difference between the
  loop's relative pose and the one the graph predicts must lie within the χ² quantile of the
  predicted covariance (the odometry chain's, compounded, plus the loop's).  A false loop is far
  worse than a missed one: every test errs towards rejecting.

Accepted loops enter the pose graph through ``PoseGraph.add_edge`` (robust kernel) in
:meth:`omnivo.vo.odometry.Odometry.add_loop`.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from omnivo.geometry.erp import is_full_sphere
from omnivo.geometry.poses import log_so3, make_pose, pose_to_quat, rotation_angle
from omnivo.stereo import StereoResult

from .alignment import align
from .config import LoopConfig, OdometryConfig
from .flow import make_flow
from .keyframes import TrackedView
from .lifting import LiftedPoints, lift
from .matching import CubemapMatcher, FaceView
from .photometric import PhotometricFrame, PixelTables, mask_margin_px, prepare_frame, refine
from .place_recognition import PlaceDescriptor, describe, longitude_shift, similarity, yaw_rotation
from .stream import BackgroundWorker

POSE_DOF = 6
EMPTY_STACK = np.zeros((0, 0, 3), np.float32)
"""A stored keyframe is only ever the reference of the photometric refinement: no image stack."""


@dataclass
class LoopResult:
    """One loop candidate, verified (and, once gated, accepted or not).

    T_match_query: (4, 4) the query keyframe's pose in the match's frame; covariance: (6, 6) of it
    (GTSAM's (ω, v) order); chi2: the gate's squared Mahalanobis distance (nan until gated);
    correction_m / correction_deg: how far the accepted loop moved the query's pose."""

    query: int
    match: int
    similarity: float
    yaw_deg: float
    accepted: bool = False
    reason: str = ""
    inliers: int = 0
    matches: int = 0
    T_match_query: np.ndarray = field(default_factory=lambda: np.eye(4))
    covariance: np.ndarray = field(default_factory=lambda: np.full((POSE_DOF, POSE_DOF), np.nan))
    chi2: float = float("nan")
    correction_m: float = 0.0
    correction_deg: float = 0.0

    def to_json(self) -> dict:
        """The entry of run.json's ``"loops"`` (and of frames.jsonl's loop marks)."""
        return {"query": self.query, "match": self.match, "inliers": self.inliers,
                "correction_m": round(self.correction_m, 5), "correction_deg": round(self.correction_deg, 4),
                "similarity": round(self.similarity, 4), "yaw_deg": round(self.yaw_deg, 2),
                "chi2": round(self.chi2, 3),
                "T_match_query_tum": [round(float(x), 6) for x in (*pose_to_quat(self.T_match_query)[0],
                                                                   *pose_to_quat(self.T_match_query)[1])]}


@dataclass
class LoopKeyframe:
    """What a keyframe keeps for verification: its descriptor, faces and keypoints with depth (the
    valid ones only) and the photometric refinement's reference pixels, in float32."""

    index: int
    descriptor: PlaceDescriptor
    view: FaceView
    lifted: LiftedPoints
    photo: PhotometricFrame | None

    @classmethod
    def of(cls, view: TrackedView, descriptor: PlaceDescriptor) -> "LoopKeyframe":
        ok = view.lifted.valid
        v = view.view
        fv = FaceView(v.faces, v.kp_face[ok], v.kp_xy[ok], v.kp_rays[ok], v.flow_faces)
        lp = view.lifted
        lifted = LiftedPoints(*(a[ok].astype(np.float32) for a in (lp.points, lp.covariances, lp.depth, lp.depth_sigma)),
                              np.ones(int(ok.sum()), bool), lp.invalid, lp.filtered)
        photo = None
        if view.photo is not None:
            p = view.photo
            photo = replace(p, stack=EMPTY_STACK, valid=None, points=p.points.astype(np.float32),
                            rays=p.rays.astype(np.float32), intensity=p.intensity.astype(np.float32),
                            depth_sigma=p.depth_sigma.astype(np.float32))
        return cls(view.index, descriptor, fv, lifted, photo)

    def nbytes(self) -> int:
        arrays = [self.descriptor.magnitude, self.descriptor.spectrum, self.view.faces, self.view.kp_face,
                  self.view.kp_xy, self.view.kp_rays, self.lifted.points, self.lifted.covariances,
                  self.lifted.depth, self.lifted.depth_sigma, self.lifted.valid]
        if self.view.flow_faces is not self.view.faces:
            arrays.append(self.view.flow_faces)
        if self.photo is not None:
            arrays += [self.photo.points, self.photo.rays, self.photo.intensity, self.photo.depth_sigma]
        return sum(a.nbytes for a in arrays)


class LoopDatabase:
    """The keyframes kept for loops, oldest first, at most ``capacity`` (bounded memory)."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.keyframes: list[LoopKeyframe] = []
        self._magnitudes: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.keyframes)

    def add(self, kf: LoopKeyframe) -> None:
        self.keyframes.append(kf)
        self._magnitudes.append(kf.descriptor.magnitude)
        if len(self.keyframes) > self.capacity:
            del self.keyframes[0], self._magnitudes[0]

    def nbytes(self) -> int:
        return sum(kf.nbytes() for kf in self.keyframes)

    def query(self, descriptor: PlaceDescriptor, before: int, top: int, min_similarity: float) -> list[LoopKeyframe]:
        """The ``top`` keyframes older than frame ``before`` at least ``min_similarity`` similar, best first."""
        n = sum(kf.index < before for kf in self.keyframes)  # indices increase: the older ones lead
        if n == 0:
            return []
        scores = np.stack(self._magnitudes[:n]) @ descriptor.magnitude
        order = [j for j in np.argsort(-scores)[:top] if scores[j] >= min_similarity]
        return [self.keyframes[j] for j in order]


def roll_stereo(stereo: StereoResult, columns: int) -> StereoResult:
    """The stereo result of the camera turned so that its images are rolled by ``columns``."""
    def roll(a):
        return None if a is None else np.roll(a, columns, axis=1)

    return StereoResult(roll(stereo.disparity), roll(stereo.depth), roll(stereo.uncertainty), roll(stereo.valid),
                        roll(stereo.disparity_rectified))


class Verifier:
    """Verification of loop candidates against a query keyframe (its own matcher and flow, so that it
    can run in a worker thread beside the tracker)."""

    def __init__(self, cfg: OdometryConfig, rig):
        self.cfg, self.rig = cfg, rig
        self.loops: LoopConfig = cfg.loops
        self._matcher: CubemapMatcher | None = None
        self._tables: PixelTables | None = None
        self._rng = np.random.default_rng(cfg.alignment.seed)

    def rng_state(self) -> dict:
        """The state of the alignment's random generator (RANSAC), to save and :meth:`set_rng_state`."""
        return copy.deepcopy(self._rng.bit_generator.state)

    def set_rng_state(self, state: dict) -> None:
        self._rng.bit_generator.state = state

    def _tools(self, h: int, w: int):
        if self._matcher is None:
            self._matcher = CubemapMatcher(self.cfg.matching, h, w, self.rig.fov_deg, make_flow(self.cfg.flow),
                                           self.rig.mask_bottom)
            if self.cfg.photometric.enabled:
                photo = self.cfg.photometric
                self._tables = PixelTables(h, w, self.rig.fov_deg, photo.max_abs_lat_deg, self.rig.mask_bottom,
                                           mask_margin_px(photo.blur_sigma_px))
        return self._matcher

    def turned_view(self, bottom: np.ndarray, stereo: StereoResult, shift_rad: float):
        """The query turned to face as the candidate: (TrackedView, R_query_turned (3, 3))."""
        h, w = bottom.shape[:2]
        matcher = self._tools(h, w)
        columns = int(round(-shift_rad * w / (2 * math.pi)))
        img, st = np.roll(bottom, columns, axis=1), roll_stereo(stereo, columns)
        view = matcher.view(img)
        lifted = lift(view.kp_rays, st.depth, st.uncertainty, self.rig, self.cfg.lifting)
        photo = None
        if self.cfg.photometric.enabled:
            photo = prepare_frame(img, st, self.rig, self.cfg.photometric, self.cfg.lifting.min_disparity_sigma_px,
                                  self._tables)
        # the turned image t(λ) = q(λ − c·2π/W): R_query_turned = yaw_rotation(c · 2π / W)
        return TrackedView(-1, view, st, lifted, photo), yaw_rotation(columns * 2 * math.pi / w)

    def verify(self, query: LoopKeyframe, bottom: np.ndarray, stereo: StereoResult,
               candidates: list[LoopKeyframe]) -> list[LoopResult]:
        """Verify each candidate (best first) until ``loops_per_query`` pass; returns every result."""
        out = []
        for cand in candidates:
            out.append(self.verify_one(query.index, query.descriptor, bottom, stereo, cand))
            if sum(r.reason == "" for r in out) >= self.loops.loops_per_query:
                break
        return out

    def verify_one(self, query_index: int, descriptor: PlaceDescriptor, bottom: np.ndarray, stereo: StereoResult,
                   cand: LoopKeyframe) -> LoopResult:
        """Align the query (turned by the descriptor's yaw) to one candidate; ``reason`` '' = verified."""
        shift = longitude_shift(cand.descriptor, descriptor, self.loops.descriptor)
        res = LoopResult(query_index, cand.index, similarity(cand.descriptor, descriptor), math.degrees(shift))
        if not is_full_sphere(self.rig.fov_deg):
            res.reason = "the yaw initialisation needs a full-sphere image"
            return res
        cur, R_q_t = self.turned_view(bottom, stereo, shift)
        m = self._matcher.match(cand.view, cur.view)
        tgt = lift(m.rays_tgt, cur.stereo.depth, cur.stereo.uncertainty, self.rig, self.cfg.lifting)
        src_i = np.nonzero(tgt.valid)[0]
        ref_i = m.index[src_i]
        res.matches = len(src_i)
        a = align(tgt.points[src_i], cand.lifted.points[ref_i], tgt.covariances[src_i],
                  cand.lifted.covariances[ref_i].astype(np.float64), self.cfg.alignment, None, self._rng)
        res.inliers = a.num_inliers if a.success else 0
        if not a.success:
            res.reason = f"alignment failed: {a.reason}"
            return res
        if res.inliers < self.loops.min_inliers or res.inliers < self.loops.min_inlier_ratio * res.matches:
            res.reason = f"{res.inliers} inliers of {res.matches} matches"
            return res
        T, cov = a.T_dst_src, a.covariance
        if np.linalg.norm(T[:3, 3]) > self.loops.max_translation_m:
            res.reason = f"{np.linalg.norm(T[:3, 3]):.2f} m apart > {self.loops.max_translation_m} m"
            return res
        if cand.photo is not None and cur.photo is not None:
            photo = refine(cand.photo, cur.photo, T, self.cfg.photometric, cov)
            if photo.success:
                T, cov = photo.T_dst_src, photo.covariance
        sigma = translation_sigma(cov)
        if not sigma <= self.loops.max_sigma_trans_m:
            res.reason = f"imprecise: translation σ {100 * sigma:.2f} cm > {100 * self.loops.max_sigma_trans_m:.2f} cm"
            return res
        T_t_q = make_pose(R_q_t.T, np.zeros(3))
        res.T_match_query = T @ T_t_q
        # T_c_t · Exp(ε) · T_t_q = T_c_q · Exp(Ad(T_q_t) ε), Ad of a pure rotation = diag(R, R)
        A = np.zeros((POSE_DOF, POSE_DOF))
        A[:3, :3] = A[3:, 3:] = R_q_t
        res.covariance = self.loops.covariance_scale * (A @ cov @ A.T)
        return res


def translation_sigma(covariance: np.ndarray) -> float:
    """The largest translation σ (m) of a pose covariance (6, 6) in (ω, v) order (nan if not finite)."""
    block = covariance[3:, 3:]
    if not np.all(np.isfinite(block)):
        return float("nan")
    return float(np.sqrt(max(np.linalg.eigvalsh(0.5 * (block + block.T)).max(), 0.0)))


def tangent(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """δ (6,) = (ω, v) with T_b ≈ T_a · Exp(δ) (translation to first order)."""
    D = np.linalg.inv(T_a) @ T_b
    return np.concatenate([log_so3(D[:3, :3]), D[:3, 3]])


@lru_cache(maxsize=16)
def chi2_threshold(probability: float, dof: int = POSE_DOF) -> float:
    """The χ² value below which ``probability`` of the distribution lies (the gate's limit): twice the
    inverse regularised lower incomplete gamma function at dof / 2.  Not ``scipy.stats.chi2.ppf``: that
    import (0.47 s) stalled the tracker at the first verified loop; ``scipy.special`` is loaded already
    (``scipy.spatial``)."""
    from scipy.special import gammaincinv

    return 2.0 * float(gammaincinv(0.5 * dof, probability))


def gate(loop: LoopResult, T_pred: np.ndarray, cov_pred: np.ndarray, cfg: LoopConfig) -> LoopResult:
    """Accept a verified loop when its relative pose is within the χ² gate of the prediction
    (``T_pred`` (4, 4) = T_match_query predicted by the graph, ``cov_pred`` (6, 6) its covariance)."""
    if loop.reason:
        return loop
    e = tangent(T_pred, loop.T_match_query)
    S = cfg.gate_covariance_scale * cov_pred + loop.covariance
    if not np.all(np.isfinite(S)):
        loop.reason = "no finite covariance"
        return loop
    loop.chi2 = float(e @ np.linalg.solve(S, e))
    limit = chi2_threshold(cfg.gate_probability)
    if loop.chi2 > limit:
        loop.reason = f"chi2 gate: {loop.chi2:.1f} > {limit:.1f}"
        return loop
    loop.accepted = True
    return loop


def pose_change(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(metres, degrees) between two poses."""
    D = np.linalg.inv(T_a) @ T_b
    return float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), math.degrees(float(rotation_angle(D[:3, :3])))


class LoopClosure:
    """Loop detection beside a running :class:`~omnivo.vo.odometry.Odometry`.

    ``on_frame(result, vo)`` after every tracked frame: a new keyframe is described, added to the
    database and (in the worker) verified against its candidates; ``latency_frames`` later the
    verification is gated and added to the graph (``vo.add_loop``).  It also serves as ``vo.relocaliser`` (synchronous:
    tracking is lost anyway).  ``finish(vo)`` waits for the worker.
    """

    def __init__(self, cfg: OdometryConfig, rig, threaded: bool = True):
        self.cfg = cfg.loops
        self.db = LoopDatabase(self.cfg.capacity)
        self.verifier = Verifier(cfg, rig)
        self.relocaliser = Verifier(cfg, rig)  # the tracking thread's own (the worker's is busy)
        self.worker = BackgroundWorker() if threaded else None
        self.accepted: list[LoopResult] = []
        self.rejected: list[LoopResult] = []
        self.relocalisations: list[LoopResult] = []
        self.verify_s = 0.0
        self.gated_rng_state = self.verifier.rng_state()
        """The worker verifier's random state after the last verification gated so far (the state
        the verifications still pending started from: what a resumed run starts its verifier with)."""
        self._rng_after: dict[int, dict] = {}
        """Query keyframe → the verifier's random state after its verification (until gated)."""
        self._done: list[tuple[int, list[LoopResult]]] = []
        """Verifications done in this thread (no worker) with the frame they are due at, not yet gated."""

    def _describe(self, bottom: np.ndarray) -> PlaceDescriptor:
        return describe(cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY), self.cfg.descriptor)

    def _verify(self, query, bottom, stereo, candidates):
        t = time.perf_counter()
        out = self.verifier.verify(query, bottom, stereo, candidates)
        self.verify_s += time.perf_counter() - t
        self._rng_after[query.index] = self.verifier.rng_state()
        return out

    def on_frame(self, result, vo) -> list[LoopResult]:
        """Submit a new keyframe, add the finished verifications to the graph → the loops accepted now."""
        if result.is_keyframe:
            view = vo.keyframes.current
            kf = LoopKeyframe.of(view, self._describe(result.bottom))
            if not self.recently_looped(kf.index):
                self.submit(kf, result.bottom, view.stereo)
            self.db.add(kf)
        ready = [r for due, r in self._done if due <= result.index]
        self._done = [(due, r) for due, r in self._done if due > result.index]
        if self.worker is not None:
            ready += self.worker.due(result.index)
        return self._gate_all(ready, vo)

    def recently_looped(self, index: int) -> bool:
        """Whether keyframe ``index`` is not queried (``min_frames_between_loops``): a loop gated by then
        (query + ``latency_frames`` ≤ index) has its query fewer than that many frames back.  Only
        loops gated before the keyframe count, so a resumed run decides as the uninterrupted one did."""
        gap = self.cfg.min_frames_between_loops
        for r in reversed(self.accepted):  # in query order (gated query + latency_frames later)
            if r.query + gap <= index:
                return False  # this one and the older ones are far enough back
            if r.query + self.cfg.latency_frames <= index:
                return True
        return False

    def submit(self, kf: LoopKeyframe, bottom: np.ndarray, stereo: StereoResult) -> None:
        """Query the database with a new keyframe and verify its candidates (in the worker), due
        ``latency_frames`` after it (also what a resumed run does again for the keyframes whose
        verification was still pending at its saved state)."""
        cands = self.db.query(kf.descriptor, kf.index - self.cfg.skip_recent_frames, self.cfg.candidates,
                              self.cfg.min_similarity)
        if cands:
            due, args = kf.index + self.cfg.latency_frames, (kf, bottom, stereo, cands)
            if self.worker is None:
                self._done.append((due, self._verify(*args)))
            else:
                self.worker.submit(due, self._verify, *args)

    def _gate_all(self, done: list[list[LoopResult]], vo) -> list[LoopResult]:
        now = []
        for results in done:
            if results:
                self.gated_rng_state = self._rng_after.pop(results[0].query)
            for r in results:
                if r.reason == "":
                    r = vo.add_loop(r)
                (self.accepted if r.accepted else self.rejected).append(r)
                if r.accepted:
                    now.append(r)
        return now

    def finish(self, vo) -> list[LoopResult]:
        """Wait for the worker; gate and add what it still had."""
        rest, self._done = [r for _, r in self._done], []
        return self._gate_all(rest + (self.worker.close() if self.worker is not None else []), vo)

    def cancel(self) -> None:
        """Stop the worker without adding what it still has (the run failed or was interrupted)."""
        self._done = []
        if self.worker is not None:
            self.worker.cancel()

    def relocalise(self, view: TrackedView, bottom: np.ndarray, index: int, predict) -> LoopResult | None:
        """Place recognition of a frame against every keyframe; ``predict(match) → (T_pred, cov_pred)``
        gives the gate's prediction.  The first gated, verified candidate, or None."""
        descriptor = self._describe(bottom)
        for cand in self.db.query(descriptor, index, self.cfg.candidates, self.cfg.min_similarity):
            r = self.relocaliser.verify_one(index, descriptor, bottom, view.stereo, cand)
            r = gate(r, *predict(cand.index), self.cfg)
            if r.accepted:
                self.relocalisations.append(r)
                return r
        return None

    def summary(self) -> dict:
        """run.json's loop figures beside the ``"loops"`` list."""
        return {"keyframes_in_database": len(self.db), "database_mb": round(self.db.nbytes() / 2 ** 20, 3),
                "rejected": len(self.rejected), "verify_s": round(self.verify_s, 3),
                "waited_for_worker_s": round(self.worker.waited_s, 3) if self.worker else 0.0,
                "rejections": [{"query": r.query, "match": r.match, "reason": r.reason} for r in self.rejected]}
