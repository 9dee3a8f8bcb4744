import sys
from pathlib import Path

import numpy as np

from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import depth_to_disparity_px
from omnivo.mapping.tsdf import MapConfig, TsdfMap, filtered_depth, map_face_size
from omnivo.stereo import StereoResult

sys.path.insert(0, str(Path(__file__).parents[1] / "vo"))
from vo_scene import BoxRoom, render_frames, smooth_trajectory  # noqa: E402

H, W, B = 128, 256, 0.2


def gt_stereo(depth, sigma=0.05):
    valid = depth > 0
    return StereoResult(depth_to_disparity_px(depth, B), depth, np.where(valid, sigma, np.inf).astype(np.float32),
                        valid)


def box_distance(room, pts):
    return np.min(np.abs(np.concatenate([room.half - pts, pts + room.half], axis=1)), axis=1)


class TestFilteredDepth:
    def test_drops_far_and_uncertain_depth(self):
        depth = np.full((H, W), 2.0, np.float32)
        depth[:, :10] = 20.0
        s = gt_stereo(depth)
        s.uncertainty[:, 20:30] = 50.0
        out = filtered_depth(s.depth, s.disparity, s.uncertainty, B, max_depth_m=8.0, max_depth_sigma_m=0.1)
        assert not out[:, :10].any() and not out[:, 20:30].any()
        mid = slice(H // 4, 3 * H // 4)
        assert np.all(out[mid, 40:] == 2.0)


class TestTsdfMap:
    def test_fused_gt_depth_lies_on_the_true_walls(self):
        room = BoxRoom(half_size=(4.0, 1.5, 5.0))
        poses = smooth_trajectory(20, speed=0.1)[::5]
        frames = render_frames(room, poses, H, W)
        m = TsdfMap(MapConfig(voxel_size=0.04, max_depth_sigma_m=0.1), Rig(H, W, B))  # near, well-measured walls
        for f in frames:
            m.add(f.index, f.bottom, gt_stereo(f.depth_gt))
        assert len(m) == len(frames)
        mesh, cloud = m.build({f.index: f.pose_gt for f in frames})
        pts = np.asarray(cloud.points)
        assert len(pts) > 10_000 and len(mesh.triangles) > 10_000
        d = box_distance(room, pts)
        assert np.mean(d) < 0.005 and np.percentile(d, 95) < 0.015
        colours = np.asarray(cloud.colors)
        assert colours.shape == pts.shape and 0.0 <= colours.min() and colours.max() <= 1.0

    def test_wrong_poses_give_a_wrong_map(self):
        room = BoxRoom(half_size=(4.0, 1.5, 5.0))
        f = render_frames(room, smooth_trajectory(1), H, W)[0]
        m = TsdfMap(MapConfig(), Rig(H, W, B))
        m.add(0, f.bottom, gt_stereo(f.depth_gt))
        shifted = f.pose_gt.copy()
        shifted[:3, 3] += [0.2, 0.2, 0.2]  # off every wall
        _, cloud = m.build({0: shifted})
        assert np.median(box_distance(room, np.asarray(cloud.points))) > 0.1

    def test_face_size(self):
        assert map_face_size(512) == round(2 * 512 / np.pi) and map_face_size(512, 100) == 100

    def test_nothing_to_fuse(self):
        mesh, cloud = TsdfMap(MapConfig(), Rig(H, W, B)).build({})
        assert len(mesh.vertices) == 0 and len(cloud.points) == 0

    def test_keyframes_without_usable_depth_give_an_empty_map(self):
        """An outdoor run whose keyframes all see beyond ``max_depth_m`` (or a keyframe without a pose)
        has nothing to fuse: an empty map, not open3d's error on an empty block grid."""
        m = TsdfMap(MapConfig(max_depth_m=8.0), Rig(H, W, B))
        rgb = np.full((H, W, 3), 128, np.uint8)
        m.add(0, rgb, gt_stereo(np.full((H, W), 30.0, np.float32)))  # all beyond max_depth_m
        m.add(1, rgb, gt_stereo(np.full((H, W), 2.0, np.float32)))
        mesh, cloud = m.build({0: np.eye(4)})  # keyframe 1 has no pose
        assert len(mesh.vertices) == 0 and len(cloud.points) == 0


class TestWriteMap:
    def test_an_empty_map_is_written_as_empty_ply_files(self, tmp_path):
        import open3d as o3d

        from omnivo.mapping.tsdf import write_map

        stats = write_map(o3d.geometry.TriangleMesh(), o3d.geometry.PointCloud(), tmp_path / "m.ply", tmp_path / "p.ply")
        assert stats.vertices == stats.triangles == stats.points == 0
        assert len(o3d.io.read_triangle_mesh(str(tmp_path / "m.ply")).vertices) == 0
        assert len(o3d.io.read_point_cloud(str(tmp_path / "p.ply")).points) == 0
        assert (tmp_path / "m.ply").read_text().startswith("ply\n")
