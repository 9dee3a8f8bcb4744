"""Map accuracy and completeness against a ground-truth scene mesh.

- accuracy: distance from every map point (a point cloud's points, a mesh's vertices) to the
  nearest true surface (Open3D ``RaycastingScene.compute_distance``, unsigned); mean, median, p90.
- completeness: the fraction of the true surface (points sampled uniformly on the scene mesh)
  that has a map point within ``threshold_m`` (5 cm by default).
- completeness_visible (with ``viewpoints``): the same over the part of the true surface that a
  camera could see: samples within ``max_view_distance`` of a viewpoint with a free line of sight
  (a generated scene may hold a large ground plane or rooms the camera never entered).

The map must be expressed in the scene's frame: pass ``T_scene_map`` (4×4) to move it there, for
example :func:`alignment_from_poses` of the estimated and true trajectories.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from omnivo.errors import InputError
from omnivo.eval.trajectory import associate
from omnivo.geometry.poses import make_pose, transform_points
from omnivo.io.trajectory import load_trajectory

COMPLETENESS_THRESHOLD_M = 0.05
SURFACE_SAMPLES = 200_000
"""Points sampled on the true surface for completeness."""
SAMPLE_SEED = 0
MAX_SURFACE_SAMPLES = 1_000_000
"""Upper bound of the resampling for ``completeness_visible`` when little of the scene is visible."""
MAX_VIEWPOINTS = 30
"""Viewpoints used for the visibility test (evenly subsampled from the trajectory)."""
LINE_OF_SIGHT_TOLERANCE_M = 0.02
"""A sample is visible when the first surface hit on the ray to it is at most this much closer."""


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
    """Samples of ``completeness`` (the visible part may be resampled more densely)."""
    completeness_visible: float | None = None
    """Fraction of the visible true surface within ``threshold_m`` of the map (None without viewpoints)."""
    visible_samples: int | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def read_map_points(path: str | Path) -> np.ndarray:
    """Points (N, 3) of a PLY map: a mesh's vertices or a point cloud's points (InputError if none)."""
    import open3d as o3d

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such map file")
    pts = np.asarray(o3d.io.read_point_cloud(str(p)).points)  # a mesh's vertices too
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


def visible_from(scene, samples: np.ndarray, viewpoints: np.ndarray, max_distance: float) -> np.ndarray:
    """(S,) bool: samples (S, 3) seen from any viewpoint (K, 3) within ``max_distance`` without occlusion.

    scene: an open3d ``RaycastingScene`` of the true surface.
    """
    import open3d as o3d

    step = max(1, int(np.ceil(len(viewpoints) / MAX_VIEWPOINTS)))
    views = np.asarray(viewpoints, dtype=np.float64)[::step]
    visible = np.zeros(len(samples), bool)
    for c in views:
        dist = np.linalg.norm(samples - c, axis=1)
        idx = np.nonzero(~visible & (dist <= max_distance) & (dist > 0))[0]
        if len(idx) == 0:
            continue
        d, dist = samples[idx] - c, dist[idx]
        rays = np.concatenate([np.broadcast_to(c, d.shape), d / dist[:, None]], axis=1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        visible[idx[hit >= dist - LINE_OF_SIGHT_TOLERANCE_M]] = True
    return visible


def evaluate_map(map_points: np.ndarray, scene_mesh, threshold_m: float = COMPLETENESS_THRESHOLD_M,
                 samples: int = SURFACE_SAMPLES, T_scene_map: np.ndarray | None = None,
                 viewpoints: np.ndarray | None = None, max_view_distance: float = np.inf) -> MapMetrics:
    """Accuracy and completeness of map points (N, 3) against a scene mesh (open3d TriangleMesh).

    viewpoints: (K, 3) camera positions in the scene's frame for ``completeness_visible``.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    pts = np.asarray(map_points, dtype=np.float64)
    if T_scene_map is not None:
        pts = transform_points(np.asarray(T_scene_map), pts)
    if len(pts) == 0:
        raise InputError("the map has no points")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(scene_mesh))
    # Sorted: the TSDF map lists the same points in another order from run to run, and a float32 mean
    # depends on the order it sums in; sorted, the mean is the same for the same points.
    dist = np.sort(scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy())
    o3d.utility.random.seed(SAMPLE_SEED)
    surface = np.asarray(scene_mesh.sample_points_uniformly(number_of_points=samples).points)
    near, _ = cKDTree(pts).query(surface, k=1, distance_upper_bound=threshold_m)
    covered = np.isfinite(near)
    vis_frac, vis_n = None, None
    if viewpoints is not None:
        views = np.asarray(viewpoints, dtype=np.float64).reshape(-1, 3)
        vis = visible_from(scene, surface, views, max_view_distance)
        if 0 < vis.sum() < samples:  # denser samples where the camera looks, same density everywhere
            extra = min(MAX_SURFACE_SAMPLES, int(samples * samples / vis.sum()))
            surface = np.asarray(scene_mesh.sample_points_uniformly(number_of_points=extra).points)
            vis = visible_from(scene, surface, views, max_view_distance)
            covered = np.isfinite(cKDTree(pts).query(surface, k=1, distance_upper_bound=threshold_m)[0])
        vis_n = int(vis.sum())
        vis_frac = float(covered[vis].mean()) if vis_n else 0.0
    return MapMetrics(
        accuracy_mean_m=float(dist.mean()), accuracy_median_m=float(np.median(dist)),
        accuracy_p90_m=float(np.percentile(dist, 90)), completeness=float(np.mean(covered)),
        threshold_m=float(threshold_m), map_points=int(len(pts)), surface_samples=int(len(surface)),
        completeness_visible=vis_frac, visible_samples=vis_n)


def alignment_from_poses(T_gt_cam: np.ndarray, T_est_cam: np.ndarray) -> np.ndarray:
    """T_gt_est (4, 4) from matched poses (N, 4, 4) of both worlds, orientation included.

    Rotation: the chordal mean of ``R_gt_i · R_est_iᵀ`` (SVD projection of their sum); translation:
    the mean of ``p_gt_i − R · p_est_i``.  Unlike a position-only (Umeyama) fit this is well
    defined for short or straight trajectories, where positions leave a rotation about the path
    unconstrained.
    """
    A = np.asarray(T_gt_cam, dtype=np.float64)
    B = np.asarray(T_est_cam, dtype=np.float64)
    M = np.einsum("nij,nkj->ik", A[:, :3, :3], B[:, :3, :3])
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    t = np.mean(A[:, :3, 3] - B[:, :3, 3] @ R.T, axis=0)
    return make_pose(R, t)


def alignment_from_trajectories(est_path: str | Path, gt_path: str | Path) -> np.ndarray:
    """T_gt_est (4, 4) of two TUM trajectory files, poses associated by timestamp
    (:func:`alignment_from_poses`)."""
    ref, est, _, _ = associate(load_trajectory(gt_path), load_trajectory(est_path))
    return alignment_from_poses(np.stack(ref.poses_se3), np.stack(est.poses_se3))
