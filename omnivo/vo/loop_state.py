"""The loop-closure state of a run, saved with its resume state and taken back by ``--resume``.

Beside ``resume/state.json`` (:mod:`omnivo.vo.resume`) a run with ``loops.enabled`` keeps:

- ``resume/loop_keyframes/``: the :class:`~omnivo.vo.loops.LoopDatabase`'s keyframes, one ``.npz``
  each (:class:`~omnivo.mapping.keyframe_store.KeyframeStore`: written whole or not at all), written
  at each save for the keyframes added since and deleted (after the state is written) when the
  database has dropped them, so the disk holds at most ``capacity`` of them, and the few added since
  (140 kB each at 256 × 128, as in memory);
- ``resume/loops.jsonl``: every gated loop result (accepted, rejected, relocalisations), appended at
  each save, at full precision;
- in ``state.json`` (:class:`LoopState`): the size of that log, the random states of the two
  verifiers (the worker's as it was after the last gated verification) and the verification time.

A resumed run takes the database's keyframes up to the saved frame back, the results up to the log
size, sets the random states and verifies again the keyframes whose verification was still pending
at the saved frame (due after it): the loops and the trajectory are those of an uninterrupted run
(while the database is below ``capacity``: a full one has dropped, by then, the oldest keyframes
that a pending query could still have matched).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from omnivo.io.files import read_cut_log
from omnivo.mapping.keyframe_store import KeyframeStore

from .lifting import LiftedPoints
from .loops import EMPTY_STACK, LoopClosure, LoopKeyframe, LoopResult
from .matching import FaceView
from .photometric import PhotometricFrame
from .place_recognition import PlaceDescriptor

LOOP_KEYFRAMES_DIR = "loop_keyframes"
LOOP_LOG = "loops.jsonl"
KINDS = ("accepted", "rejected", "relocalisations")
"""The lists of :class:`LoopClosure` that the log holds, by the name of the list."""
NO_ARRAY = np.zeros(0)


@dataclass
class LoopState:
    """The loop part of ``state.json``."""

    log_size: int = 0
    """Bytes of ``loops.jsonl`` up to the saved frame."""
    verifier_rng: dict = field(default_factory=dict)
    relocaliser_rng: dict = field(default_factory=dict)
    verify_s: float = 0.0


def keyframe_arrays(kf: LoopKeyframe) -> tuple[np.ndarray, ...]:
    """A database keyframe as a tuple of arrays (:func:`keyframe_of` reads it back)."""
    v, lp, photo = kf.view, kf.lifted, kf.photo
    flow = NO_ARRAY if v.flow_faces is v.faces else v.flow_faces
    counts = np.array([kf.index, lp.invalid, lp.filtered, photo is not None])
    arrays = [counts, kf.descriptor.magnitude, kf.descriptor.spectrum, v.faces, v.kp_face, v.kp_xy, v.kp_rays, flow,
              lp.points, lp.covariances, lp.depth, lp.depth_sigma]
    if photo is not None:
        fov = NO_ARRAY if photo.fov_deg is None else np.asarray(photo.fov_deg, np.float64)
        arrays += [photo.points, photo.rays, photo.intensity, photo.depth_sigma, fov]
    return tuple(arrays)


def keyframe_of(arrays: tuple[np.ndarray, ...]) -> LoopKeyframe:
    """The :class:`LoopKeyframe` of :func:`keyframe_arrays`."""
    counts, magnitude, spectrum, faces, kp_face, kp_xy, kp_rays, flow, points, covs, depth, sigma, *photo = arrays
    index, invalid, filtered, has_photo = (int(x) for x in counts)
    view = FaceView(faces, kp_face, kp_xy, kp_rays, faces if flow.size == 0 else flow)
    lifted = LiftedPoints(points, covs, depth, sigma, np.ones(len(points), bool), invalid, filtered)
    frame = None
    if has_photo:
        p_points, rays, intensity, p_sigma, fov = photo
        frame = PhotometricFrame(EMPTY_STACK, p_points, rays, intensity, p_sigma, None,
                                 None if fov.size == 0 else tuple(float(x) for x in fov))
    return LoopKeyframe(index, PlaceDescriptor(magnitude, spectrum), view, lifted, frame)


def result_record(kind: str, r: LoopResult) -> dict:
    """One line of ``loops.jsonl`` (floats in round-trip text: read back bit for bit)."""
    d = {f.name: _plain(getattr(r, f.name)) for f in fields(LoopResult)}
    d.update(kind=kind, T_match_query=np.asarray(r.T_match_query, np.float64).reshape(-1).tolist(),
             covariance=np.asarray(r.covariance, np.float64).reshape(-1).tolist())
    return d


def _plain(x):
    return x.item() if isinstance(x, np.generic) else x


def result_of(record: dict) -> tuple[str, LoopResult]:
    d = dict(record)
    kind = d.pop("kind")
    d["T_match_query"] = np.reshape(d["T_match_query"], (4, 4))
    d["covariance"] = np.reshape(d["covariance"], (6, 6))
    return kind, LoopResult(**d)


class LoopStateSaver:
    """Writes a run's loop state into ``folder`` (its ``resume/``) at each save (module docstring)."""

    def __init__(self, folder: Path, keep_up_to: int | None = None, written: dict[str, int] | None = None):
        self.folder = Path(folder)
        self.store = KeyframeStore(self.folder / LOOP_KEYFRAMES_DIR, keep_up_to=keep_up_to)
        self._written = dict.fromkeys(KINDS, 0) if written is None else dict(written)
        """Results already in the log, per list."""

    def save(self, loops: LoopClosure) -> LoopState:
        """Write the keyframes the database gained and the results gated since the last save → the
        loop part of the state (the files of the keyframes it dropped go in :meth:`prune`, once the
        state is written: a run killed in between still has every keyframe of the older state)."""
        on_disk = set(self.store.keys())
        for kf in loops.db.keyframes:
            if kf.index not in on_disk:
                self.store[kf.index] = keyframe_arrays(kf)
        with open(self.folder / LOOP_LOG, "a", encoding="utf-8") as log:
            for kind in KINDS:
                results = getattr(loops, kind)
                for r in results[self._written[kind]:]:
                    log.write(json.dumps(result_record(kind, r)) + "\n")
                self._written[kind] = len(results)
            size = log.tell()
        return LoopState(size, loops.gated_rng_state, loops.relocaliser.rng_state(), loops.verify_s)

    def prune(self, loops: LoopClosure) -> None:
        """Delete the files of the keyframes the database no longer holds."""
        kept = {kf.index for kf in loops.db.keyframes}
        for key in self.store.keys():
            if key not in kept:
                self.store.discard(key)


