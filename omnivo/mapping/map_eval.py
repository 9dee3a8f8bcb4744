"""Map accuracy and completeness against a ground-truth scene mesh.

- accuracy: distance from every map point (a point cloud's points, a mesh's vertices) to the
  nearest true surface (Open3D ``RaycastingScene.compute_distance``, unsigned); mean, median, p90.
- completeness: the fraction of the true surface (points sampled uniformly on the scene mesh)
  that has a map point within ``threshold_m`` (5 cm by default).

The map must be expressed in the scene's frame: pass ``T_scene_map`` (4×4) to move it there, for
example the trajectory alignment of :func:`alignment_from_trajectories`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from omnivo.errors import InputError
from omnivo.geometry.poses import transform_points

COMPLETENESS_THRESHOLD_M = 0.05
SURFACE_SAMPLES = 200_000
"""Points sampled on the true surface for completeness."""
SAMPLE_SEED = 0


@dataclass
class MapMetrics:
    accuracy_mean_m: float
    accuracy_median_m: float
    accuracy_p90_m: float
    completeness: float
    """Fraction of the true surface within ``threshold_m`` of the map."""
    threshold_m: float
    map_points: int
    surface_samples: int

    def to_dict(self) -> dict:
        return asdict(self)


def read_map_points(path: str | Path) -> np.ndarray:
    """Points (N, 3) of a PLY map: a mesh's vertices or a point cloud's points (InputError if none)."""
    import open3d as o3d

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such map file")
    mesh = o3d.io.read_triangle_mesh(str(p))
    pts = np.asarray(mesh.vertices)
    if len(pts) == 0:
        pts = np.asarray(o3d.io.read_point_cloud(str(p)).points)
    if len(pts) == 0:
        raise InputError(f"{p}: no points or vertices in this PLY file")
    return pts


def read_scene(path: str | Path):
    """The ground-truth scene mesh (open3d legacy TriangleMesh with triangles; InputError otherwise)."""
    import open3d as o3d

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such scene mesh")
    mesh = o3d.io.read_triangle_mesh(str(p))
    if len(mesh.triangles) == 0:
        raise InputError(f"{p}: the scene must be a triangle mesh (it has no triangles)")
    return mesh


def evaluate_map(map_points: np.ndarray, scene_mesh, threshold_m: float = COMPLETENESS_THRESHOLD_M,
                 samples: int = SURFACE_SAMPLES, T_scene_map: np.ndarray | None = None) -> MapMetrics:
    """Accuracy and completeness of map points (N, 3) against a scene mesh (open3d TriangleMesh)."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    pts = np.asarray(map_points, dtype=np.float64)
    if T_scene_map is not None:
        pts = transform_points(np.asarray(T_scene_map), pts)
    if len(pts) == 0:
        raise InputError("the map has no points")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(scene_mesh))
    dist = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    o3d.utility.random.seed(SAMPLE_SEED)
    surface = np.asarray(scene_mesh.sample_points_uniformly(number_of_points=samples).points)
    near, _ = cKDTree(pts).query(surface, k=1, distance_upper_bound=threshold_m)
    return MapMetrics(
        accuracy_mean_m=float(dist.mean()), accuracy_median_m=float(np.median(dist)),
        accuracy_p90_m=float(np.percentile(dist, 90)), completeness=float(np.mean(np.isfinite(near))),
        threshold_m=float(threshold_m), map_points=int(len(pts)), surface_samples=int(len(surface)))


def alignment_from_trajectories(est_path: str | Path, gt_path: str | Path) -> np.ndarray:
    """T_gt_est (4, 4): the SE(3) (Umeyama) alignment of an estimated trajectory to the ground truth,
    associated by timestamp, the same one as the ATE's."""
    from omnivo.eval.trajectory import evaluate
    from omnivo.io.trajectory_files import load_trajectory

    metrics = evaluate(load_trajectory(gt_path), load_trajectory(est_path), align="se3")
    return np.asarray(metrics.T_ref_est, dtype=np.float64)
