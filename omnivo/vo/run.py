"""Run the odometry on a sequence folder and write every output (what ``omnivo run`` does).

Outputs in ``out_dir``:

- ``frames.jsonl``: one JSON line per frame, appended and flushed as it runs (status, counts,
  timings per stage in ms, the pose right after tracking as ``pose_tum``: tx ty tz qx qy qz qw);
- ``trajectory.tum`` / ``trajectory_kitti.txt``: the optimised T_world_cam of every processed
  frame (world = the first frame's bottom camera);
- ``map_mesh.ply`` / ``map_points.ply``: the TSDF map (unless the map is off);
- ``run.json``: config, versions, totals, fps, and with ground truth the trajectory metrics
  (``omnivo.eval.trajectory`` ``to_dict()``) and, with a scene mesh, the map metrics.

A failure or Ctrl-C mid-run still writes the trajectory of the frames done so far and ``run.json``
(with ``"interrupted"`` or ``"error"``; no map), then re-raises.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from omnivo.errors import OmnivoError, SequenceError
from omnivo.versions import versions
from .config import OdometryConfig, load_config
from .odometry import FrameResult, Odometry, RunResult

FRAMES_FILE = "frames.jsonl"
TRAJECTORY_TUM = "trajectory.tum"
TRAJECTORY_KITTI = "trajectory_kitti.txt"
MAP_MESH = "map_mesh.ply"
MAP_POINTS = "map_points.ply"
RUN_JSON = "run.json"


@dataclass
class RunSummary:
    """What :func:`run_sequence` did (also written to ``run.json``)."""

    out_dir: Path
    frames: int
    lost: int
    keyframes: int
    tracking_fps: float
    """Frames per second of reading + tracking (stereo, matching, alignment, pose graph)."""
    end_to_end_fps: float
    """Frames per second including the map build and writing the outputs (not the evaluation)."""
    metrics: dict | None
    map_metrics: dict | None
    files: dict[str, str] = field(default_factory=dict)
    run: RunResult | None = None

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) optimised T_world_cam (as ``run.poses``)."""
        return self.run.poses

    @property
    def timestamps(self) -> np.ndarray:
        return self.run.timestamps


def _frame_line(result: FrameResult) -> str:
    from omnivo.geometry.poses import pose_to_quat

    t, q = pose_to_quat(result.T_world_cam)
    d = result.to_json()
    d["pose_tum"] = [round(float(x), 7) for x in (*t, *q)]
    return json.dumps(d)


def _trajectory_metrics(seq, run: RunResult) -> dict | None:
    """``TrajectoryMetrics.to_dict()`` of the run against the ground truth (None without GT)."""
    if seq.gt_poses is None or len(run.indices) < 2:
        return None
    from evo.core.trajectory import PoseTrajectory3D

    from omnivo.eval.trajectory import evaluate

    ref = PoseTrajectory3D(poses_se3=list(seq.gt_poses[run.indices]), timestamps=run.timestamps.copy())
    est = PoseTrajectory3D(poses_se3=list(run.poses), timestamps=run.timestamps.copy())
    try:
        return evaluate(ref, est).to_dict()
    except Exception as exc:  # noqa: BLE001 - a degenerate trajectory (InputError, evo's own errors):
        return {"error": f"{type(exc).__name__}: {exc}"}  # report it, keep the outputs


def _check_inputs(seq, cfg: OdometryConfig) -> None:
    if len(seq) < 1:
        raise SequenceError(f"{seq.root}: the sequence has no frames")
    if cfg.stereo == "gt" and not seq.has_depth:
        raise SequenceError(f"{seq.root}: --stereo gt needs ground-truth depth (a depth/ folder); this sequence has none")


