"""Live view of an odometry run in rerun: images, stereo maps, cubemap matches, poses, map.

``RerunLogger(mode)`` opens a dedicated :class:`rerun.RecordingStream` (never the global one)
and sends a blueprint so the viewer opens on a useful layout::

    logger = RerunLogger("save:run.rrd")        # or "spawn" (native viewer) or "serve" (web viewer)
    for frame_result in ...:
        logger.log_frame(frame_result)            # the logger is also callable: logger(frame_result)
    logger.log_final(run_result, mesh="map_mesh.ply")
    logger.close()

Modes: ``spawn`` starts the native viewer and streams to it; ``serve`` streams to rerun's gRPC server
and web viewer (:mod:`omnivo.viz.rerun_server`: on 127.0.0.1, ports 9090 and 9876, unless
``serve:[HOST:]WEB_PORT[,GRPC_PORT]`` says otherwise); ``save:PATH.rrd`` writes a file that
``rerun PATH.rrd`` opens later.

Entities (all 3D ones under ``world``, the first camera frame: x right, y down, z forward)::

    world/camera                    Transform3D T_world_cam of the current frame (+ axes)
    world/trajectory/estimate       LineStrips3D of the estimated positions so far
    world/trajectory/ground_truth   LineStrips3D of the ground truth, moved into the estimate's
                                    world frame through the first frame that has both poses
    world/trajectory/*/past/<n>     the older parts of a strip longer than TRAJECTORY_CHUNK_FRAMES,
                                    logged once each (a frame's cost stays flat on a long run)
    world/keyframes                 Points3D of the keyframe positions
    world/keyframe/points           Points3D of the current keyframe's 3D points (coloured)
    world/map/mesh                  Mesh3D of the fused map (log_final)
    world/loops                     LineStrips3D: one segment per accepted loop, from the matched
                                    keyframe to the query; when a loop lands the trajectory, the
                                    keyframes and the loops are redrawn on the corrected poses (the
                                    FrameResult's ``corrected_trajectory``), and by log_final on the
                                    optimised ones
    images/{top,bottom,disparity,depth,uncertainty,cubemap}
                                    the stereo pair, colour-mapped stereo maps and the cubemap
                                    faces in a 3 × 2 mosaic …
    images/cubemap/{inliers,outliers,flow}
                                    … with the matches: inliers green, outliers red, inlier flow
    stats/{matches,inliers}         Scalars per frame
    log/frames                      TextLog line per frame (status, counts; lost frames as WARN;
                                    a loop with the correction it made)

Timelines: ``frame`` (frame index) and ``time`` (the sequence timestamp, seconds as a duration).

Everything that depends on the tracker's ``FrameResult`` is in :func:`frame_view`, which maps
it to a :class:`FrameView` (plain arrays); the rest only knows :class:`FrameView`.
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from omnivo.errors import InputError
from omnivo.geometry.poses import transform_points
from omnivo.viz import colormaps
from omnivo.viz.rerun_server import SERVE_SYNTAX, RerunServer, ServeAddress, parse_serve

MODE_HELP = f"spawn | {SERVE_SYNTAX} | save:PATH.rrd"
RRD_SUFFIX = ".rrd"
VIEWER_EXECUTABLE = "rerun"
SERVE_POLL_S = 0.5
"""Sleep between checks for Ctrl-C (and for the server stopping) while ``close()`` keeps a ``serve``
recording available."""

FRAME_TIMELINE = "frame"
TIME_TIMELINE = "time"

WORLD = "world"
CAMERA = "world/camera"
TRAJECTORY_EST = "world/trajectory/estimate"
TRAJECTORY_GT = "world/trajectory/ground_truth"
TRAJECTORY_PAST = "past"
TRAJECTORY_CHUNK_FRAMES = 256
"""A trajectory strip is logged again every frame with at most this many positions; the older
ones go, once, into finished pieces under ``<strip>/past/<n>``: without that an hour-long run would
log O(frames²) points (and keep every position in memory)."""
KEYFRAMES = "world/keyframes"
LOOPS = "world/loops"
KEYFRAME_POINTS = "world/keyframe/points"
MAP_MESH = "world/map/mesh"
IMAGE_NAMES = ("top", "bottom", "disparity", "depth", "uncertainty", "cubemap")
"""Image entities ``images/<name>``, in the order of the blueprint's grid."""
CUBEMAP = "images/cubemap"
CUBEMAP_INLIERS = f"{CUBEMAP}/inliers"
CUBEMAP_OUTLIERS = f"{CUBEMAP}/outliers"
CUBEMAP_FLOW = f"{CUBEMAP}/flow"
STATS = "stats"
STAT_NAMES = ("matches", "inliers")
FRAME_LOG = "log/frames"

