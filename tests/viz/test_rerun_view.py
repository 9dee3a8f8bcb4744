"""RerunLogger: save a few synthetic frames to an .rrd, read it back with the rerun SDK, check it."""

from __future__ import annotations

import socket
from dataclasses import dataclass

import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.geometry.poses import make_pose, exp_so3
from omnivo.viz import rerun_view as rv

H, W, FACE = 32, 64, 16
NUM_FRAMES = 4
NUM_MATCHES = 40
DT = 0.1
KEYFRAME_EVERY = 2


@dataclass
class RrdContent:
    """What an .rrd holds: per entity the frame indices and time values of its temporal rows (sorted
    by frame), the static entities, the component columns per entity (one list of instances per
    row), and the blueprint's views (space origin → view class)."""

    frames: dict[str, list[int]]
    times: dict[str, list[float]]
    static: set[str]
    columns: dict[str, dict[str, list]]
    views: dict[str, str]

    def last(self, entity: str, column: str):
        return self.columns[entity][column][-1]


def read_rrd(path) -> RrdContent:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    frames, times, columns, static = {}, {}, {}, set()
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        names = batch.schema.names
        if chunk.is_static:
            static.add(entity)
            continue
        frames.setdefault(entity, []).extend(batch.column(rv.FRAME_TIMELINE).to_pylist())
        if rv.TIME_TIMELINE in names:
            times.setdefault(entity, []).extend(
                t.total_seconds() for t in batch.column(rv.TIME_TIMELINE).to_pylist()
            )
        for name in names:
            if ":" in name:
                columns.setdefault(entity, {}).setdefault(name, []).extend(batch.column(name).to_pylist())
    order = {e: np.argsort(f, kind="stable") for e, f in frames.items()}
    for entity, idx in order.items():
        frames[entity] = [frames[entity][i] for i in idx]
        if entity in times:
            times[entity] = [times[entity][i] for i in idx]
        for name, values in columns.get(entity, {}).items():
            columns[entity][name] = [values[i] for i in idx]
    views = {}
    (blueprint,) = reader.blueprints()
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            (origin,) = batch.column("ViewBlueprint:space_origin").to_pylist()[-1]
            (kind,) = batch.column("ViewBlueprint:class_identifier").to_pylist()[-1]
            views[origin.lstrip("/")] = kind
    return RrdContent(frames, times, static, columns, views)