def run_sequence(sequence: str | Path, out_dir: str | Path, *, stereo: str | None = None,
                 config: OdometryConfig | None = None, config_path: str | Path | None = None,
                 max_frames: int | None = None, build_map: bool | None = None, progress: bool = True,
                 on_frame: Callable[[FrameResult], None] | None = None,
                 on_finish: Callable[[RunResult, dict], None] | None = None, evaluate: bool = True,
                 prefetch: bool = True) -> RunSummary:
    """Track a sequence and write the outputs (see the module docstring).

    stereo overrides ``config.stereo``; build_map overrides ``config.map.enabled``;
    on_frame is called with every :class:`FrameResult` (a live viewer), on_finish with the
    :class:`RunResult` and the written files (name → path); evaluate=False skips the metrics;
    prefetch reads the next frame and computes its stereo in a worker thread while tracking.
    """
    import omnivo.stereo
    from omnivo.io.sequence import open_sequence

    cfg = config if config is not None else load_config(config_path)
    if stereo is not None:
        cfg.stereo = stereo
    if build_map is not None:
        cfg.map.enabled = build_map
    seq = open_sequence(sequence)
    _check_inputs(seq, cfg)
    matcher = omnivo.stereo.load(cfg.stereo, **cfg.stereo_options)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = len(seq) if max_frames is None else min(len(seq), max(int(max_frames), 0))
    vo = Odometry(cfg, matcher, seq.calib)
    mapper = None
    state = {"interrupted": False, "error": None}
    mappers: list = []
    stage_totals: dict[str, float] = {}
    failure: BaseException | None = None
    t0 = time.perf_counter()
    with open(out / FRAMES_FILE, "w", buffering=1) as log:
        try:
            _track_all(seq, n, vo, cfg, log, progress, on_frame, mappers, prefetch, stage_totals)
        except KeyboardInterrupt as exc:
            state["interrupted"], failure = True, exc
        except Exception as exc:  # noqa: BLE001 - outputs so far are written, then it is re-raised
            state["error"], failure = f"{type(exc).__name__}: {exc}", exc
    t_track = time.perf_counter() - t0
    run = vo.finish()
    run.timings.update(stage_totals)
    mapper = mappers[0] if mappers and failure is None else None
    summary = _write_outputs(seq, cfg, out, run, mapper, t0, t_track, state, evaluate)
    if on_finish is not None:
        on_finish(run, summary.files)
    if isinstance(failure, OmnivoError):
        raise type(failure)(f"{failure} (stopped after {len(run.indices)} frames; partial outputs in {out})") \
            from failure
    if failure is not None:
        raise failure
    return summary


READ_AHEAD = 2
"""Frames read ahead by the reader thread while the stereo thread and the tracker work."""


def _read(frame) -> tuple:
    """Read (and check) a frame's two images → (frame, read_s)."""
    t = time.perf_counter()
    frame.top, frame.bottom
    return frame, time.perf_counter() - t


def _stereo(vo: Odometry, frame, read_s: float) -> tuple:
    """Compute a read frame's stereo → (frame, stereo, read_s, stereo_s)."""
    t = time.perf_counter()
    stereo = vo.stereo_of(frame)
    return frame, stereo, read_s, time.perf_counter() - t


def _stereo_of_read(vo: Odometry, read_future) -> tuple:
    return _stereo(vo, *read_future.result())


def _track_all(seq, n: int, vo: Odometry, cfg: OdometryConfig, log, progress: bool, on_frame, mappers: list,
               prefetch: bool, stage_totals: dict):
    """Track frames 0 … n−1; the map (created at the first keyframe) is appended to ``mappers``.

    With ``prefetch`` a reader thread reads ``READ_AHEAD`` frames ahead and a stereo thread computes
    the next frame's stereo while the current one is tracked (three stages in a pipeline; image
    decoding and OpenCV release the GIL, so both cores work); a backend with ``overlaps_tracking``
    False (it keeps every core busy itself) computes its stereo in this thread, between the reads.
    """
    from concurrent.futures import ThreadPoolExecutor

    from tqdm import tqdm

    from omnivo.mapping.tsdf import TsdfMap

    overlap = prefetch and getattr(vo.stereo, "overlaps_tracking", True)
    with ThreadPoolExecutor(max_workers=1) as readers, ThreadPoolExecutor(max_workers=1) as pool:
        reads = {j: readers.submit(_read, seq[j]) for j in range(min(READ_AHEAD, n))} if prefetch else {}
        ahead = pool.submit(_stereo_of_read, vo, reads.pop(0)) if overlap and n else None
        for i in tqdm(range(n), desc="omnivo run", unit="frame", disable=not progress, dynamic_ncols=True):
            if prefetch and i + READ_AHEAD < n:
                reads[i + READ_AHEAD] = readers.submit(_read, seq[i + READ_AHEAD])
            if overlap:
                frame, stereo, read_s, stereo_s = ahead.result()
                ahead = pool.submit(_stereo_of_read, vo, reads.pop(i + 1)) if i + 1 < n else None
            elif prefetch:  # read ahead, stereo here (a backend that uses every core itself)
                frame, stereo, read_s, stereo_s = _stereo(vo, *reads.pop(i).result())
            else:
                frame, stereo, read_s, stereo_s = _stereo(vo, *_read(seq[i]))
            result = vo.track(frame, stereo)
            result.timings.update(read=read_s, stereo=stereo_s)
            for stage in ("read", "stereo"):
                stage_totals[stage] = stage_totals.get(stage, 0.0) + result.timings[stage]
            log.write(_frame_line(result) + "\n")
            if cfg.map.enabled and result.is_keyframe:
                if not mappers:
                    h, w = result.bottom.shape[:2]
                    mappers.append(TsdfMap(cfg.map, h, w, seq.calib.baseline, seq.calib.fov_deg))
                mappers[0].add(result.index, result.bottom, result.stereo)
            if on_frame is not None:
                on_frame(result)