def restore_loops(loops: LoopClosure, folder: Path, state: LoopState, frame: int) -> LoopStateSaver:
    """Give a new :class:`LoopClosure` the state saved in ``folder`` after ``frame`` (the database,
    the results, the random states) → the saver that goes on writing it.  The verifications still
    pending are resubmitted by the caller (:func:`pending_keyframes`)."""
    for kind, r in read_cut_log(Path(folder) / LOOP_LOG, state.log_size, result_of, "loop", "loop log line"):
        getattr(loops, kind).append(r)
    saver = LoopStateSaver(folder, keep_up_to=frame, written={kind: len(getattr(loops, kind)) for kind in KINDS})
    for _, arrays in saver.store.items():
        loops.db.add(keyframe_of(arrays))
    loops.verifier.set_rng_state(state.verifier_rng)
    loops.relocaliser.set_rng_state(state.relocaliser_rng)
    loops.verify_s = state.verify_s
    loops.gated_rng_state = state.verifier_rng
    return saver


def pending_keyframes(loops: LoopClosure, keyframes: list[int], frame: int) -> list[LoopKeyframe]:
    """The database keyframes (of ``keyframes``, the run's) whose verification is due after ``frame``
    (those the run queried: not the ones ``loops.recently_looped`` skipped)."""
    due_after = {k for k in keyframes if k + loops.cfg.latency_frames > frame}
    return [kf for kf in loops.db.keyframes if kf.index in due_after and not loops.recently_looped(kf.index)]
