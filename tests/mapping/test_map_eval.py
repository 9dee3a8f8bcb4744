import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.geometry.poses import exp_so3, invert, make_pose
from omnivo.mapping.map_eval import alignment_from_poses, evaluate_map, read_map_points, visible_from


def box(size=(4.0, 2.0, 6.0)):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate(-np.asarray(size) / 2)
    return m


def surface_points(mesh, n, seed=1):
    import open3d as o3d

    o3d.utility.random.seed(seed)
    return np.asarray(mesh.sample_points_uniformly(number_of_points=n).points)


class TestEvaluateMap:
    def test_perfect_dense_map(self):
        mesh = box()
        m = evaluate_map(surface_points(mesh, 200_000), mesh, samples=20_000)
        assert m.accuracy_mean_m < 1e-5 and m.completeness > 0.99 and m.completeness_visible is None

    def test_offset_map(self):
        mesh = box()
        pts = surface_points(mesh, 50_000) * 1.0
        m = evaluate_map(pts, mesh, samples=20_000, T_scene_map=make_pose(np.eye(3), [0.0, 0.0, 0.1]))
        # the walls z = ±3 move by 0.1 along their normal; the other faces slide in their plane
        assert 0.005 < m.accuracy_mean_m < 0.1
        assert m.accuracy_p90_m == pytest.approx(0.1, abs=0.01)

    def test_point_order_does_not_change_the_figures(self):
        """A TSDF map lists the same points in another order from run to run: the same metrics, to the
        bit (distances from 1e-5 to 1 m off the wall z = 3, so a float32 sum depends on its order)."""
        mesh, n = box(), 20_000
        rng = np.random.default_rng(0)
        pts = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.5, 0.5, n), 3.0 + np.geomspace(1e-5, 1.0, n)])
        shuffled = pts[rng.permutation(n)]
        assert evaluate_map(shuffled, mesh, samples=2_000) == evaluate_map(pts, mesh, samples=2_000)

    def test_half_the_surface(self):
        mesh = box((2.0, 2.0, 2.0))
        pts = surface_points(mesh, 100_000)
        m = evaluate_map(pts[pts[:, 0] > 0], mesh, samples=20_000)
        # faces x = +1 and the halves x > 0 of four faces: 3 of 6 face areas
        assert m.completeness == pytest.approx(0.5 + 0.05 / 2 * 4 / 6, abs=0.02)

    def test_visible_part_only(self):
        import open3d as o3d

        mesh = box((2.0, 2.0, 2.0))
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        pts = surface_points(mesh, 20_000)
        vis = visible_from(scene, pts, np.array([[0.0, 0.0, 5.0]]), max_distance=100.0)
        front = pts[:, 2] > 1 - 1e-6                   # from outside at z = 5 only the face z = +1 is seen
        assert vis[front].all() and not vis[pts[:, 2] < 0.95].any()
        vis = visible_from(scene, pts, np.array([[0.0, 0.0, 0.0]]), max_distance=1.2)
        assert 0.2 < vis.mean() < 0.8                     # from the centre: only what is within 1.2 m

    def test_read_map_points_errors(self, tmp_path):
        with pytest.raises(InputError, match="no such map"):
            read_map_points(tmp_path / "missing.ply")


class TestAlignmentFromPoses:
    def test_recovers_a_rigid_transform(self):
        rng = np.random.default_rng(0)
        T = make_pose(exp_so3(np.array([0.3, -1.0, 0.2])), [1.0, 2.0, -3.0])
        est = np.stack([make_pose(exp_so3(rng.normal(size=3) * 0.2), rng.normal(size=3)) for _ in range(5)])
        np.testing.assert_allclose(alignment_from_poses(T @ est, est), T, atol=1e-9)

    def test_one_pose_is_enough(self):
        T = make_pose(exp_so3(np.array([0.0, 0.5, 0.0])), [0.5, 0.0, 0.0])
        est = make_pose(np.eye(3), [0.0, 0.0, 1.0])[None]
        np.testing.assert_allclose(alignment_from_poses(T @ est, est), T, atol=1e-9)
        assert np.allclose(invert(T) @ T, np.eye(4))
