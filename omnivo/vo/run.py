"""Run the odometry on a sequence folder and write every output (what ``omnivo run`` does).

Outputs in ``out_dir``:

- ``frames.jsonl``: one JSON line per frame, appended and flushed as it runs (status, counts,
  timings per stage in ms, the pose right after tracking as ``pose_tum``: tx ty tz qx qy qz qw);
- ``trajectory.tum`` / ``trajectory_kitti.txt``: the optimised T_world_cam of every processed
  frame (world = the first frame's bottom camera);
- ``map_mesh.ply`` / ``map_points.ply``: the TSDF map (unless the map is off);
- ``run.json``: config, versions, totals, fps, and with ground truth the trajectory metrics
  (``omnivo.eval.trajectory`` ``to_dict()``) and, with a scene mesh, the map metrics.

frames.jsonl and trajectory.tum (the odometry poses) are written as the run goes, a line per frame
(:mod:`omnivo.vo.run_outputs`): a killed run leaves both, valid, for every finished frame.  At the
end trajectory.tum, trajectory_kitti.txt and run.json are replaced atomically (temporary file,
rename).  A failure or Ctrl-C mid-run still writes the optimised trajectory of the frames done so
far and ``run.json`` (with ``"interrupted"`` or ``"error"``; no map), then re-raises.

The run saves its state every few frames (:mod:`omnivo.vo.resume`); :func:`resume_run` continues
a run that was killed, failed or interrupted from its last saved frame.  Memory stays flat with
the run's length: the map's keyframes are spilled to ``map_keyframes/``, the tracker keeps only its
recent keyframes, the pose graph only poses and edges.
"""

from __future__ import annotations

import dataclasses
import json
import time
from contextlib import closing
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm import tqdm

import omnivo.stereo
from omnivo.config import from_dict
from omnivo.errors import InputError, OmnivoError, SequenceError
from omnivo.eval.trajectory import TrajectoryMetrics, evaluate
from omnivo.io.files import write_text_atomic
from omnivo.io.sequence import Sequence, open_sequence
from omnivo.io.trajectory import write_kitti, write_tum
from omnivo.mapping.keyframe_store import KeyframeStore
from omnivo.mapping.map_eval import alignment_from_poses, evaluate_map, read_scene
from omnivo.mapping.tsdf import TsdfMap, write_map
from omnivo.versions import versions

from .config import OdometryConfig, load_config
from .final_batch import BatchResult, optimise_log
from .graph_log import LoggedPoseGraph, replay
from .loops import LoopClosure
from .odometry import FrameResult, Odometry, RunResult
from .loop_state import pending_keyframes, restore_loops
from .resume import RunSetup, StateSaver, graph_log_path, load_resume_point, map_keyframes_dir, resume_dir
from .run_outputs import (FRAMES_FILE, MAP_MESH, MAP_POINTS, RUN_JSON, TRAJECTORY_KITTI, TRAJECTORY_TUM,
                          LiveFiles)
from .stream import StreamedFrame, read_ahead


@dataclass
class RunSummary:
    """What :func:`run_sequence` did (also written to ``run.json``)."""

    out_dir: Path
    frames: int
    lost: int
    keyframes: int
    tracking_fps: float
    """Frames per second of reading + tracking (stereo, matching, alignment, pose graph), over the
    frames this process tracked (a resumed run: those after the saved state)."""
    end_to_end_fps: float
    """Frames per second including the map build and writing the outputs (not the evaluation)."""
    metrics: dict | None
    """``TrajectoryMetrics.to_dict()`` (``{"error": …}`` when the evaluation failed; None without GT)."""
    map_metrics: dict | None
    files: dict[str, str] = field(default_factory=dict)
    loops: list = field(default_factory=list)
    """The accepted loops (:class:`omnivo.vo.loops.LoopResult`), in the order they entered the graph."""
    run: RunResult | None = None
    evaluation: TrajectoryMetrics | None = None
    """The trajectory metrics themselves (error series, aligned positions: what a report plots);
    None without ground truth or when the evaluation failed."""

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) optimised T_world_cam (as ``run.poses``)."""
        return self.run.poses

    @property
    def timestamps(self) -> np.ndarray:
        return self.run.timestamps


def _trajectory_metrics(seq, run: RunResult) -> tuple[TrajectoryMetrics | None, dict | None]:
    """(the metrics, their ``to_dict()``) of the run against the ground truth; (None, None) without
    GT, (None, {"error": …}) when the evaluation fails."""
    if seq.gt_poses is None or len(run.indices) < 2:
        return None, None
    from evo.core.trajectory import PoseTrajectory3D

    ref = PoseTrajectory3D(poses_se3=list(seq.gt_poses[run.indices]), timestamps=run.timestamps.copy())
    est = PoseTrajectory3D(poses_se3=list(run.poses), timestamps=run.timestamps.copy())
    try:
        metrics = evaluate(ref, est)
    except Exception as exc:  # noqa: BLE001 - a degenerate trajectory (InputError, evo's own errors):
        return None, {"error": f"{type(exc).__name__}: {exc}"}  # report it, keep the outputs
    return metrics, metrics.to_dict()


def _check_inputs(seq, cfg: OdometryConfig) -> None:
    if len(seq) < 1:
        raise SequenceError(f"{seq.root}: the sequence has no frames")
    if cfg.stereo == "gt" and not seq.has_depth:
        raise SequenceError(f"{seq.root}: --stereo gt needs ground-truth depth (a depth/ folder); this sequence has none")


def _make_out_dir(out: Path) -> None:
    """Create the output folder (InputError, one line, when it is a file or cannot be created)."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: an existing file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a parent is a file, no permission, …
        raise InputError(f"--out {out}: cannot create the folder ({exc.strerror})") from None


