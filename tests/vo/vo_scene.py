"""A tiny ray-cast world for the vo tests: a textured box room seen by a top-bottom ERP rig.

Exact radial depth and poses, fast enough to render a few 128×64 .. 256×128 frames per test.
"""

from __future__ import annotations

import numpy as np

from box_caster import cast_box
from omnivo.geometry.erp import ray_grid

WAVES = 24
"""Number of random plane waves in the procedural wall texture."""


class BoxRoom:
    """Axis-aligned room [-hx, hx] × [-hy, hy] × [-hz, hz] (world frame, y down) with texture."""

    def __init__(self, half_size=(3.0, 1.5, 4.0), seed=0):
        rng = np.random.default_rng(seed)
        self.half = np.asarray(half_size, dtype=np.float64)
        dirs = rng.normal(size=(WAVES, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        self.k = dirs * rng.uniform(4.0, 40.0, (WAVES, 1))
        self.phase = rng.uniform(0, 2 * np.pi, WAVES)
        self.amp = rng.uniform(0.5, 1.0, WAVES)

    def intersect(self, origin, rays_world):
        """origin (3,) inside the room, rays (…, 3) unit → distances (…)."""
        return cast_box(origin, rays_world, -self.half, self.half)[0]

    def texture(self, points):
        s = np.sin(points @ self.k.T + self.phase) @ self.amp
        s = s / self.amp.sum()
        return np.clip(128 + 200 * s, 0, 255)

    def render(self, T_world_cam, height, width, baseline=None):
        """Bottom (and top, if baseline) RGB (H, W, 3) uint8 and the bottom radial depth (H, W)."""
        rays_cam = ray_grid(height, width)
        R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
        rays_w = rays_cam @ R.T
        out = []
        centres = [t] if baseline is None else [t, t + R @ np.array([0.0, -baseline, 0.0])]
        depth = None
        for c in centres:
            d = self.intersect(c, rays_w)
            if depth is None:
                depth = d
            g = self.texture(c + rays_w * d[..., None]).astype(np.uint8)
            out.append(np.repeat(g[..., None], 3, axis=-1))
        return out[0], (out[1] if baseline is not None else None), depth.astype(np.float32)


def smooth_trajectory(n, speed=0.03, yaw_rate=0.02, seed=0):
    """n poses T_world_cam inside the room: forward motion with a slow yaw and small wobble."""
    from omnivo.geometry.poses import euler_rig_rotation, make_pose

    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    poses, pos, yaw = [], np.array([0.0, 0.3, -1.0]), 0.0
    for k in range(n):
        R = euler_rig_rotation(2.0 * np.sin(0.1 * k + phase[0]), 1.5 * np.sin(0.07 * k + phase[1]), np.degrees(yaw))
        poses.append(make_pose(R, pos.copy()))
        yaw += yaw_rate
        pos = pos + speed * np.array([np.sin(yaw), 0.1 * np.sin(0.2 * k + phase[2]), np.cos(yaw)])
    return np.stack(poses)


def render_frames(room, poses, height, width, baseline=0.2, black=()):
    """In-memory omnivo Frames (top, bottom, GT depth, GT pose); indices in ``black`` are black images."""
    from omnivo.io.sequence import Frame

    frames = []
    for i, T in enumerate(poses):
        bottom, top, depth = room.render(T, height, width, baseline)
        if i in black:
            bottom, top = np.zeros_like(bottom), np.zeros_like(top)
        frames.append(Frame(index=i, name=f"{i:06d}", timestamp=i / 30.0, top=top, bottom=bottom,
                            pose_gt=T, depth_gt=depth))
    return frames


def write_sequence(root, room, poses, height, width, baseline=0.2, fps=30.0, scene_mesh=True):
    """A sequence folder of the room (images, GT poses and depth, and its box as scene.ply)."""
    from omnivo.io.calib import Calib
    from omnivo.io.sequence import SequenceWriter

    with SequenceWriter(root, Calib(baseline=baseline, fps=fps)) as w:
        for f in render_frames(room, poses, height, width, baseline):
            w.add(f.top, f.bottom, timestamp=f.timestamp, pose=f.pose_gt, depth=f.depth_gt)
    if scene_mesh:
        import open3d as o3d

        box = o3d.geometry.TriangleMesh.create_box(*(2 * room.half))
        box.translate(-room.half)
        o3d.io.write_triangle_mesh(str(root / "scene.ply"), box)
    return root