def _write_outputs(seq, cfg, out: Path, run: RunResult, mapper, t0: float, t_track: float, state,
                   evaluate: bool) -> RunSummary:
    from omnivo.io.trajectory import write_kitti, write_tum

    files = {"frames": str(out / FRAMES_FILE)}
    if len(run.indices):
        write_tum(out / TRAJECTORY_TUM, run.timestamps, run.poses)
        write_kitti(out / TRAJECTORY_KITTI, run.poses)
        files.update(trajectory_tum=str(out / TRAJECTORY_TUM), trajectory_kitti=str(out / TRAJECTORY_KITTI))
    map_info, cloud = None, None
    if mapper is not None and len(mapper):
        map_info, cloud = _write_map(mapper, run, out)
        files.update(map_mesh=str(out / MAP_MESH), map_points=str(out / MAP_POINTS))
    wall = time.perf_counter() - t0
    t_eval = time.perf_counter()
    metrics = _trajectory_metrics(seq, run) if evaluate else None
    map_metrics = _map_metrics(seq, run, cloud, cfg) if evaluate and cloud is not None else None
    frames = len(run.indices)
    summary = RunSummary(
        out_dir=out, frames=frames, lost=run.num_lost, keyframes=len(run.keyframes),
        tracking_fps=frames / t_track if t_track > 0 else 0.0, end_to_end_fps=frames / wall if wall > 0 else 0.0,
        metrics=metrics, map_metrics=map_metrics, files=files, run=run)
    doc = {
        "sequence": str(seq.root), "config": cfg.to_dict(), "versions": versions(),
        "frames": frames, "frames_in_sequence": len(seq), "lost": run.num_lost, "lost_frames":
        [int(i) for i, s in zip(run.indices, run.statuses) if s == "lost"], "keyframes": run.keyframes,
        "edges": run.num_edges, "timings_s": {k: round(v, 4) for k, v in run.timings.items()},
        "tracking_s": round(t_track, 3), "wall_s": round(wall, 3), "tracking_fps": round(summary.tracking_fps, 3),
        "end_to_end_fps": round(summary.end_to_end_fps, 3), "evaluation_s": round(time.perf_counter() - t_eval, 3),
        "metrics": summary.metrics, "map": map_info, "map_metrics": map_metrics,
        "interrupted": state["interrupted"], "error": state["error"],
    }
    (out / RUN_JSON).write_text(json.dumps(doc, indent=2))
    files["run_json"] = str(out / RUN_JSON)
    return summary


def _write_map(mapper, run: RunResult, out: Path):
    from omnivo.mapping.tsdf import write_map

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
    from omnivo.mapping.map_eval import alignment_from_poses, evaluate_map, read_scene

    T_gt_est = alignment_from_poses(seq.gt_poses[run.indices], run.poses)
    return evaluate_map(np.asarray(cloud.points), read_scene(seq.scene_mesh_path), T_scene_map=T_gt_est,
                        viewpoints=(T_gt_est @ run.poses)[:, :3, 3], max_view_distance=cfg.map.max_depth_m).to_dict()