class RunObserver(Protocol):
    """What :func:`run_sequence` tells a watcher (a live viewer) about the run.

    on_start: the opened sequence (its ground truth, calibration), before the first frame;
    on_frame: every :class:`FrameResult`, as it is tracked;
    on_finish: the :class:`RunSummary` once the outputs are written (also after a failure or
    Ctrl-C mid-run, with the partial outputs, before the error is re-raised).
    """

    def on_start(self, sequence: Sequence) -> None: ...

    def on_frame(self, result: FrameResult) -> None: ...

    def on_finish(self, summary: RunSummary) -> None: ...


def with_overrides(config: OdometryConfig, *, stereo: str | None = None,
                   build_map: bool | None = None) -> OdometryConfig:
    """A copy of ``config`` with the backend name and the map switch replaced (None = keep);
    ``config`` itself is not changed."""
    if stereo is not None:
        config = dataclasses.replace(config, stereo=stereo)
    if build_map is not None:
        config = dataclasses.replace(config, map=dataclasses.replace(config.map, enabled=build_map))
    return config


@dataclass
class _Job:
    """One run in progress: its inputs, and what the tracking loop has left so far."""

    seq: Sequence
    cfg: OdometryConfig
    out: Path
    vo: Odometry
    frames: int
    """Frames to track: 0 … frames − 1."""
    saver: StateSaver
    start: int = 0
    """The first frame this process tracks (> 0: a resumed run)."""
    frames_size: int | None = None
    """A resumed run: the bytes of frames.jsonl kept (None: a new run)."""
    mapper: TsdfMap | None = None
    """The TSDF map, its keyframes spilled to ``map_keyframes/`` (None with the map off)."""
    loops: LoopClosure | None = None
    """Loop closure and relocalisation (None with ``loops.enabled`` off)."""
    stage_totals: dict[str, float] = field(default_factory=dict)
    """Total seconds of the stages outside the tracker (read, stereo)."""
    tracked: int = 0
    """Frames tracked by this process."""
    interrupted: bool = False
    error: str | None = None

    @property
    def failed(self) -> bool:
        return self.interrupted or self.error is not None