MOSAIC_COLUMNS = 3
"""The six cubemap faces are shown as 2 rows × 3 columns, in ``FACE_NAMES`` order
(front, right, back / left, up, down)."""

ESTIMATE_RGB = (40, 120, 255)
GROUND_TRUTH_RGB = (160, 160, 160)
KEYFRAME_RGB = (255, 170, 0)
LOOP_RGB = (255, 0, 200)
INLIER_RGB = (0, 220, 0)
OUTLIER_RGB = (255, 40, 40)
FLOW_RGB = (255, 255, 0)
STAT_RGB = {"matches": (40, 120, 255), "inliers": INLIER_RGB}
LOST_STATUS = "lost"
"""Status of a frame the tracker could not align (``omnivo.vo.odometry.FrameStatus.LOST``): logged as a warning."""


@dataclass(frozen=True)
class RerunConfig:
    """What the live view logs and how it looks."""

    application_id: str = "omnivo"
    """rerun application id (the viewer keeps one blueprint per application id)."""
    jpeg_quality: int | None = 85
    """Images are sent JPEG-compressed at this quality (None = raw, about 10× larger)."""
    max_keyframe_points: int = 50_000
    """Keyframe point clouds are subsampled (evenly) to at most this many points."""
    camera_axis_length_m: float = 0.3
    trajectory_radius_m: float = 0.01
    point_radius_m: float = 0.01
    match_radius_px: float = 2.0
    depth_range_m: tuple[float, float] | None = None
    """(near, far) of the depth colour map; None = per frame (robust percentiles)."""
    disparity_max_px: float | None = None
    """Disparity of the lightest colour; None = per frame."""
    uncertainty_range_px: tuple[float, float] | None = None
    """(low, high) of the uncertainty colour map (log scale); None = per frame."""


@dataclass(frozen=True)
class RerunMode:
    """A parsed ``mode`` string: kind ``spawn``, ``serve`` or ``save``; the .rrd path (save) or where to
    listen (serve)."""

    kind: str
    path: Path | None = None
    serve: ServeAddress | None = None


def parse_mode(mode: str) -> RerunMode:
    """``spawn`` | ``serve[:[HOST:]WEB_PORT[,GRPC_PORT]]`` | ``save:PATH.rrd`` → :class:`RerunMode`
    (InputError otherwise)."""
    kind, _, arg = str(mode).partition(":")
    problem = None
    if kind == "spawn" and not arg:
        return RerunMode("spawn")
    if kind == "serve":
        try:
            return RerunMode("serve", serve=parse_serve(arg))
        except ValueError as e:
            problem = str(e)
    elif kind == "save":
        if arg.endswith(RRD_SUFFIX) and len(arg) > len(RRD_SUFFIX):
            return RerunMode("save", path=Path(arg))
        problem = f"the file {arg!r} must end in {RRD_SUFFIX}"
    reason = f": {problem}" if problem else ""
    raise InputError(f"--rerun {mode!r}: expected {MODE_HELP}{reason}")


@dataclass
class CubemapMatches:
    """Matches of one frame, drawn on the current frame's cubemap faces (face pixel index coords).

    face: (M,) int face of each match; xy_ref, xy_cur: (M, 2) its position in the reference
    (keyframe) and current frame on that face; inlier: (M,) bool.
    """

    face: np.ndarray
    xy_ref: np.ndarray
    xy_cur: np.ndarray
    inlier: np.ndarray


