"""Dense map: Open3D TSDF fusion of keyframe depth, integrated as cubemap faces' pinhole images.

Each keyframe's radial depth is filtered by its uncertainty (σ_r = |∂r/∂d| · σ_d above
``max_depth_sigma_m`` or depth beyond ``max_depth_m`` is dropped), so are depth edges and surfaces seen at grazing angles (the
projective TSDF is least accurate there), and the rest is resampled bilinearly onto six 90° faces, whose z-depth images and
colour are fused into a sparse TSDF voxel grid (``open3d.t.geometry.VoxelBlockGrid``; the legacy
``ScalableTSDFVolume`` of open3d 0.20 extracts nothing here, and the tensor grid's
``extract_point_cloud`` neither, so the point cloud is the mesh's vertices).  Keyframes are stored as they come (their
filtered ERP depth and colour, in a :class:`~omnivo.mapping.keyframe_store.KeyframeStore`: in memory, or spilled to a
folder so that a long run's memory stays flat) and cut into faces and fused at :meth:`TsdfMap.build` with the final,
optimised poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnivo.geometry.erp import ray_grid
from omnivo.geometry.normals import normals_from_depth
from omnivo.geometry.cubemap import NUM_FACES, CubemapConfig, CubemapProjector
from omnivo.geometry.poses import invert, make_pose
from omnivo.geometry.spherical_stereo import ddepth_ddisparity_px
from omnivo.mapping.keyframe_store import KeyframeStore

BLOCK_RESOLUTION = 8
"""Voxels per side of an Open3D voxel block."""
INITIAL_BLOCKS = 2000
"""Voxel blocks allocated up front (the hash map grows as needed)."""
MAP_FACE_FOV_DEG = 90.0
"""Faces of the map tile the sphere exactly (no pixel is fused twice)."""
OPEN3D_PIXEL_OFFSET = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])
"""Open3D's TSDF integration reads the depth pixel ``floor(u)``: shifting the principal point by half
a pixel makes that the nearest pixel of OpenCV's convention (integer = pixel centre).  Without it a
tilted plane comes out biased by about half a pixel of depth (measured: 1.4 cm at 2 m, slope 0.5)."""
FACE_OVERSAMPLING = 2.0
"""Default map faces are sampled twice as finely as the ERP: Open3D reads the nearest depth pixel,
and finer (bilinearly resampled) faces make that error on slanted surfaces smaller."""
EMPTY_PLY = ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
             "{faces}end_header\n")
"""An empty map's PLY files (open3d writes none for an empty geometry); {faces}: the face element, or ''."""
FULL_SUPPORT = 0.999
"""A face pixel is fused only when all ERP pixels it interpolates are valid."""


def map_face_size(erp_width: int, face_size: int = 0) -> int:
    """Face side: ``face_size`` or, for 0, ``FACE_OVERSAMPLING`` × the ERP's resolution (W / π)."""
    return int(face_size) if face_size else int(round(FACE_OVERSAMPLING * erp_width / np.pi))


def filtered_depth(depth, disparity, uncertainty, baseline: float, max_depth_m: float,
                   max_depth_sigma_m: float, fov_deg=None) -> np.ndarray:
    """Radial depth (H, W) with 0 where σ_r > ``max_depth_sigma_m``, depth > ``max_depth_m`` or invalid."""
    d = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        sigma = np.abs(ddepth_ddisparity_px(disparity, baseline, fov_deg)) * np.asarray(uncertainty, np.float64)
    keep = (d > 0) & (d <= max_depth_m) & np.isfinite(sigma) & (sigma <= max_depth_sigma_m)
    return np.where(keep, d, 0.0).astype(np.float32)


@dataclass
class MapConfig:
    """Open3D TSDF fusion of keyframe depth."""

    enabled: bool = True
    """Build the map (``omnivo run --no-map`` switches it off)."""
    voxel_size: float = 0.04
    """TSDF voxel side (m)."""
    truncation_voxels: float = 4.0
    """SDF truncation distance in voxels."""
    max_depth_m: float = 8.0
    """Depth beyond this is not fused."""
    max_depth_sigma_m: float = 0.3
    """Depth with a larger σ_r is not fused (uncertainty filtering of the map; lower = a more accurate,
    less complete map)."""
    face_size: int = 0
    """Side of the pinhole faces that are fused; 0 = ``2 · ERP width / π`` (twice the ERP's resolution)."""
    max_incidence_deg: float = 75.0
    """Surfaces seen more obliquely than this (angle between ray and normal) are not fused."""
    min_weight: float = 0.5
    """Only voxels with more TSDF weight than this are extracted (1 per fused observation)."""


@dataclass
class MapStats:
    vertices: int
    triangles: int
    points: int