def run_sequence(sequence: str | Path | Sequence, out_dir: str | Path, *, stereo: str | None = None,
                 config: OdometryConfig | None = None, config_path: str | Path | None = None,
                 max_frames: int | None = None, build_map: bool | None = None, progress: bool = True,
                 observer: RunObserver | None = None, evaluate: bool = True, prefetch: bool = True) -> RunSummary:
    """Track a sequence (a folder, or an opened :class:`Sequence`) and write the outputs (see the
    module docstring).

    stereo overrides ``config.stereo``; build_map overrides ``config.map.enabled`` (on a copy, see
    :func:`with_overrides`); observer is told about the start, every frame and the end (a live
    viewer); evaluate=False skips the metrics; prefetch reads the next frame and computes its stereo
    in worker threads while tracking (:mod:`omnivo.vo.stream`).
    """
    cfg = with_overrides(config if config is not None else load_config(config_path), stereo=stereo,
                         build_map=build_map)
    seq = open_sequence(sequence) if isinstance(sequence, (str, Path)) else sequence
    _check_inputs(seq, cfg)
    out = Path(out_dir)
    graph = LoggedPoseGraph(cfg.pose_graph, graph_log_path(out))
    vo = Odometry(cfg, omnivo.stereo.load(cfg.stereo, **cfg.stereo_options), seq.rig, graph=graph)
    _make_out_dir(out)
    n = len(seq) if max_frames is None else min(len(seq), max(int(max_frames), 0))
    job = _Job(seq, cfg, out, vo, n, StateSaver(out))
    job.saver.start(RunSetup(str(seq.root), cfg.to_dict(), n), with_loops=cfg.loops.enabled)
    (out / RUN_JSON).unlink(missing_ok=True)  # an older run's: it must not pass for this one's
    graph.start_log()
    if cfg.map.enabled:
        job.mapper = TsdfMap(cfg.map, seq.rig, KeyframeStore(map_keyframes_dir(out)))
    _attach_loops(job)
    return _run(job, progress, observer, evaluate, prefetch)


def resume_run(out_dir: str | Path, *, progress: bool = True, observer: RunObserver | None = None,
               evaluate: bool = True, prefetch: bool = True) -> RunSummary:
    """Continue the run in ``out_dir`` (killed, failed or interrupted) after its last finished frame,
    with the sequence and config it was started with (:mod:`omnivo.vo.resume`; a run started on an
    opened sequence object resumes on its ``root`` folder); the outputs are those of an
    uninterrupted run.  InputError when ``out_dir`` holds no saved run."""
    out = Path(out_dir)
    point = load_resume_point(out)
    cfg = from_dict(OdometryConfig, point.setup.config, f"{out}/resume/setup.json")
    seq = open_sequence(point.setup.sequence)
    _check_inputs(seq, cfg)
    graph = LoggedPoseGraph(cfg.pose_graph, graph_log_path(out))
    replay(graph, graph.log_path, point.state.graph_size)
    graph.start_log()
    vo = Odometry(cfg, omnivo.stereo.load(cfg.stereo, **cfg.stereo_options), seq.rig, graph=graph)
    vo.restore(point.tracker, point.history, seq.__getitem__, point.chain)
    write_tum(out / TRAJECTORY_TUM, point.history.timestamps, vo.current_poses())
    saver = StateSaver(out, chain_last=point.chain[-1][0] if point.chain else -1)
    job = _Job(seq, cfg, out, vo, point.setup.frames, saver, start=point.state.frame + 1,
               frames_size=point.state.frames_size, stage_totals=dict(point.state.stage_totals))
    (out / RUN_JSON).unlink(missing_ok=True)
    if cfg.map.enabled:
        job.mapper = TsdfMap(cfg.map, seq.rig, KeyframeStore(map_keyframes_dir(out), keep_up_to=point.state.frame))
    _attach_loops(job)
    if job.loops is not None:
        _restore_loops(job, point)
    return _run(job, progress, observer, evaluate, prefetch)


def _restore_loops(job: _Job, point) -> None:
    """The saved loop state back into ``job.loops`` (database, results, random states), and the
    verifications that were pending at the saved frame submitted again (their keyframes' views
    recomputed from the sequence)."""
    frame = point.state.frame
    job.saver.loops = restore_loops(job.loops, resume_dir(job.out), point.loops, frame)
    for kf in pending_keyframes(job.loops, point.history.keyframes, frame):
        keyframe = job.seq[kf.index]
        job.loops.submit(kf, keyframe.bottom, job.vo.view_of(keyframe).stereo)


def _attach_loops(job: _Job) -> None:
    """Start loop closure and relocalisation with ``loops.enabled``."""
    if job.cfg.loops.enabled:
        job.loops = LoopClosure(job.cfg, job.seq.rig)
        job.vo.relocaliser = job.loops.relocalise