@dataclass
class FrameView:
    """Everything logged for one frame; any field may be None (it is then not logged).

    top, bottom: (H, W, 3) uint8; disparity (px), depth (m, 0 = invalid), uncertainty (px): (H, W);
    valid: (H, W) bool; faces: (F, N, N[, 3]) uint8 cubemap faces (grey or RGB) of the bottom
    image, on which ``matches`` are drawn; T_world_cam, T_world_cam_gt: (4, 4) (ground truth in
    its own world); keyframe_points: (P, 3) in the estimate's world frame, keyframe_colors:
    (P, 3) uint8; keyframe_index: the frame that is the current keyframe; note: free text for
    the frame log (why a frame was lost or became a keyframe).
    """

    index: int
    timestamp: float | None = None
    status: str = "ok"
    note: str = ""
    num_matches: int | None = None
    num_inliers: int | None = None
    top: np.ndarray | None = None
    bottom: np.ndarray | None = None
    disparity: np.ndarray | None = None
    depth: np.ndarray | None = None
    uncertainty: np.ndarray | None = None
    valid: np.ndarray | None = None
    faces: np.ndarray | None = None
    matches: CubemapMatches | None = None
    T_world_cam: np.ndarray | None = None
    T_world_cam_gt: np.ndarray | None = None
    keyframe_index: int | None = None
    keyframe_points: np.ndarray | None = None
    keyframe_colors: np.ndarray | None = None
    loops: tuple = ()
    """Loops that entered the graph at this frame: (query, match, correction_m, correction_deg) each."""
    corrected: tuple[np.ndarray, np.ndarray] | None = None
    """After those loops: (indices (N,), positions (N, 3)) of every frame so far on the corrected poses
    (None: no loop landed)."""


def frame_view(result: Any) -> FrameView:
    """The tracker's :class:`omnivo.vo.odometry.FrameResult` → :class:`FrameView` (a FrameView
    passes through).  The only code that knows FrameResult's fields (duck-typed: viz does not
    import vo).  Keyframe points go to the world frame and are coloured by their distance to the
    keyframe camera (the depth colour map: lighter = closer).
    """
    if isinstance(result, FrameView):
        return result
    try:
        stereo, m = result.stereo, result.matches
        points_kf = np.asarray(result.keyframe_points, dtype=np.float64).reshape(-1, 3)
        return FrameView(
            index=result.index, timestamp=result.timestamp, status=result.status, note=result.reason,
            num_matches=result.counts.get("matches"), num_inliers=result.counts.get("inliers"),
            top=result.top, bottom=result.bottom, disparity=stereo.disparity, depth=stereo.depth,
            uncertainty=stereo.uncertainty, valid=stereo.valid, faces=result.faces,
            matches=None if m is None else CubemapMatches(m.face, m.xy_ref, m.xy_tgt, result.match_inliers),
            T_world_cam=result.T_world_cam, T_world_cam_gt=result.T_world_cam_gt, keyframe_index=result.keyframe_index,
            keyframe_points=transform_points(result.keyframe_T_world_cam, points_kf),
            keyframe_colors=colormaps.colorize_depth(np.linalg.norm(points_kf, axis=1)),
            loops=tuple((lp.query, lp.match, lp.correction_m, lp.correction_deg) for lp in getattr(result, "loops", ())),
            corrected=_corrected_positions(getattr(result, "corrected_trajectory", None)),
        )
    except AttributeError as e:
        raise InputError(f"cannot visualise a {type(result).__name__}: {e}") from None


def make_blueprint():
    """The default layout: the 3D view on the left (large); on the right a 2 × 3 grid of the images,
    and below it the matches/inliers series and the frame log."""
    import rerun.blueprint as rrb

    images = [rrb.Spatial2DView(origin=f"images/{name}", name=name) for name in IMAGE_NAMES]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="trajectory, camera, keyframe points, map"),
            rrb.Vertical(
                rrb.Grid(*images, grid_columns=2, name="images"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin=STATS, name="matches / inliers"),
                    rrb.TextLogView(origin=FRAME_LOG, name="frames"),
                ),
                row_shares=[4, 1],
            ),
            column_shares=[3, 2],
        ),
    )


