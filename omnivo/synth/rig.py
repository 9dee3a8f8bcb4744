"""Top-bottom rigs in a scene: pose sampling and the capsule collision check.

A rig is the bottom camera's pose ``T_world_cam`` and the baseline B; the top camera centre is
``T_world_cam · (0, −B, 0)`` (``shared/CONVENTIONS.md``) with the same orientation, so a rolled or
pitched rig still renders a rectified top-bottom pair in its own frame.  The collision proxy is a
capsule of radius r around the segment between the two centres: the scene's (unsigned) distance
is sampled along the segment every ``r / 2`` and, the distance being 1-Lipschitz, a sampled
minimum ≥ r + spacing / 2 proves the capsule free.  A camera inside a closed object (which the
unsigned distance cannot tell) is caught by probe rays that hit back faces.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..geometry.poses import euler_rig_rotation, make_pose

PROBE_RAYS = 48
"""Rays cast from each camera centre for the inside-an-object test."""
MAX_BACK_FACE_SHARE = 0.1
"""More probe rays than this share hitting back faces → the camera is inside a solid."""


@dataclass(frozen=True)
class Rig:
    """Bottom camera pose T_world_cam (4, 4) and baseline (m).

    R_bottom_top (3, 3), t_bottom_top (3,): a non-ideal rig's top camera in the bottom camera
    frame (CONVENTIONS.md "Real rigs"); None = the ideal rig (identity, (0, −baseline, 0)).
    """

    T_world_cam: np.ndarray
    baseline: float
    R_bottom_top: np.ndarray | None = None
    t_bottom_top: np.ndarray | None = None

    @property
    def bottom_center(self) -> np.ndarray:
        return self.T_world_cam[:3, 3].copy()

    @property
    def _t_bottom_top(self) -> np.ndarray:
        return np.array([0.0, -self.baseline, 0.0]) if self.t_bottom_top is None else np.asarray(self.t_bottom_top)

    @property
    def top_center(self) -> np.ndarray:
        return self.T_world_cam[:3, 3] + self.T_world_cam[:3, :3] @ self._t_bottom_top

    @property
    def T_world_top(self) -> np.ndarray:
        """(4, 4) pose of the top camera."""
        T = self.T_world_cam.copy()
        if self.R_bottom_top is not None:
            T[:3, :3] = self.T_world_cam[:3, :3] @ np.asarray(self.R_bottom_top)
        T[:3, 3] = self.top_center
        return T


@dataclass(frozen=True)
class RigConfig:
    """Random rig placement (training pairs, as in the paper)."""

    baseline: tuple[float, float] = (0.05, 0.5)
    """Baseline range (m), uniform."""
    max_roll_pitch_deg: float = 45.0
    """Roll and pitch uniform in ±this; yaw uniform in ±180°."""
    capsule_radius: float = 0.2
    """Collision proxy radius (m) around the segment between the two camera centres."""
    max_tries: int = 300
    """Placement attempts before giving up on a scene."""


@lru_cache(maxsize=1)
def _probe_dirs() -> np.ndarray:
    """Fibonacci-sphere unit directions (PROBE_RAYS, 3) float32."""
    k = np.arange(PROBE_RAYS) + 0.5
    y = 1 - 2 * k / PROBE_RAYS
    r = np.sqrt(1 - y * y)
    phi = k * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1).astype(np.float32)


def segment_clearance(scene, a: np.ndarray, b: np.ndarray, radius: float) -> float:
    """Lower bound (m) of the distance from the segment a–b to the scene's surfaces.

    The distance is sampled every ≤ radius / 2 along the segment; minus half the spacing
    (1-Lipschitz bound).
    """
    import open3d as o3d

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    n = max(int(np.ceil(length / (radius / 2))), 1)
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    pts = (a * (1 - s) + b * s).astype(np.float32)
    dist = scene.raycaster().compute_distance(o3d.core.Tensor(pts)).numpy()
    return float(dist.min()) - 0.5 * length / n


def inside_solid(scene, center: np.ndarray) -> bool:
    """True when probe rays from ``center`` mostly see back faces (the point is inside an object)."""
    import open3d as o3d

    d = _probe_dirs()
    rays = np.concatenate([np.broadcast_to(np.asarray(center, dtype=np.float32), d.shape), d], axis=1)
    out = scene.raycaster().cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays)), nthreads=1)
    hit = np.isfinite(out["t_hit"].numpy())
    back = np.sum(out["primitive_normals"].numpy() * d, axis=1) > 0
    return bool(np.sum(hit & back) > MAX_BACK_FACE_SHARE * PROBE_RAYS)


def rig_is_free(scene, rig: Rig, radius: float) -> bool:
    """Capsule of ``radius`` around the rig is collision-free and neither camera is inside a solid."""
    a, b = rig.bottom_center, rig.top_center
    return (segment_clearance(scene, a, b, radius) >= radius and not inside_solid(scene, a)
            and not inside_solid(scene, b))


def random_rig(rng: np.random.Generator, center: np.ndarray, cfg: RigConfig) -> Rig:
    """A rig at ``center`` with baseline, roll, pitch and yaw drawn from ``cfg``."""
    m = cfg.max_roll_pitch_deg
    roll, pitch = rng.uniform(-m, m, 2)
    R = euler_rig_rotation(roll, pitch, rng.uniform(-180.0, 180.0))
    return Rig(make_pose(R, center), float(rng.uniform(*cfg.baseline)))


def sample_rig(scene, rng: np.random.Generator, cfg: RigConfig = RigConfig()) -> Rig | None:
    """A collision-free random rig in the scene's free space, or None after ``cfg.max_tries``."""
    for _ in range(cfg.max_tries):
        rig = random_rig(rng, scene.sample_free_point(rng), cfg)
        if rig_is_free(scene, rig, cfg.capsule_radius):
            return rig
    return None