def _run(job: _Job, progress: bool, observer: RunObserver | None, evaluate: bool, prefetch: bool) -> RunSummary:
    """Track the job's frames from ``job.start`` on, write the outputs, tell the observer."""
    if observer is not None:
        observer.on_start(job.seq)
    t0 = time.perf_counter()
    failure = _track_all(job, progress, prefetch, observer)
    if job.loops is not None and failure is None:
        job.loops.finish(job.vo)
    elif job.loops is not None:
        job.loops.cancel()
    t_track = time.perf_counter() - t0
    job.vo.graph.close()
    run = job.vo.finish()
    batch = _final_batch(job, run) if failure is None else None
    run.timings.update(job.stage_totals)
    summary = _write_outputs(job, run, t0, t_track, evaluate, batch)
    if failure is None:
        job.saver.remove()
    if observer is not None:
        observer.on_finish(summary)
    if isinstance(failure, OmnivoError):
        raise type(failure)(f"{failure} (stopped after {len(run.indices)} frames; partial outputs in {job.out})") \
            from failure
    if failure is not None:
        raise failure
    return summary


class _From:
    """The frames of a sequence from ``start`` on (they keep their indices): ``view[i] = seq[start + i]``."""

    def __init__(self, seq, start: int):
        self.seq, self.start = seq, start

    def __getitem__(self, i: int):
        return self.seq[self.start + i]


def _track_all(job: _Job, progress: bool, prefetch: bool, observer: RunObserver | None) -> BaseException | None:
    """Track frames ``job.start`` … ``job.frames`` − 1 → the exception that stopped it (None: all done).

    The stereo of the frames comes from :func:`~omnivo.vo.stream.read_ahead`, in
    ``pipeline.stereo_workers`` threads (:meth:`~omnivo.vo.config.PipelineConfig.workers`); a backend
    with ``overlaps_tracking`` False (it keeps every core busy itself) computes it in this thread.
    """
    overlap = prefetch and getattr(job.vo.stereo, "overlaps_tracking", True)
    count = max(job.frames - job.start, 0)
    stereo_of = job.vo.stereo_functions(job.vo.cfg.pipeline.workers(job.vo.rig.width) if overlap else 1)
    rig = job.vo.rig
    frames = read_ahead(_From(job.seq, job.start), count, stereo_of, prefetch=prefetch, overlap=overlap,
                        while_filling=partial(job.vo.build_tables, rig.height, rig.width))
    with LiveFiles(job.out, job.frames_size) as live:
        try:
            with closing(frames):  # its worker threads finish here, also when tracking stops early
                # no bar object without progress: a disabled tqdm still builds a multiprocessing lock (20 ms)
                items = tqdm(frames, total=job.frames, initial=job.start, desc="omnivo run", unit="frame",
                             dynamic_ncols=True) if progress else frames
                for item in items:
                    _track_one(job, item, live, observer)
        except KeyboardInterrupt as exc:
            job.interrupted = True
            return exc
        except Exception as exc:  # noqa: BLE001 - outputs so far are written, then it is re-raised
            job.error = f"{type(exc).__name__}: {exc}"
            return exc
    return None


def _track_one(job: _Job, item: StreamedFrame, live: LiveFiles, observer: RunObserver | None) -> None:
    """Track one streamed frame: its lines in ``frames.jsonl`` and ``trajectory.tum``, its depth in
    the map, the observer, then the saved state."""
    result = job.vo.track(item.frame, item.stereo)
    if job.loops is not None:
        result.loops += job.loops.on_frame(result, job.vo)
    if result.loops:
        result.corrected_trajectory = job.vo.trajectory
    result.timings.update(read=item.read_s, stereo=item.stereo_s)
    for stage in ("read", "stereo"):
        job.stage_totals[stage] = job.stage_totals.get(stage, 0.0) + result.timings[stage]
    live.write(result)
    job.tracked += 1
    if job.mapper is not None and result.is_keyframe:
        job.mapper.add(result.index, result.bottom, result.stereo)
    if observer is not None:
        observer.on_frame(result)
    job.saver.save(result.index, job.vo, live.frames_size(), job.stage_totals, job.loops)


def _final_batch(job: _Job, run: RunResult) -> BatchResult | None:
    """With ``pose_graph.final_batch`` (None: when the run closed a loop), the run's whole graph
    optimised at once (:mod:`omnivo.vo.final_batch`); its poses replace ``run.poses``."""
    cfg = job.cfg.pose_graph
    closed = job.loops is not None and bool(job.loops.accepted)
    wanted = closed if cfg.final_batch is None else cfg.final_batch
    if not wanted or not len(run.indices):
        return None
    keys = run.indices.tolist()
    batch = optimise_log(job.vo.graph.log_path, job.vo.graph, dict(zip(keys, run.poses)),
                         cfg.final_batch_max_iterations)
    run.poses = np.stack([batch.poses.get(k, T) for k, T in zip(keys, run.poses)])
    run.timings["final_batch"] = batch.seconds
    return batch