def fake_views(rng, count=NUM_FRAMES, gt_offset=None):
    """Frames moving 0.1 m along z and turning a little; ground truth = estimate in another world."""
    gt_offset = make_pose(exp_so3(np.array([0.3, -0.2, 0.1])), np.array([5.0, 1.0, -2.0])) \
        if gt_offset is None else gt_offset
    views = []
    for i in range(count):
        T = make_pose(exp_so3(np.array([0.0, 0.05 * i, 0.0])), np.array([0.02 * i, 0.0, 0.1 * i]))
        inlier = rng.random(NUM_MATCHES) < 0.7
        matches = rv.CubemapMatches(
            face=rng.integers(0, 6, NUM_MATCHES),
            xy_ref=rng.uniform(0, FACE - 1, (NUM_MATCHES, 2)),
            xy_cur=rng.uniform(0, FACE - 1, (NUM_MATCHES, 2)),
            inlier=inlier,
        )
        depth = rng.uniform(0.5, 5.0, (H, W)).astype(np.float32)
        depth[0] = 0.0
        keyframe = i - i % KEYFRAME_EVERY
        views.append(rv.FrameView(
            index=i, timestamp=DT * i, status="tracked", num_matches=NUM_MATCHES, num_inliers=int(inlier.sum()),
            note="new keyframe" if keyframe == i else "",
            top=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
            bottom=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
            disparity=rng.uniform(0, 4, (H, W)).astype(np.float32), depth=depth,
            uncertainty=rng.uniform(0.1, 2.0, (H, W)).astype(np.float32), valid=depth > 0,
            faces=rng.integers(0, 256, (6, FACE, FACE), dtype=np.uint8), matches=matches, T_world_cam=T, T_world_cam_gt=gt_offset @ T,
            keyframe_index=keyframe, keyframe_points=rng.normal(size=(100 + keyframe, 3)),
            keyframe_colors=rng.integers(0, 256, (100 + keyframe, 3), dtype=np.uint8),
        ))
    return views


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Four frames and a final mesh saved to an .rrd; returns (views, content)."""
    import open3d as o3d

    path = tmp_path_factory.mktemp("rrd") / "sub" / "run.rrd"
    views = fake_views(np.random.default_rng(0))
    mesh = o3d.geometry.TriangleMesh.create_box(1.0, 2.0, 3.0)
    mesh.paint_uniform_color([0.2, 0.4, 0.6])
    with rv.RerunLogger(f"save:{path}") as logger:
        for view in views:
            logger(view)
        logger.log_final(mesh=mesh)
        assert logger.frames_logged == NUM_FRAMES
    return views, read_rrd(path)


class TestParseMode:
    @pytest.mark.parametrize("mode, expected", [
        ("spawn", rv.RerunMode("spawn")),
        ("serve", rv.RerunMode("serve", serve=rv.ServeAddress("127.0.0.1", 9090, 9876))),
        ("serve:9877", rv.RerunMode("serve", serve=rv.ServeAddress("127.0.0.1", 9877, 9876))),
        ("serve:0.0.0.0:9000,9001", rv.RerunMode("serve", serve=rv.ServeAddress("0.0.0.0", 9000, 9001))),
        ("save:out/run.rrd", rv.RerunMode("save", path=rv.Path("out/run.rrd"))),
    ])
    def test_valid(self, mode, expected):
        assert rv.parse_mode(mode) == expected

    @pytest.mark.parametrize("mode", ["", "save", "save:", "save:run.txt", "save:.rrd", "serve:http", "serve:9090,9090",
                                      "serve:9876", "spawn:1", "web"])
    def test_invalid_names_argument(self, mode):
        with pytest.raises(InputError, match="--rerun"):
            rv.parse_mode(mode)


class TestMosaic:
    def test_tiles_in_face_order(self):
        faces = np.arange(6, dtype=np.uint8)[:, None, None] * np.ones((6, 4, 4), np.uint8)
        mosaic = rv.cubemap_mosaic(faces)
        assert mosaic.shape == (8, 12)
        for k in range(6):
            x0, y0 = rv.tile_origin(k, 4)
            assert np.all(mosaic[y0:y0 + 4, x0:x0 + 4] == k)

    def test_tile_origin_vectorised(self):
        x0, y0 = rv.tile_origin(np.array([0, 2, 3, 5]), 10)
        np.testing.assert_array_equal(x0, [0, 20, 0, 20])
        np.testing.assert_array_equal(y0, [0, 0, 10, 10])


class TestRecording:
    def test_entities(self, recording):
        _, rrd = recording
        per_frame = {
            *(f"images/{name}" for name in rv.IMAGE_NAMES),
            rv.CUBEMAP_INLIERS, rv.CUBEMAP_OUTLIERS, rv.CUBEMAP_FLOW, rv.CAMERA, rv.TRAJECTORY_EST,
            rv.TRAJECTORY_GT, rv.FRAME_LOG, *(f"{rv.STATS}/{name}" for name in rv.STAT_NAMES),
        }
        assert set(rrd.frames) == per_frame | {rv.KEYFRAMES, rv.KEYFRAME_POINTS, rv.MAP_MESH}
        for entity in per_frame:
            assert rrd.frames[entity] == list(range(NUM_FRAMES)), entity
            assert rrd.times[entity] == pytest.approx([DT * i for i in range(NUM_FRAMES)]), entity
        assert {rv.WORLD, rv.CAMERA} <= rrd.static

    def test_keyframe_points_only_when_keyframe_changes(self, recording):
        views, rrd = recording
        keyframes = sorted({v.keyframe_index for v in views})
        assert rrd.frames[rv.KEYFRAME_POINTS] == keyframes
        sizes = [len(p) for p in rrd.columns[rv.KEYFRAME_POINTS]["Points3D:positions"]]
        assert sizes == [100 + k for k in keyframes]
        kf_positions = np.array(rrd.last(rv.KEYFRAMES, "Points3D:positions"))
        np.testing.assert_allclose(kf_positions, [views[k].T_world_cam[:3, 3] for k in keyframes], atol=1e-6)

    def test_trajectories(self, recording):
        views, rrd = recording
        est = np.array(rrd.last(rv.TRAJECTORY_EST, "LineStrips3D:strips")[0])
        gt = np.array(rrd.last(rv.TRAJECTORY_GT, "LineStrips3D:strips")[0])
        expected = np.array([v.T_world_cam[:3, 3] for v in views])
        np.testing.assert_allclose(est, expected, atol=1e-6)
        # ground truth lives in another world; it is shown through the first frame's poses
        np.testing.assert_allclose(gt, expected, atol=1e-5)
        first_strip = rrd.columns[rv.TRAJECTORY_EST]["LineStrips3D:strips"][0][0]
        assert len(first_strip) == 1

    def test_camera_pose(self, recording):
        views, rrd = recording
        np.testing.assert_allclose(rrd.last(rv.CAMERA, "Transform3D:translation")[0], views[-1].T_world_cam[:3, 3],
                                   atol=1e-6)
        mat = np.array(rrd.last(rv.CAMERA, "Transform3D:mat3x3")[0]).reshape(3, 3, order="F")  # column-major
        np.testing.assert_allclose(mat, views[-1].T_world_cam[:3, :3], atol=1e-6)

    def test_matches_split_and_offset(self, recording):
        views, rrd = recording
        m = views[-1].matches
        inliers = np.array(rrd.last(rv.CUBEMAP_INLIERS, "Points2D:positions"))
        outliers = np.array(rrd.last(rv.CUBEMAP_OUTLIERS, "Points2D:positions"))
        assert len(inliers) == m.inlier.sum() and len(outliers) == (~m.inlier).sum()
        x0, y0 = rv.tile_origin(m.face[m.inlier], FACE)
        np.testing.assert_allclose(inliers, m.xy_cur[m.inlier] + np.stack([x0, y0], -1), atol=1e-4)
        assert len(rrd.last(rv.CUBEMAP_FLOW, "LineStrips2D:strips")) == m.inlier.sum()

    def test_stats_and_log(self, recording):
        views, rrd = recording
        inliers = [s[0] for s in rrd.columns[f"{rv.STATS}/inliers"]["Scalars:scalars"]]
        assert inliers == [v.num_inliers for v in views]
        text = [row[0] for row in rrd.columns[rv.FRAME_LOG]["TextLog:text"]]
        assert text[2] == f"frame 2, t=0.200s, tracked, {NUM_MATCHES} matches, {views[2].num_inliers} inliers, new keyframe"
        assert "new keyframe" not in text[1]

    def test_mesh(self, recording):
        _, rrd = recording
        assert rrd.frames[rv.MAP_MESH] == [NUM_FRAMES - 1]  # logged at the last frame's time
        assert len(rrd.last(rv.MAP_MESH, "Mesh3D:vertex_positions")) == 8
        assert len(rrd.last(rv.MAP_MESH, "Mesh3D:triangle_indices")) == 12

    def test_blueprint_sent(self, recording):
        _, rrd = recording
        assert rrd.views[rv.WORLD] == "3D"
        assert all(rrd.views[f"images/{name}"] == "2D" for name in rv.IMAGE_NAMES)
        assert rrd.views[rv.STATS] == "TimeSeries"
        assert rrd.views[rv.FRAME_LOG] == "TextLog"


class TestLogger:
    def test_final_trajectory_replaces_estimate(self, tmp_path):
        path = tmp_path / "final.rrd"
        views = fake_views(np.random.default_rng(1), count=2)
        optimised = np.stack([make_pose(np.eye(3), np.array([0.0, 0.0, z])) for z in (0.0, 0.5)])

        @dataclass
        class Run:
            poses: np.ndarray

        with rv.RerunLogger(f"save:{path}", rv.RerunConfig(jpeg_quality=None)) as logger:
            for view in views:
                logger.log_frame(view)
            logger.log_final(Run(optimised))
        rrd = read_rrd(path)
        np.testing.assert_allclose(rrd.last(rv.TRAJECTORY_EST, "LineStrips3D:strips")[0], optimised[:, :3, 3])
        assert "Image:buffer" in rrd.columns["images/top"]  # raw images with jpeg_quality=None

    def test_long_trajectory_in_finished_pieces(self, tmp_path, monkeypatch):
        """Past TRAJECTORY_CHUNK_FRAMES the live strip stays short and the older positions go, once,
        into pieces that join up; the logger keeps only the live strip's positions."""
        monkeypatch.setattr(rv, "TRAJECTORY_CHUNK_FRAMES", 3)
        path = tmp_path / "long.rrd"
        views = fake_views(np.random.default_rng(2), count=8)
        with rv.RerunLogger(f"save:{path}", rv.RerunConfig(jpeg_quality=None)) as logger:
            for view in views:
                logger.log_frame(view)
                assert len(logger._est_positions) <= 3 and len(logger._gt_positions) <= 3
        rrd = read_rrd(path)
        pieces = [f"{rv.TRAJECTORY_EST}/{rv.TRAJECTORY_PAST}/{n}" for n in range(3)]
        assert [rrd.frames[p] for p in pieces] == [[3], [5], [7]]  # each logged once, when it filled up
        joined = [np.array(rrd.last(p, "LineStrips3D:strips")[0]) for p in pieces]
        joined.append(np.array(rrd.last(rv.TRAJECTORY_EST, "LineStrips3D:strips")[0]))
        assert all(len(j) <= 3 for j in joined)
        path_xyz = np.concatenate([joined[0]] + [j[1:] for j in joined[1:]])
        np.testing.assert_allclose(path_xyz, [np.asarray(v.T_world_cam)[:3, 3] for v in views], atol=1e-6)

    def test_loops_are_drawn_and_redrawn_on_the_optimised_poses(self, tmp_path):
        path = tmp_path / "loops.rrd"
        views = fake_views(np.random.default_rng(4), count=3)
        views[2] = rv.dataclasses.replace(views[2], loops=((2, 0, 0.031, 0.4),))
        optimised = np.stack([make_pose(np.eye(3), np.array([0.0, 0.0, z])) for z in (0.0, 0.5, 0.1)])

        @dataclass
        class Run:
            poses: np.ndarray

        with rv.RerunLogger(f"save:{path}") as logger:
            for view in views:
                logger.log_frame(view)
            live = np.array([views[0].T_world_cam[:3, 3], views[2].T_world_cam[:3, 3]])
            logger.log_final(Run(optimised))
        rrd = read_rrd(path)
        strips = rrd.columns[rv.LOOPS]["LineStrips3D:strips"]
        np.testing.assert_allclose(np.array(strips[0][0]), live, atol=1e-6)
        np.testing.assert_allclose(np.array(strips[-1][0]), optimised[[0, 2], :3, 3], atol=1e-6)
        assert "loop 2 -> keyframe 0: corrected 3.1 cm / 0.40 deg" in str(rrd.columns[rv.FRAME_LOG])

    def test_a_loop_redraws_the_trajectory_on_the_corrected_poses(self, tmp_path, monkeypatch):
        """When a loop lands, the live strip, its finished pieces, the keyframes and the loop segment
        are drawn again on the corrected positions the frame brings."""
        monkeypatch.setattr(rv, "TRAJECTORY_CHUNK_FRAMES", 3)
        path = tmp_path / "corrected.rrd"
        views = fake_views(np.random.default_rng(6), count=6)
        corrected = np.array([[0.0, 0.0, 0.2 * i] for i in range(6)]) + [1.0, 0.0, 0.0]
        views[5] = rv.dataclasses.replace(views[5], loops=((4, 0, 0.05, 1.0),), corrected=(np.arange(6), corrected))
        with rv.RerunLogger(f"save:{path}", rv.RerunConfig(jpeg_quality=None)) as logger:
            for view in views:
                logger.log_frame(view)
        rrd = read_rrd(path)
        pieces = [f"{rv.TRAJECTORY_EST}/{rv.TRAJECTORY_PAST}/{n}" for n in range(2)]
        # logged once as the odometry went (frames 3 and 5) and again on the corrected poses (frame 5)
        assert rrd.frames[pieces[0]] == [3, 5] and rrd.frames[pieces[1]] == [5, 5]
        joined = [np.array(rrd.last(p, "LineStrips3D:strips")[0]) for p in pieces]
        joined.append(np.array(rrd.last(rv.TRAJECTORY_EST, "LineStrips3D:strips")[0]))
        np.testing.assert_allclose(np.concatenate([joined[0]] + [j[1:] for j in joined[1:]]), corrected, atol=1e-6)
        np.testing.assert_allclose(np.array(rrd.last(rv.KEYFRAMES, "Points3D:positions")), corrected[[0, 2, 4]],
                                   atol=1e-6)
        np.testing.assert_allclose(np.array(rrd.last(rv.LOOPS, "LineStrips3D:strips")[0]), corrected[[0, 4]], atol=1e-6)

    def test_missing_fields_are_skipped(self, tmp_path):
        path = tmp_path / "sparse.rrd"
        with rv.RerunLogger(f"save:{path}") as logger:
            logger.log_frame(rv.FrameView(index=0, status="lost"))
            logger.log_frame(rv.FrameView(index=1, bottom=np.zeros((H, W, 3), np.uint8)))
        rrd = read_rrd(path)
        assert set(rrd.frames) == {rv.FRAME_LOG, "images/bottom"}
        assert rrd.columns[rv.FRAME_LOG]["TextLog:level"] == [["WARN"], ["INFO"]]

    def test_mesh_file_missing(self, tmp_path):
        with rv.RerunLogger(f"save:{tmp_path / 'm.rrd'}") as logger:
            with pytest.raises(InputError, match="nope.ply"):
                logger.log_mesh(tmp_path / "nope.ply")

    def test_serve_on_a_busy_port(self):
        with socket.socket() as busy:
            busy.bind(("127.0.0.1", 0))
            busy.listen()
            port = busy.getsockname()[1]
            with pytest.raises(InputError, match=f"--rerun serve: the web viewer port {port} is not free"):
                rv.RerunLogger(f"serve:{port},{port ^ 1}")

    def test_unknown_frame_type(self, tmp_path):
        with rv.RerunLogger(f"save:{tmp_path / 'u.rrd'}") as logger:
            with pytest.raises(InputError, match="int"):
                logger.log_frame(3)

    def test_mosaic_without_matches_clears_points(self, tmp_path):
        path = tmp_path / "clear.rrd"
        first, second = fake_views(np.random.default_rng(2), count=2)
        second = rv.dataclasses.replace(second, matches=None)
        with rv.RerunLogger(f"save:{path}") as logger:
            logger(first)
            logger(second)
        rrd = read_rrd(path)
        assert rrd.frames[rv.CUBEMAP_INLIERS] == [0, 1]
        assert len(rrd.last(rv.CUBEMAP_INLIERS, "Points2D:positions")) == 0

    def test_ground_truth_from_sequence_poses(self, tmp_path):
        path = tmp_path / "gt.rrd"
        views = [rv.dataclasses.replace(v, T_world_cam_gt=None) for v in fake_views(np.random.default_rng(3), 3)]
        T_gt_world_est = make_pose(exp_so3(np.array([0.0, 1.0, 0.0])), np.array([1.0, 2.0, 3.0]))
        gt = np.stack([T_gt_world_est @ v.T_world_cam for v in views[:2]])  # frame 2 has no ground truth
        with rv.RerunLogger(f"save:{path}", ground_truth=gt) as logger:
            for view in views:
                logger(view)
        rrd = read_rrd(path)
        strip = np.array(rrd.last(rv.TRAJECTORY_GT, "LineStrips3D:strips")[0])
        np.testing.assert_allclose(strip, [v.T_world_cam[:3, 3] for v in views[:2]], atol=1e-5)
        assert views[0].T_world_cam_gt is None  # the caller's views are not modified


