"""The streaming tracker: ``vo = Odometry(config, stereo, rig); vo.track(frame); vo.finish()``.

Per frame: stereo depth → cubemap view with grid keypoints → keypoints lifted to 3D → flow matches
against the current keyframe (and the previous frame) → 3D–3D alignment with covariances → pose
graph edges, ISAM2 update.  A frame that cannot be aligned (too few inliers, black or texture-less
images, no depth) is *lost*: its pose is the constant-velocity prediction, tied to the previous
frame by a loose edge, and tracking resumes at the next good frame (a textured lost frame becomes
a keyframe so that the following frames can track against it).

World frame = the first frame's bottom camera frame; poses are ``T_world_cam``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from functools import partial
from typing import Any

import numpy as np

from omnivo.geometry.poses import adjoint, invert
from omnivo.geometry.rig import Rig
from omnivo.stereo import StereoMatcher, StereoResult
from omnivo.stereo.resolution import downscale, downscale_factor, downscale_mask, downscale_result, downscaled_size
from omnivo.stereo.rig_stereo import frame_stereo

from .alignment import AlignmentResult, align
from .config import OdometryConfig
from .disparity_alignment import refine_alignment
from .flow import make_flow
from .keyframes import KeyframeSelector, TrackedView
from .lifting import direction_sigma, lift
from .matching import CubemapMatcher, Matches
from .motion_model import MotionModel
from .photometric import PhotometricResult, PixelTables, mask_margin_px, prepare_frame, refine
from .pose_graph import PoseGraph
from .tracker_state import FrameHistory, TrackerState


class FrameStatus(StrEnum):
    """What became of a frame (pyslam's ``VoState``); the values are the strings of frames.jsonl."""

    INIT = "init"
    """The first frame (the world frame)."""
    TRACKED = "tracked"
    LOST = "lost"
    """Not aligned: the constant-velocity pose."""


@dataclass
class Edge:
    """One alignment of the current frame to a reference frame (keyframe or previous frame)."""

    ref_index: int
    matches: Matches
    lifted: np.ndarray
    """(M,) bool: both ends of the match have usable 3D points."""
    alignment: AlignmentResult
    photometric: PhotometricResult | None = None
    """The photometric refinement (None when off or not attempted); when it succeeded, its pose
    and covariance are the alignment's."""

    @property
    def inlier_flags(self) -> np.ndarray:
        """(M,) bool per match: lifted and an alignment inlier."""
        flags = np.zeros(len(self.matches), bool)
        flags[np.nonzero(self.lifted)[0]] = self.alignment.inliers
        return flags


@dataclass
class FrameResult:
    """What ``track`` returns for one frame (all a live viewer shows).

    Arrays reference the tracker's data (not copies).  ``T_world_cam`` is the pose after this
    frame's ISAM2 update (the final, optimised poses are in :class:`RunResult`).
    """

    index: int
    name: str
    timestamp: float
    status: FrameStatus
    """``init`` (first frame), ``tracked`` or ``lost`` (constant-velocity fallback)."""
    is_keyframe: bool
    keyframe_index: int
    """The keyframe this frame was tracked against (the matches start there)."""
    T_world_cam: np.ndarray
    T_world_cam_gt: np.ndarray | None
    """The frame's ground-truth pose in the ground truth's own world (None without GT)."""
    top: np.ndarray
    bottom: np.ndarray
    stereo: StereoResult
    faces: np.ndarray
    """(6, N, N) uint8 grey cubemap faces of the bottom image."""
    keyframe_faces: np.ndarray
    """(6, N, N) grey faces of the keyframe the matches start from."""
    matches: Matches | None
    """Matches keyframe → this frame (None for the first / texture-less frames)."""
    match_inliers: np.ndarray
    """(M,) bool alignment inlier flag per match (False = outlier or no usable depth)."""
    keyframe_T_world_cam: np.ndarray
    keyframe_points: np.ndarray
    """(K, 3) the keyframe's lifted keypoints in the keyframe's camera frame."""
    counts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    reason: str = ""
    """Why the frame was lost or became a keyframe."""
    loops: list = field(default_factory=list)
    """Loops (:class:`omnivo.vo.loops.LoopResult`) that entered the graph at this frame, and the
    relocalisation of this frame (its ``query`` is this frame)."""
    corrected_trajectory: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None
    """Set when loops entered the graph at this frame: ``corrected_trajectory()`` → (indices (N,),
    T_world_cam (N, 4, 4)) of every frame so far on the graph's poses after them (computed when
    called, which must be before the next frame is tracked: a live viewer redraws the path with it)."""

    def to_json(self) -> dict:
        """The line written to ``frames.jsonl`` (plain JSON types)."""
        d = {"index": self.index, "name": self.name, "timestamp": self.timestamp, "status": str(self.status),
             "keyframe": self.is_keyframe, "keyframe_index": self.keyframe_index, "reason": self.reason,
             **self.counts, "timings_ms": {k: round(1e3 * v, 3) for k, v in self.timings.items()}}
        if self.loops:
            d["loops"] = [loop.to_json() for loop in self.loops]
        return d


@dataclass
class RunResult:
    """What ``finish`` returns: the optimised trajectory and the run's totals."""

    indices: np.ndarray
    timestamps: np.ndarray
    poses: np.ndarray
    """(N, 4, 4) optimised T_world_cam of every tracked frame."""
    statuses: list[FrameStatus]
    keyframes: list[int]
    num_edges: int
    timings: dict
    """Total seconds per stage."""

    @property
    def num_lost(self) -> int:
        return sum(s == FrameStatus.LOST for s in self.statuses)


def compound(T_ab: np.ndarray, cov_ab: np.ndarray, T_bc: np.ndarray, cov_bc: np.ndarray):
    """(T_ac, covariance) of T_ab · T_bc with independent right-perturbation covariances (6, 6):
    ``Σ_ac = Ad(T_bc⁻¹) Σ_ab Ad(T_bc⁻¹)ᵀ + Σ_bc``."""
    A = adjoint(invert(T_bc))
    return T_ab @ T_bc, A @ cov_ab @ A.T + cov_bc


class _Stage:
    """``with timer(stage):`` adds the block's time to ``times[stage]``."""

    __slots__ = ("times", "stage", "t0")

    def __init__(self, times: dict[str, float], stage: str):
        self.times, self.stage, self.t0 = times, stage, 0.0

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.times[self.stage] = self.times.get(self.stage, 0.0) + time.perf_counter() - self.t0


class _Timer:
    """Seconds per stage of a frame's tracking (no class is made per call: 12 stages a frame)."""

    def __init__(self):
        self.times: dict[str, float] = {}

    def __call__(self, stage: str) -> _Stage:
        return _Stage(self.times, stage)


class Odometry:
    """Streaming visual odometry of a top-bottom ERP rig.

    config: :class:`OdometryConfig`; stereo: a stereo backend (``omnivo.stereo.load(...)``, or the
    ``gt`` oracle); rig: the sequence's :class:`~omnivo.geometry.rig.Rig` (size, field of view,
    baseline, extrinsics: a non-ideal rig's pairs are rectified for stereo, masks); graph: the pose
    graph to fill (None = a new :class:`PoseGraph` of ``config.pose_graph``; a run that can be
    resumed passes one that logs its calls).
    """

    def __init__(self, config: OdometryConfig, stereo, rig: Rig, graph: PoseGraph | None = None):
        self.cfg = config
        self.stereo = stereo
        self.rig = rig
        self.graph = graph if graph is not None else PoseGraph(config.pose_graph)
        self.keyframes = KeyframeSelector(config.keyframes)
        self.flow = make_flow(config.flow)
        self.matcher: CubemapMatcher | None = None
        self._photo_tables: PixelTables | None = None
        self._rng = np.random.default_rng(config.alignment.seed)
        self._indices: list[int] = []
        self._timestamps: list[float] = []
        self._statuses: list[FrameStatus] = []
        self._prev: TrackedView | None = None   # last frame with usable keypoints
        self._prev_index: int | None = None     # last frame (any)
        self.motion = MotionModel(config.tracking, config.keyframes)
        self._totals: dict[str, float] = {}
        self.relocaliser = None
        """``relocaliser(view, bottom, index, predict) → LoopResult | None`` (``LoopClosure.relocalise``):
        tried first on a textured frame after ``loops.relocalise_after_lost`` lost ones (None = off)."""
        self._lost_run = 0
        self._chain: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        """Keyframe → (previous keyframe, T_prev_kf, covariance): the odometry chain the loop gate
        compounds (a relocalised keyframe's parent is the keyframe it was relocalised against)."""
        self._since_kf: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        """Frames since the current keyframe → (T_kf_frame, covariance) along the odometry."""

    # -- per-frame stages ---------------------------------------------------------------------------

    def _prepare(self, frame, stereo: StereoResult | None, timer: _Timer) -> tuple[TrackedView, np.ndarray, np.ndarray]:
        if stereo is None:
            with timer("stereo"):
                stereo = self.stereo_of(frame)
        top, bottom = frame.top, frame.bottom
        factor = downscale_factor(bottom.shape[1], self.cfg.resolution.tracking_max_width)
        self.build_tables(*bottom.shape[:2])
        image, track_stereo = bottom, stereo
        if factor > 1:
            with timer("downscale"):
                image, track_stereo = downscale(bottom, factor), downscale_result(stereo, factor)
        with timer("keypoints"):
            view = self.matcher.view(image)
        with timer("lift"):
            lifted = self._lift(view.kp_rays, track_stereo)
        photo = None
        if self.cfg.photometric.enabled:
            with timer("photometric"):
                photo = prepare_frame(image, track_stereo, self.rig, self.cfg.photometric,
                                      self.cfg.lifting.min_disparity_sigma_px, self._photo_tables)
        full = None if factor == 1 else stereo
        return TrackedView(frame.index, view, track_stereo, lifted, photo, full_stereo=full), top, bottom

    def build_tables(self, height: int, width: int) -> None:
        """Build the lookup tables of tracking at this image size (the cubemap's maps, the photometric
        step's pixel tables: 40 ms at 512×256), unless built already; the first frame builds them
        otherwise.  They need no stereo, so ``omnivo run`` builds them while the first frame's stereo
        is being computed (:func:`~omnivo.vo.stream.read_ahead`'s ``while_filling``)."""
        if self.matcher is not None:
            return
        factor = downscale_factor(width, self.cfg.resolution.tracking_max_width)
        h, w = downscaled_size(height, width, factor)
        mask = downscale_mask(self.rig.mask_bottom, factor)
        self.matcher = CubemapMatcher(self.cfg.matching, h, w, self.rig.fov_deg, self.flow, mask)
        if self.cfg.photometric.enabled:
            photo = self.cfg.photometric
            self._photo_tables = PixelTables(h, w, self.rig.fov_deg, photo.max_abs_lat_deg, mask,
                                             mask_margin_px(photo.blur_sigma_px))

    def stereo_of(self, frame, matcher: StereoMatcher | None = None) -> StereoResult:
        """The stereo result of a frame with this tracker's backend (to compute it ahead, e.g. in a
        worker thread, and pass it to :meth:`track`); ``matcher``: a clone of the backend to use instead."""
        return frame_stereo(self.stereo if matcher is None else matcher, frame, self.rig,
                            self.cfg.resolution.stereo_max_width)

    def stereo_functions(self, count: int) -> list[Callable[[Any], StereoResult]]:
        """``count`` functions computing :meth:`stereo_of`, each with its own backend instance (this
        tracker's, then clones: a backend's caches are not safe to share), so that they may run in
        ``count`` threads at once; the backends have no state across frames, so results are identical."""
        return [self.stereo_of] + [partial(self.stereo_of, matcher=self.stereo.clone()) for _ in range(count - 1)]

    def _lift(self, rays, stereo: StereoResult):
        return lift(rays, stereo.depth, stereo.uncertainty, self.rig, self.cfg.lifting)

    def _textured(self, view: TrackedView) -> bool:
        return (view.view.num_keypoints >= self.cfg.matching.min_keypoints
                and view.usable_points >= self.cfg.alignment.min_inliers)

    def _align(self, ref: TrackedView, cur: TrackedView, T_ref_cur_init: np.ndarray, timer: _Timer) -> Edge:
        with timer("flow"):
            m = self.matcher.match(ref.view, cur.view)
        with timer("lift"):
            tgt = self._lift(m.rays_tgt, cur.stereo)
        ok = ref.lifted.valid[m.index] & tgt.valid
        src_i = np.nonzero(ok)[0]
        ref_i = m.index[src_i]
        with timer("align"):
            res = align(tgt.points[src_i], ref.lifted.points[ref_i], tgt.covariances[src_i],
                        ref.lifted.covariances[ref_i], self.cfg.alignment, T_ref_cur_init, self._rng)
            if self._in_disparities(res, tgt, src_i):
                res = refine_alignment(res, ref.lifted.points[ref_i], ref.lifted.depth_sigma[ref_i],
                                       tgt.points[src_i], tgt.depth_sigma[src_i],
                                       direction_sigma(self.cfg.lifting, cur.stereo.depth.shape[0], self.rig.fov_deg),
                                       self.rig.baseline, self.cfg.alignment)
        photo = None
        if res.success and ref.photo is not None and cur.photo is not None:
            with timer("photometric"):
                photo = refine(ref.photo, cur.photo, res.T_dst_src, self.cfg.photometric, res.covariance)
            if photo.success:
                res.T_dst_src, res.covariance = photo.T_dst_src, photo.covariance
        return Edge(ref.index, m, ok, res, photo)

    def _in_disparities(self, res: AlignmentResult, tgt, src_i: np.ndarray) -> bool:
        """Whether the 3D–3D result is refined in the stereo's disparities (``alignment.residuals``)."""
        mode = self.cfg.alignment.residuals
        if mode != "auto" or not res.success:
            return mode == "disparity"
        inl = src_i[res.inliers]
        return float(np.median(tgt.depth_sigma[inl] / tgt.depth[inl])) > self.cfg.alignment.auto_relative_sigma

    def _pose_of(self, index: int) -> np.ndarray:
        return self.graph.pose(index)

    # -- public API ---------------------------------------------------------------------------------

    def track(self, frame, stereo: StereoResult | None = None) -> FrameResult:
        """Track one frame (frames must come in order); returns its :class:`FrameResult`.

        stereo: the frame's :meth:`stereo_of`, when computed ahead (then not part of the timings).
        """
        timer = _Timer()
        t_start = time.perf_counter()
        cur, top, bottom = self._prepare(frame, stereo, timer)
        if self._prev_index is None:
            result = self._start(frame, cur, top, bottom)
        else:
            result = self._track(frame, cur, top, bottom, timer)
        timer.times["track"] = time.perf_counter() - t_start
        result.timings = timer.times
        for k, v in timer.times.items():
            self._totals[k] = self._totals.get(k, 0.0) + v
        self._indices.append(frame.index)
        self._timestamps.append(float(frame.timestamp))
        self._statuses.append(result.status)
        return result

    def _counts(self, cur: TrackedView, edge: Edge | None) -> dict:
        c = {"keypoints": cur.view.num_keypoints, "lifted": cur.usable_points,
             "depth_invalid": cur.lifted.invalid, "uncertainty_filtered": cur.lifted.filtered}
        if edge is not None:
            m = edge.matches
            c.update(matches=len(m), dropped_border=m.dropped_border, reprojected=m.reprojected,
                     fb_rejected=m.fb_rejected,
                     matches_lifted=int(edge.lifted.sum()), inliers=edge.alignment.num_inliers)
            if edge.photometric is not None:
                c.update(photometric_pixels=edge.photometric.num_points if edge.photometric.success else 0)
        return c

    def _start(self, frame, cur: TrackedView, top, bottom) -> FrameResult:
        self._since_kf = {frame.index: (np.eye(4), np.zeros((6, 6)))}
        self.graph.add_pose(frame.index, np.eye(4), prior=True)
        self.graph.update()
        self.keyframes.add(cur)
        self._prev, self._prev_index = cur, frame.index
        return self._result(frame, FrameStatus.INIT, True, cur, cur, top, bottom, None, np.eye(4), "first frame")

    def _gated_align(self, ref: TrackedView, cur: TrackedView, T_world_cur_pred: np.ndarray, gate_scale: float,
                     timer: _Timer) -> Edge:
        """Align ``cur`` to ``ref``; an alignment farther from the predicted motion than the gate
        (``tracking``, × ``gate_scale``) is rejected: repetitive texture across a long baseline can
        give a consistent but wrong solution (a whole texture period off) with many inliers."""
        T_ref_pred = invert(self._pose_of(ref.index)) @ T_world_cur_pred
        e = self._align(ref, cur, T_ref_pred, timer)
        if e.alignment.success:
            rejection = self.motion.gate_rejection(T_ref_pred, e.alignment.T_dst_src, gate_scale)
            if rejection:
                e.alignment.success, e.alignment.reason = False, rejection
        return e

    def _track(self, frame, cur: TrackedView, top, bottom, timer: _Timer) -> FrameResult:
        kf = self.keyframes.current
        T_cv = self.motion.predict()
        kf_edge, edges, reason, reloc = None, [], "", None
        if not self._textured(cur):
            reason = (f"texture-less or no depth: {cur.view.num_keypoints} keypoints, "
                      f"{cur.usable_points} with depth")
        else:
            if self.relocaliser is not None and self._lost_run >= self.cfg.loops.relocalise_after_lost:
                # after a long loss constant velocity means little: place recognition first
                with timer("relocalise"):
                    reloc = self.relocaliser(cur, bottom, frame.index, lambda match: self._predict_lost(match, T_cv))
            if reloc is None:
                edges, kf_edge = self._align_to_references(kf, cur, T_cv, timer)
                if not edges:
                    reason = f"alignment failed: {kf_edge.alignment.reason}"
        with timer("graph"):
            if edges:
                status = FrameStatus.TRACKED
                T_init = self._pose_of(edges[0].ref_index) @ edges[0].alignment.T_dst_src
                self.graph.add_pose(frame.index, T_init)
                for e in edges:
                    self.graph.add_edge(e.ref_index, frame.index, e.alignment.T_dst_src, e.alignment.covariance)
                state = self._chain_state(edges[0].ref_index, edges[0].alignment.T_dst_src, edges[0].alignment.covariance)
                if kf_edge.alignment.success:
                    kf_reason = self.keyframes.reason(kf_edge.alignment.T_dst_src, kf_edge.alignment.num_inliers)
                else:
                    kf_reason = "keyframe lost"
            else:
                status = FrameStatus.TRACKED if reloc is not None else FrameStatus.LOST
                self.graph.add_pose(frame.index, T_cv if reloc is None else self._pose_of(reloc.match) @ reloc.T_match_query)
                self.graph.add_edge(self._prev_index, frame.index, self.motion.velocity,
                                    self.graph.fallback_covariance(), robust=False)
                state = self._chain_state(self._prev_index, self.motion.velocity, self.graph.fallback_covariance())
                kf_reason = "resume after loss" if self._textured(cur) else ""
                if reloc is not None:
                    self.graph.add_edge(reloc.match, frame.index, reloc.T_match_query, reloc.covariance)
                    kf_reason, reason = f"relocalised against keyframe {reloc.match}", ""
            if kf_reason:
                if status == FrameStatus.TRACKED and reloc is None:
                    self._extra_edges(cur, T_init, timer)
                self.keyframes.add(cur)
                reason = reason or f"new keyframe: {kf_reason}"
                parent = (reloc.match, reloc.T_match_query, reloc.covariance) if reloc is not None else (kf.index, *state)
                self._chain[frame.index] = parent
                self.graph.retire([k for k in self._since_kf if k != kf.index], kf.index, frame.index)
                self._retire_old_keyframe()
                self._since_kf = {}
                state = (np.eye(4), np.zeros((6, 6)))
            self._since_kf[frame.index] = state
            self.graph.update()
            T_world_cur = self._pose_of(frame.index)
        self.motion.update(T_world_cur, tracked=status == FrameStatus.TRACKED and reloc is None)
        self._lost_run = self._lost_run + 1 if status == FrameStatus.LOST else 0
        if self._textured(cur):
            self._prev = cur
        self._prev_index = frame.index
        result = self._result(frame, status, bool(kf_reason), cur, kf, top, bottom, kf_edge, T_world_cur, reason)
        if reloc is not None:
            result.loops.append(reloc)
        return result

    # -- the odometry chain and loops ---------------------------------------------------------------

    def _chain_state(self, ref: int, T_ref_cur: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_kf_cur, covariance) of a frame measured from ``ref`` (a frame since the keyframe)."""
        T_kf_ref, cov_ref = self._since_kf.get(ref, (np.eye(4), np.zeros((6, 6))))
        return compound(T_kf_ref, cov_ref, T_ref_cur, self.graph.conditioned(cov))

    def chain_covariance(self, a: int, b: int) -> np.ndarray:
        """Covariance (6, 6) of T_a_b along the odometry chain from keyframe ``a`` to keyframe ``b``."""
        T, cov = np.eye(4), np.zeros((6, 6))
        x = b
        while x > a and x in self._chain:
            parent, T_p_x, cov_px = self._chain[x]
            T, cov = compound(T_p_x, cov_px, T, cov)
            x = parent
        return cov

    def _predict_lost(self, match: int, T_world_cur_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gate's prediction of a lost frame against keyframe ``match``: (T_match_cur, covariance)."""
        kf = self.keyframes.current.index
        T_kf_prev, cov_prev = self._since_kf.get(self._prev_index, (np.eye(4), np.zeros((6, 6))))
        _, cov = compound(T_kf_prev, cov_prev, self.motion.velocity, self.graph.fallback_covariance())
        _, cov = compound(invert(self._pose_of(match)) @ self._pose_of(kf), self.chain_covariance(match, kf),
                          T_kf_prev @ self.motion.velocity, cov)
        return invert(self._pose_of(match)) @ T_world_cur_pred, cov

    def add_loop(self, loop):
        """Gate a verified loop (:class:`omnivo.vo.loops.LoopResult`) against the graph's prediction
        and, when accepted, add it as a robust edge and update; returns it (accepted or with the reason)."""
        from .loops import gate, pose_change

        T_world_q = self._pose_of(loop.query)
        T_pred = invert(self._pose_of(loop.match)) @ T_world_q
        loop = gate(loop, T_pred, self.chain_covariance(loop.match, loop.query), self.cfg.loops)
        if loop.accepted:
            self.graph.add_edge(loop.match, loop.query, loop.T_match_query, loop.covariance)
            self.graph.update()
            loop.correction_m, loop.correction_deg = pose_change(T_world_q, self._pose_of(loop.query))
        return loop

    def _align_to_references(self, kf: TrackedView, cur: TrackedView, T_cv: np.ndarray, timer: _Timer):
        """Edges of ``cur`` (keyframe edge first) and the keyframe edge (successful or not).

        The previous frame is aligned first (small motion, loosely gated by the constant-velocity
        prediction); its result predicts the motion for the keyframe alignment (the tight gate).
        """
        edges = []
        gate = self.motion.gate_scale()  # unknown before the first tracked step, staler after losses
        T_pred = T_cv
        prev = self._prev
        if self.cfg.keyframes.consecutive_edge and prev is not None and prev.index != kf.index:
            e = self._gated_align(prev, cur, T_cv, gate, timer)
            if e.alignment.success:
                edges.append(e)
                T_pred, gate = self._pose_of(prev.index) @ e.alignment.T_dst_src, 1.0
        kf_edge = self._gated_align(kf, cur, T_pred, gate, timer)
        if kf_edge.alignment.success:
            edges.insert(0, kf_edge)
        return edges, kf_edge

    def _retire_old_keyframe(self) -> None:
        """Retire the keyframe that just left the ones a new edge can reach: the recent keyframes
        (extra edges) and, with loop closure on, the loop database's ``capacity`` newest."""
        keep = self.cfg.keyframes.extra_edges + 1 + (self.cfg.loops.capacity if self.cfg.loops.enabled else 0)
        if len(self.keyframes.indices) > keep:
            self.graph.retire([self.keyframes.indices[-keep - 1]], None)

    def _extra_edges(self, cur: TrackedView, T_world_cur_init: np.ndarray, timer: _Timer) -> None:
        """Align a new keyframe to the keyframes before the current one; add the edges that succeed."""
        for old in self.keyframes.previous():
            e = self._gated_align(old, cur, T_world_cur_init, 1.0, timer)
            if e.alignment.success:
                self.graph.add_edge(old.index, cur.index, e.alignment.T_dst_src, e.alignment.covariance)

    def _result(self, frame, status, is_kf, cur, kf, top, bottom, edge, T_world_cur, reason) -> FrameResult:
        T_world_kf = T_world_cur if kf is cur else self._pose_of(kf.index)
        return FrameResult(
            index=frame.index, name=frame.name, timestamp=float(frame.timestamp), status=status,
            is_keyframe=is_kf, keyframe_index=kf.index, T_world_cam=T_world_cur, T_world_cam_gt=frame.pose_gt,
            top=top, bottom=bottom,
            stereo=cur.stereo if cur.full_stereo is None else cur.full_stereo,
            faces=cur.view.faces, keyframe_faces=kf.view.faces,
            matches=edge.matches if edge is not None else None,
            match_inliers=edge.inlier_flags if edge is not None else np.zeros(0, bool),
            keyframe_T_world_cam=T_world_kf, keyframe_points=kf.lifted.points[kf.lifted.valid],
            counts=self._counts(cur, edge), reason=reason)

    def current_poses(self) -> np.ndarray:
        """(N, 4, 4) current estimates of all frames tracked so far (for partial trajectories)."""
        return self.graph.poses(self._indices)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(indices (N,), T_world_cam (N, 4, 4)): the current estimates of all frames tracked so far."""
        return np.array(self._indices, dtype=np.int64), self.current_poses()

    def finish(self) -> RunResult:
        """Final optimisation; returns the optimised poses of every frame and the run totals."""
        if self._indices:
            self.graph.update()
        return RunResult(
            indices=np.array(self._indices, dtype=np.int64), timestamps=np.array(self._timestamps),
            poses=self.current_poses(), statuses=list(self._statuses), keyframes=list(self.keyframes.indices),
            num_edges=self.graph.num_edges, timings=dict(self._totals))

    # -- saved state (omnivo.vo.resume) --------------------------------------------------------------

    def state(self) -> TrackerState:
        """What :meth:`restore` needs to go on after the last tracked frame (besides the graph and
        the history)."""
        m = self.motion
        return TrackerState(
            recent_keyframes=[v.index for v in self.keyframes.recent],
            prev=None if self._prev is None else self._prev.index, prev_index=self._prev_index,
            T_world_prev=m.T_world_prev.reshape(-1).tolist(), velocity=m.velocity.reshape(-1).tolist(),
            since_tracked=m.since_tracked, velocity_known=m.velocity_known,
            rng=self._rng.bit_generator.state, totals=dict(self._totals), lost_run=self._lost_run,
            since_keyframe=[TrackerState.pose_entry(k, T, cov) for k, (T, cov) in self._since_kf.items()])

    def chain_after(self, key: int) -> list:
        """The odometry chain's links of the keyframes after ``key``: ``[keyframe, parent, T (16),
        covariance (36)]`` each (what a saved state appends; :meth:`restore` takes them back)."""
        return [[k, p, *TrackerState.pose_entry(k, T, cov)[1:]] for k, (p, T, cov) in self._chain.items() if k > key]

    def view_of(self, frame) -> TrackedView:
        """A frame's view as tracking computes it (stereo, keypoints, lifting), without tracking it."""
        return self._prepare(frame, None, _Timer())[0]

    def restore(self, state: TrackerState, history: FrameHistory, frame_of, chain: list = ()) -> None:
        """Continue after a saved state: ``self.graph`` already holds the run's graph (replayed),
        history the frames tracked, chain the :meth:`chain_after` links saved, and ``frame_of(index)``
        gives a sequence frame, whose view is recomputed (stereo, keypoints, lifting) for the
        keyframes and the previous frame."""
        views: dict[int, TrackedView] = {}

        def view(index: int) -> TrackedView:
            if index not in views:
                views[index] = self.view_of(frame_of(index))
            return views[index]

        for index in state.recent_keyframes:
            self.keyframes.recent.append(view(index))
        self.keyframes.indices[:] = history.keyframes
        self._prev = None if state.prev is None else view(state.prev)
        self._prev_index = state.prev_index
        m = self.motion
        m.T_world_prev, m.velocity = TrackerState.matrix(state.T_world_prev), TrackerState.matrix(state.velocity)
        m.since_tracked, m.velocity_known = state.since_tracked, state.velocity_known
        self._rng.bit_generator.state = state.rng
        self._totals = dict(state.totals)
        self._indices, self._timestamps = list(history.indices), list(history.timestamps)
        self._statuses = [FrameStatus(s) for s in history.statuses]
        self._lost_run = state.lost_run
        self._since_kf = {k: (T, cov) for k, T, cov in map(TrackerState.from_entry, state.since_keyframe)}
        for k, parent, T, cov in chain:
            _, T_parent_k, cov_parent_k = TrackerState.from_entry([k, T, cov])
            self._chain[int(k)] = (int(parent), T_parent_k, cov_parent_k)