def _write_outputs(job: _Job, run: RunResult, t0: float, t_track: float, evaluate: bool,
                   batch: BatchResult | None = None) -> RunSummary:
    seq, cfg, out = job.seq, job.cfg, job.out
    mapper = None if job.failed else job.mapper
    files = {"frames": str(out / FRAMES_FILE)}
    if len(run.indices):
        write_tum(out / TRAJECTORY_TUM, run.timestamps, run.poses)
        write_kitti(out / TRAJECTORY_KITTI, run.poses)
        files.update(trajectory_tum=str(out / TRAJECTORY_TUM), trajectory_kitti=str(out / TRAJECTORY_KITTI))
    else:
        (out / TRAJECTORY_TUM).unlink(missing_ok=True)  # the live file of no frame: not a valid TUM file
    map_info, cloud = None, None
    if mapper is not None and len(mapper):
        map_info, cloud = _write_map(mapper, run, out)
        files.update(map_mesh=str(out / MAP_MESH), map_points=str(out / MAP_POINTS))
    wall = time.perf_counter() - t0
    t_eval = time.perf_counter()
    evaluation, metrics = _trajectory_metrics(seq, run) if evaluate else (None, None)
    map_metrics = _map_metrics(seq, run, cloud, cfg) if evaluate and cloud is not None else None
    frames, tracked = len(run.indices), job.tracked  # tracked: by this process (fewer in a resumed run)
    summary = RunSummary(
        out_dir=out, frames=frames, lost=run.num_lost, keyframes=len(run.keyframes),
        tracking_fps=tracked / t_track if t_track > 0 else 0.0, end_to_end_fps=tracked / wall if wall > 0 else 0.0,
        metrics=metrics, map_metrics=map_metrics, files=files, run=run, evaluation=evaluation,
        loops=job.loops.accepted if job.loops is not None else [])
    doc = {
        "sequence": str(seq.root), "config": cfg.to_dict(), "versions": versions(),
        "frames": frames, "frames_in_sequence": len(seq), "lost": run.num_lost, "lost_frames":
        [int(i) for i, s in zip(run.indices, run.statuses) if s == "lost"], "keyframes": run.keyframes,
        "edges": run.num_edges, "timings_s": {k: round(v, 4) for k, v in run.timings.items()},
        "tracking_s": round(t_track, 3), "wall_s": round(wall, 3), "tracking_fps": round(summary.tracking_fps, 3),
        "end_to_end_fps": round(summary.end_to_end_fps, 3), "evaluation_s": round(time.perf_counter() - t_eval, 3),
        "metrics": summary.metrics, "map": map_info, "map_metrics": map_metrics,
        "final_batch": None if batch is None else batch.to_json(),
        "interrupted": job.interrupted, "error": job.error, "resumed_at_frame": job.start or None,
        "loops": [loop.to_json() for loop in summary.loops],
        "loop_closure": job.loops.summary() if job.loops is not None else None,
    }
    write_text_atomic(out / RUN_JSON, json.dumps(doc, indent=2))
    files["run_json"] = str(out / RUN_JSON)
    return summary


def _write_map(mapper, run: RunResult, out: Path):
    t = time.perf_counter()
    mesh, cloud = mapper.build(dict(zip(run.indices.tolist(), run.poses)))
    stats = write_map(mesh, cloud, out / MAP_MESH, out / MAP_POINTS)
    info = {"keyframes_fused": len(mapper), "vertices": stats.vertices, "triangles": stats.triangles,
            "points": stats.points, "build_s": round(time.perf_counter() - t, 3)}
    return info, cloud


def _map_metrics(seq, run: RunResult, cloud, cfg: OdometryConfig) -> dict | None:
    """Map accuracy / completeness against the sequence's scene.ply (None without it or GT poses)."""
    if seq.scene_mesh_path is None or seq.gt_poses is None or len(cloud.points) == 0:
        return None

    T_gt_est = alignment_from_poses(seq.gt_poses[run.indices], run.poses)
    return evaluate_map(np.asarray(cloud.points), read_scene(seq.scene_mesh_path), T_scene_map=T_gt_est,
                        viewpoints=(T_gt_est @ run.poses)[:, :3, 3], max_view_distance=cfg.map.max_depth_m).to_dict()