class TestFrameResultAdapter:
    """frame_view on the tracker's real FrameResult."""

    def make_result(self, rng):
        from omnivo.stereo import StereoResult
        from omnivo.vo import odometry
        from omnivo.vo.matching import Matches

        m = 10
        matches = Matches(index=np.arange(m), face=rng.integers(0, 6, m), xy_ref=rng.uniform(0, FACE, (m, 2)),
                          xy_tgt=rng.uniform(0, FACE, (m, 2)), rays_ref=np.zeros((m, 3)), rays_tgt=np.zeros((m, 3)),
                          keypoints=m, dropped_border=0, fb_rejected=0)
        depth = rng.uniform(1, 3, (H, W)).astype(np.float32)
        stereo = StereoResult(disparity=1 / depth, depth=depth, uncertainty=np.full((H, W), 0.5, np.float32),
                              valid=np.ones((H, W), bool))
        T_world_kf = make_pose(np.eye(3), np.array([1.0, 0.0, 0.0]))
        return odometry.FrameResult(
            index=3, name="000003", timestamp=0.3, status=odometry.FrameStatus.LOST, is_keyframe=False, keyframe_index=1,
            T_world_cam=np.eye(4), T_world_cam_gt=T_world_kf, top=np.zeros((H, W, 3), np.uint8), bottom=np.zeros((H, W, 3), np.uint8),
            stereo=stereo, faces=np.zeros((6, FACE, FACE), np.uint8), keyframe_faces=np.zeros((6, FACE, FACE), np.uint8),
            matches=matches, match_inliers=np.arange(m) < 6, keyframe_T_world_cam=T_world_kf,
            keyframe_points=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 4.0]]),
            counts={"matches": m, "inliers": 6}, reason="alignment failed: too few inliers")

    def test_mapping(self):
        result = self.make_result(np.random.default_rng(4))
        view = rv.frame_view(result)
        assert (view.index, view.timestamp, view.status, view.keyframe_index) == (3, 0.3, rv.LOST_STATUS, 1)
        assert (view.num_matches, view.num_inliers, view.note) == (10, 6, result.reason)
        assert view.depth is result.stereo.depth and view.faces is result.faces
        assert view.T_world_cam_gt is result.T_world_cam_gt
        np.testing.assert_array_equal(view.matches.xy_cur, result.matches.xy_tgt)
        np.testing.assert_array_equal(view.matches.inlier, result.match_inliers)
        np.testing.assert_allclose(view.keyframe_points, [[1.0, 0.0, 1.0], [1.0, 0.0, 4.0]])  # world frame
        near, far = np.asarray(view.keyframe_colors, dtype=int).sum(axis=1)
        assert near > far  # coloured by distance to the keyframe camera: the nearer point is lighter

    def test_corrected_trajectory_taken_when_a_loop_landed(self):
        from omnivo.vo.loops import LoopResult

        result = self.make_result(np.random.default_rng(7))
        assert rv.frame_view(result).corrected is None
        poses = np.stack([make_pose(np.eye(3), np.array([0.0, 1.0, z])) for z in (0.0, 0.5)])
        result.loops = [LoopResult(query=3, match=1, similarity=0.95, yaw_deg=10.0, accepted=True)]
        result.corrected_trajectory = lambda: (np.array([1, 3]), poses)
        indices, positions = rv.frame_view(result).corrected
        np.testing.assert_array_equal(indices, [1, 3])
        np.testing.assert_allclose(positions, poses[:, :3, 3])

    def test_logged_as_warning(self, tmp_path):
        path = tmp_path / "real.rrd"
        with rv.RerunLogger(f"save:{path}") as logger:
            logger(self.make_result(np.random.default_rng(5)))
        rrd = read_rrd(path)
        assert rrd.columns[rv.FRAME_LOG]["TextLog:level"] == [["WARN"]]
        assert len(rrd.last(rv.CUBEMAP_OUTLIERS, "Points2D:positions")) == 4