def cubemap_mosaic(faces: np.ndarray) -> np.ndarray:
    """Faces (F, N, N[, C]) → one image (rows·N, MOSAIC_COLUMNS·N[, C]), face k at :func:`tile_origin`."""
    faces = np.asarray(faces)
    count, n = faces.shape[0], faces.shape[1]
    rows = -(-count // MOSAIC_COLUMNS)
    mosaic = np.zeros((rows * n, MOSAIC_COLUMNS * n) + faces.shape[3:], dtype=faces.dtype)
    for k in range(count):
        x0, y0 = tile_origin(k, n)
        mosaic[y0:y0 + n, x0:x0 + n] = faces[k]
    return mosaic


def tile_origin(face, face_size: int) -> tuple[Any, Any]:
    """(x0, y0) pixel offset of face index ``face`` (int or (M,) array) in :func:`cubemap_mosaic`."""
    return (face % MOSAIC_COLUMNS) * face_size, (face // MOSAIC_COLUMNS) * face_size


def _positions(poses) -> np.ndarray:
    return np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)[:, :3, 3]


def _subsample(count: int, limit: int) -> np.ndarray:
    """Evenly spread indices of at most ``limit`` of ``count`` items."""
    if count <= limit:
        return np.arange(count)
    return np.linspace(0, count - 1, limit).astype(np.intp)


class RerunLogger:
    """Logs an odometry run to rerun; see the module docstring for modes, entities and timelines.

    mode: ``spawn`` | ``serve[:[HOST:]WEB_PORT[,GRPC_PORT]]`` | ``save:PATH.rrd``.  ground_truth:
    (N, 4, 4) T_world_cam of frame index 0 … N−1 in any world (a sequence's ``gt_poses``), drawn
    next to the estimate for frames whose result carries none.  hold_serve: in ``serve`` mode,
    ``close()`` keeps serving until Ctrl-C (what a command line wants; a library caller usually
    does not).
    """

    def __init__(
        self,
        mode: str,
        config: RerunConfig | None = None,
        *,
        ground_truth: np.ndarray | None = None,
        hold_serve: bool = False,
    ):
        import rerun as rr

        self._rr = rr
        self.mode = parse_mode(mode)
        self.config = config or RerunConfig()
        self.hold_serve = hold_serve
        self.ground_truth = None if ground_truth is None else np.asarray(ground_truth, dtype=np.float64)
        self.viewer_url: str | None = None
        self.server: RerunServer | None = None
        self.rec = rr.RecordingStream(self.config.application_id, recording_id=uuid.uuid4())
        self._open_sink(make_blueprint())
        self._log_static()
        self._est_positions: dict[int, np.ndarray] = {}
        self._gt_positions: dict[int, np.ndarray] = {}
        self._T_est_gt: np.ndarray | None = None
        self._keyframes: dict[int, np.ndarray] = {}
        self._pieces: dict[str, int] = {}
        """Finished pieces logged per trajectory strip."""
        self._logged_keyframe: int | None = None
        self._loops: list[tuple[int, int]] = []
        self.frames_logged = 0
        self._closed = False

    # --- setup --------------------------------------------------------------------------------
    def _open_sink(self, blueprint) -> None:
        mode, rec = self.mode, self.rec
        if mode.kind == "save":
            mode.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(mode.path, default_blueprint=blueprint)
        elif mode.kind == "spawn":
            self._rr.spawn(executable_path=_viewer_executable(), recording=rec, default_blueprint=blueprint)
        else:
            address = mode.serve
            warning = address.exposure_warning()
            if warning:
                print(warning, file=sys.stderr)
            self.server = RerunServer(address, _server_executable())
            rec.connect_grpc(address.grpc_url, default_blueprint=blueprint)
            self.viewer_url = address.viewer_url
            print(f"rerun: web viewer at {self.viewer_url}  (native viewer: rerun {address.grpc_url})")

    def _log_static(self) -> None:
        rr, rec, cfg = self._rr, self.rec, self.config
        rec.log(WORLD, rr.ViewCoordinates.RDF, static=True)
        rec.log(CAMERA, rr.TransformAxes3D(cfg.camera_axis_length_m), static=True)
        for name in STAT_NAMES:
            rec.log(f"{STATS}/{name}", rr.SeriesLines(colors=STAT_RGB[name], names=name), static=True)

    # --- per frame ----------------------------------------------------------------------------
    def __call__(self, frame_result: Any) -> None:
        self.log_frame(frame_result)

    def log_frame(self, frame_result: Any) -> None:
        """Log one tracked frame (a tracker ``FrameResult`` or a :class:`FrameView`)."""
        view = frame_view(frame_result)
        gt = self.ground_truth
        if view.T_world_cam_gt is None and gt is not None and 0 <= view.index < len(gt):
            view = dataclasses.replace(view, T_world_cam_gt=gt[view.index])
        self._set_time(view.index, view.timestamp)
        self._log_images(view)
        self._log_matches(view)
        self._log_poses(view)
        self._log_keyframe(view)
        self._log_loops(view)
        self._log_stats(view)
        self.frames_logged += 1

    def _set_time(self, index: int, timestamp: float | None) -> None:
        self.rec.set_time(FRAME_TIMELINE, sequence=int(index))
        if timestamp is not None:
            self.rec.set_time(TIME_TIMELINE, duration=float(timestamp))

    def _image(self, rgb: np.ndarray):
        """(H, W, 3) RGB or (H, W) grey uint8 → rerun image archetype (JPEG unless configured raw)."""
        rr, quality = self._rr, self.config.jpeg_quality
        rgb = np.ascontiguousarray(rgb)
        if quality is None:
            return rr.Image(rgb)
        bgr = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            return rr.Image(rgb)
        return rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg")

    def _log_images(self, view: FrameView) -> None:
        cfg = self.config
        images = {"top": view.top, "bottom": view.bottom}
        if view.disparity is not None:
            images["disparity"] = colormaps.colorize_disparity(view.disparity, view.valid, cfg.disparity_max_px)
        if view.depth is not None:
            near, far = cfg.depth_range_m or (None, None)
            images["depth"] = colormaps.colorize_depth(view.depth, near, far)
        if view.uncertainty is not None:
            low, high = cfg.uncertainty_range_px or (None, None)
            images["uncertainty"] = colormaps.colorize_uncertainty(view.uncertainty, view.valid, low, high)
        if view.faces is not None:
            images["cubemap"] = cubemap_mosaic(view.faces)
        for name, rgb in images.items():
            if rgb is not None:
                self.rec.log(f"images/{name}", self._image(rgb))

    def _log_matches(self, view: FrameView) -> None:
        """Matches on the face mosaic; a mosaic without matches clears the previous frame's."""
        if view.faces is None:
            return
        rr, rec, radius = self._rr, self.rec, self.config.match_radius_px
        n = np.asarray(view.faces).shape[1]
        matches = view.matches or CubemapMatches(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2)),
                                                 np.zeros(0, bool))
        face = np.asarray(matches.face, dtype=np.intp)
        offset = np.stack(tile_origin(face, n), axis=-1).astype(np.float64)
        cur = np.asarray(matches.xy_cur, dtype=np.float64).reshape(-1, 2) + offset
        ref = np.asarray(matches.xy_ref, dtype=np.float64).reshape(-1, 2) + offset
        inlier = np.asarray(matches.inlier, dtype=bool)
        rec.log(CUBEMAP_INLIERS, rr.Points2D(cur[inlier], colors=INLIER_RGB, radii=radius))
        rec.log(CUBEMAP_OUTLIERS, rr.Points2D(cur[~inlier], colors=OUTLIER_RGB, radii=radius))
        rec.log(CUBEMAP_FLOW, rr.LineStrips2D(np.stack([ref[inlier], cur[inlier]], axis=1), colors=FLOW_RGB))

    def _log_poses(self, view: FrameView) -> None:
        if view.T_world_cam is None:
            return
        rr, rec = self._rr, self.rec
        T = np.asarray(view.T_world_cam, dtype=np.float64)
        rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self._est_positions[view.index] = T[:3, 3]
        self._log_strip(TRAJECTORY_EST, self._est_positions, ESTIMATE_RGB)
        if view.T_world_cam_gt is not None:
            T_gt = np.asarray(view.T_world_cam_gt, dtype=np.float64)
            if self._T_est_gt is None:
                self._T_est_gt = T @ np.linalg.inv(T_gt)
            self._gt_positions[view.index] = (self._T_est_gt @ T_gt)[:3, 3]
            self._log_strip(TRAJECTORY_GT, self._gt_positions, GROUND_TRUTH_RGB)

    def _log_strip(self, entity: str, positions: dict[int, np.ndarray], color) -> None:
        """Log ``positions`` (index → xyz) as the strip ``entity``; beyond TRAJECTORY_CHUNK_FRAMES,
        the oldest go into finished pieces (and out of ``positions``; each piece ends where the
        next part starts)."""
        keys = sorted(positions)
        while len(keys) > TRAJECTORY_CHUNK_FRAMES:
            piece, keys = keys[:TRAJECTORY_CHUNK_FRAMES], keys[TRAJECTORY_CHUNK_FRAMES - 1:]
            count = self._pieces.get(entity, 0)
            self._log_line(f"{entity}/{TRAJECTORY_PAST}/{count}", [positions[i] for i in piece], color)
            self._pieces[entity] = count + 1
            for i in piece[:-1]:
                del positions[i]
        self._log_line(entity, [positions[i] for i in keys], color)

    def _log_line(self, entity: str, points: list[np.ndarray], color) -> None:
        self.rec.log(entity, self._rr.LineStrips3D([np.stack(points)], colors=color,
                                                   radii=self.config.trajectory_radius_m))

    def _log_keyframe(self, view: FrameView) -> None:
        if view.keyframe_index is None or view.keyframe_index == self._logged_keyframe:
            return
        rr, rec = self._rr, self.rec
        self._logged_keyframe = view.keyframe_index
        if view.keyframe_index in self._est_positions:
            self._keyframes[view.keyframe_index] = self._est_positions[view.keyframe_index]
            self._draw_keyframes()
        if view.keyframe_points is None:
            return
        points = np.asarray(view.keyframe_points, dtype=np.float32).reshape(-1, 3)
        keep = _subsample(len(points), self.config.max_keyframe_points)
        colors = None if view.keyframe_colors is None else np.asarray(view.keyframe_colors)[keep]
        rec.log(KEYFRAME_POINTS, rr.Points3D(points[keep], colors=colors, radii=self.config.point_radius_m))

    def _draw_keyframes(self) -> None:
        positions = np.stack([self._keyframes[i] for i in sorted(self._keyframes)])
        self.rec.log(KEYFRAMES, self._rr.Points3D(positions, colors=KEYFRAME_RGB, radii=2 * self.config.point_radius_m))

    def _log_loops(self, view: FrameView) -> None:
        if not view.loops:
            return
        self._loops += [(q, m) for q, m, *_ in view.loops]
        if view.corrected is not None:
            self._redraw_estimate(*view.corrected)
        self._draw_loops()

    def _redraw_estimate(self, indices: np.ndarray, positions: np.ndarray) -> None:
        """Draw the estimated trajectory and the keyframes anew on corrected positions (N, 3) of
        frames ``indices`` (N,): the finished pieces of the strip are logged again (those the new
        strip no longer has are cleared)."""
        old_pieces = self._pieces.pop(TRAJECTORY_EST, 0)
        by_index = dict(zip(np.asarray(indices).tolist(), np.asarray(positions, dtype=np.float64)))
        self._keyframes = {k: by_index[k] for k in self._keyframes if k in by_index}
        if self._keyframes:
            self._draw_keyframes()
        self._est_positions = by_index
        self._log_strip(TRAJECTORY_EST, self._est_positions, ESTIMATE_RGB)
        for n in range(self._pieces.get(TRAJECTORY_EST, 0), old_pieces):
            self.rec.log(f"{TRAJECTORY_EST}/{TRAJECTORY_PAST}/{n}", self._rr.Clear(recursive=False))

    def _draw_loops(self) -> None:
        pos = {**self._keyframes, **self._est_positions}   # both ends are keyframes
        segments = [np.stack([pos[m], pos[q]]) for q, m in self._loops if q in pos and m in pos]
        if segments:
            self.rec.log(LOOPS, self._rr.LineStrips3D(segments, colors=LOOP_RGB, radii=self.config.trajectory_radius_m))

    def _log_stats(self, view: FrameView) -> None:
        rr, rec = self._rr, self.rec
        counts = {"matches": view.num_matches, "inliers": view.num_inliers}
        for name, value in counts.items():
            if value is not None:
                rec.log(f"{STATS}/{name}", rr.Scalars(float(value)))
        parts = [f"frame {view.index}"]
        if view.timestamp is not None:
            parts.append(f"t={view.timestamp:.3f}s")
        parts.append(view.status)
        parts += [f"{value} {name}" for name, value in counts.items() if value is not None]
        if view.note:
            parts.append(view.note)
        parts += [f"loop {q} -> keyframe {m}: corrected {100 * dm:.1f} cm / {dd:.2f} deg" for q, m, dm, dd in view.loops]
        level = rr.TextLogLevel.WARN if view.status == LOST_STATUS else rr.TextLogLevel.INFO
        rec.log(FRAME_LOG, rr.TextLog(", ".join(parts), level=level))

    # --- end of run ---------------------------------------------------------------------------
    def log_final(self, run_result: Any = None, mesh: Any = None) -> None:
        """Log the optimised trajectory of ``run_result`` (if it has poses) and the map ``mesh``
        (a path to a mesh file, an Open3D ``TriangleMesh``, or None) at the last frame's time."""
        poses = _final_poses(run_result)
        if poses is not None and len(poses):  # the odometry's strip gives way to the optimised one
            self._redraw_estimate(np.arange(len(poses)), _positions(poses))
            self._draw_loops()
        if mesh is not None:
            self.log_mesh(mesh)

    def log_mesh(self, mesh: Any) -> None:
        """Log a mesh (path or Open3D ``TriangleMesh``) as ``world/map/mesh``."""
        vertices, triangles, colors, normals = _mesh_arrays(mesh)
        if len(vertices) == 0:
            return
        self.rec.log(
            MAP_MESH,
            self._rr.Mesh3D(
                vertex_positions=vertices, triangle_indices=triangles, vertex_colors=colors, vertex_normals=normals
            ),
        )

    def close(self) -> None:
        """Flush and close the sink (a ``save`` file is complete afterwards). With ``hold_serve``,
        a ``serve`` recording stays available until Ctrl-C (or until its server stops); then the
        server stops and its ports are free again."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.flush()
        except RuntimeError as e:  # e.g. a spawned viewer that could not start (no display)
            warnings.warn(f"rerun: the viewer did not receive all data: {e}", RuntimeWarning, stacklevel=2)
        if self.server is not None and self.hold_serve:
            print(f"rerun: still serving at {self.viewer_url}; press Ctrl-C to stop")
            try:
                while self.server.running():
                    time.sleep(SERVE_POLL_S)
            except KeyboardInterrupt:
                pass
        self.rec.disconnect()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> "RerunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _bundled_executable() -> str | None:
    """The rerun binary of the ``rerun_cli`` package (the SDK's own version), or None."""
    try:
        import rerun_cli
    except ImportError:
        return None
    bundled = Path(rerun_cli.__file__).with_name(VIEWER_EXECUTABLE)
    return str(bundled) if bundled.is_file() else None


def _viewer_executable() -> str:
    """Path of the rerun viewer: on PATH, next to this Python (an inactive venv), or in ``rerun_cli``."""
    found = shutil.which(VIEWER_EXECUTABLE) or shutil.which(VIEWER_EXECUTABLE, path=str(Path(sys.executable).parent))
    return found or _bundled_executable() or _no_viewer("spawn")


def _server_executable() -> str:
    """The rerun binary for ``serve``: the bundled one (the ``rerun`` on a venv's PATH is a Python
    launcher around it, which SIGTERM would not stop), else the one on PATH."""
    return _bundled_executable() or shutil.which(VIEWER_EXECUTABLE) or _no_viewer("serve")


def _no_viewer(kind: str):
    raise InputError(f"--rerun {kind}: the '{VIEWER_EXECUTABLE}' viewer was not found (pip install rerun-sdk); "
                     f"use --rerun save:PATH.rrd instead")


def _corrected_positions(trajectory) -> tuple[np.ndarray, np.ndarray] | None:
    """(indices, positions (N, 3)) of a FrameResult's ``corrected_trajectory`` (None when it has none)."""
    if trajectory is None:
        return None
    indices, poses = trajectory()
    return np.asarray(indices, dtype=np.int64), _positions(poses)


def _final_poses(run_result: Any) -> np.ndarray | None:
    """T_world_cam (N, 4, 4) of a run result (None if it has none)."""
    if run_result is None:
        return None
    poses = getattr(run_result, "poses", None)
    return None if poses is None else np.asarray(poses, dtype=np.float64)


def _mesh_arrays(mesh: Any):
    """(vertices (V, 3) float32, triangles (T, 3) uint32, colours (V, 3) uint8 | None, normals | None)."""
    if isinstance(mesh, (str, Path)):
        import open3d as o3d

        path = Path(mesh)
        if not path.is_file():
            raise InputError(f"{path}: mesh file not found")
        mesh = o3d.io.read_triangle_mesh(str(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float32)
    triangles = np.asarray(mesh.triangles, dtype=np.uint32)
    colors = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else None
    if colors is not None:
        colors = np.clip(np.rint(colors * 255), 0, 255).astype(np.uint8)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float32) if mesh.has_vertex_normals() else None
    return vertices, triangles, colors, normals