class TsdfMap:
    """Collects keyframes (``add``) and fuses them into a TSDF (``build``).

    cfg: :class:`MapConfig`; rig: the :class:`~omnivo.geometry.rig.Rig` (image size, field of view,
    baseline) of the keyframes' depth; store: where the keyframes are kept until the build (None =
    in memory).
    """

    def __init__(self, cfg: MapConfig, rig, store: KeyframeStore | None = None):
        self.cfg = cfg
        erp_height, erp_width = rig.height, rig.width
        self.baseline, self.fov_deg = float(rig.baseline), rig.fov_deg
        fov_deg = self.fov_deg
        cube = CubemapConfig(face_size=map_face_size(erp_width, cfg.face_size), fov_deg=MAP_FACE_FOV_DEG)
        self.projector = CubemapProjector(cube, erp_height, erp_width, fov_deg)
        # z-depth of a face pixel = radial depth × cos(angle to the face axis)
        axes = self.projector.R_cam_face[:, :, 2]
        self._z_per_r = np.einsum("fhwi,fi->fhw", self.projector.face_rays, axes).astype(np.float32)
        self._erp_rays = ray_grid(erp_height, erp_width, fov_deg, np.float32)
        self._min_cos_incidence = math.cos(math.radians(cfg.max_incidence_deg))
        self._keyframes = store if store is not None else KeyframeStore()

    def __len__(self) -> int:
        return len(self._keyframes)

    def add(self, key: int, rgb: np.ndarray, stereo) -> None:
        """Store keyframe ``key``: bottom RGB (H, W, 3) and its StereoResult (depth filtered here)."""
        depth = filtered_depth(stereo.depth, stereo.disparity, stereo.uncertainty, self.baseline,
                               self.cfg.max_depth_m, self.cfg.max_depth_sigma_m, self.fov_deg)
        self._keyframes[key] = (depth, np.ascontiguousarray(rgb))

    def _faces(self, depth: np.ndarray, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Filtered radial depth and RGB (ERP) → z-depth (6, N, N) float32 and colour (6, N, N, 3) faces."""
        z = self._depth_faces(depth) * self._z_per_r
        return z.astype(np.float32), self.projector.erp_to_faces(rgb)

    def _depth_faces(self, depth: np.ndarray) -> np.ndarray:
        """Radial depth (H, W) → faces (6, N, N): bilinear on surfaces seen within
        ``max_incidence_deg`` of head-on; 0 at depth edges, holes and grazing surfaces."""
        normals, ok = normals_from_depth(depth, self.fov_deg)
        ok &= -np.sum(normals * self._erp_rays, axis=-1) >= self._min_cos_incidence
        valid = ok.astype(np.float32)
        r = self.projector.erp_to_faces(depth * valid)
        w = self.projector.erp_to_faces(valid)
        return np.where(w > FULL_SUPPORT, r / np.maximum(w, FULL_SUPPORT), 0.0).astype(np.float32)

    def build(self, poses: dict[int, np.ndarray]):
        """Fuse every stored keyframe at ``poses[key]`` (T_world_cam).

        Returns (mesh, point cloud) as Open3D legacy geometries with vertex colours; the point
        cloud is the mesh's vertices (the zero crossing of the TSDF).
        """
        import open3d as o3d
        import open3d.core as o3c

        device = o3c.Device("CPU:0")
        vbg = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)), voxel_size=self.cfg.voxel_size, block_resolution=BLOCK_RESOLUTION,
            block_count=INITIAL_BLOCKS, device=device)
        K = o3c.Tensor(self.projector.K + OPEN3D_PIXEL_OFFSET)
        trunc = float(self.cfg.truncation_voxels)
        depth_max = float(self.cfg.max_depth_m)
        face_poses = make_pose(self.projector.R_cam_face, np.zeros(3))
        integrated = 0
        for key in self._keyframes.keys():
            if key not in poses:
                continue
            z, colour = self._faces(*self._keyframes[key])
            T_world_cam = np.asarray(poses[key], dtype=np.float64)
            T_world_faces = T_world_cam @ face_poses
            for f in range(NUM_FACES):
                ok = z[f] > 0
                if not ok.any():
                    continue
                # blocks to allocate: around the face's 3D points (a depth image may touch none at
                # open3d's internal pixel stride when only a few pixels are valid)
                radial = z[f][ok] / self._z_per_r[f][ok]
                pts = self.projector.face_rays[f][ok] * radial[:, None] @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
                pcd = o3d.t.geometry.PointCloud(o3c.Tensor(pts.astype(np.float32)))
                blocks = vbg.compute_unique_block_coordinates(pcd, trunc)
                depth = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(z[f])))
                color = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(colour[f], dtype=np.float32) / 255.0))
                E = o3c.Tensor(invert(T_world_faces[f]))
                vbg.integrate(blocks, depth, color, K, K, E, 1.0, depth_max, trunc)
                integrated += 1
        if not integrated:  # no keyframe (at a pose) with a usable depth pixel: open3d cannot extract from nothing
            return o3d.geometry.TriangleMesh(), o3d.geometry.PointCloud()
        mesh = vbg.extract_triangle_mesh(weight_threshold=float(self.cfg.min_weight)).to_legacy()
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(mesh.vertex_colors), 0.0, 1.0))
        mesh.compute_vertex_normals()
        cloud = o3d.geometry.PointCloud(mesh.vertices)
        cloud.colors = mesh.vertex_colors
        cloud.normals = mesh.vertex_normals
        return mesh, cloud


def write_map(mesh, cloud, mesh_path, points_path) -> MapStats:
    """Write the mesh and the point cloud as PLY; returns their sizes."""
    import open3d as o3d

    if len(mesh.vertices):
        o3d.io.write_triangle_mesh(str(mesh_path), mesh)
        o3d.io.write_point_cloud(str(points_path), cloud)
    else:  # open3d writes no file for an empty geometry: an empty PLY each, so the outputs are complete
        Path(mesh_path).write_text(EMPTY_PLY.format(faces="element face 0\nproperty list uchar int vertex_indices\n"))
        Path(points_path).write_text(EMPTY_PLY.format(faces=""))
    return MapStats(vertices=len(mesh.vertices), triangles=len(mesh.triangles), points=len(cloud.points))
