"""Smooth collision-free camera trajectories through a scene's free space.

A look-ahead wanderer moves the rig at a fixed height: every frame it tries a fan of yaw rates
(|ω| ≤ ``max_yaw_rate_deg``), rolls each arc ``lookahead_s`` ahead, and keeps the one that stays
clear of the scene (Open3D distance query) while following a slowly drifting preferred turn rate.
Yaw acceleration and speed changes are bounded, so the path is smooth; speed drops towards
``slowdown × speed`` near obstacles.  Small roll/pitch wobble and a height bob are added.
Every frame is then checked: the capsule around the two cameras must be free
(``rig.rig_is_free``), else the plan fails (``None``) and the caller tries another scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.poses import euler_rig_rotation, make_pose
from .rig import Rig, rig_is_free

LOOKAHEAD_STEP_S = 0.1
"""Time step (s) of the look-ahead arcs."""
START_CANDIDATES = 40
"""Random start points tried; the one with the most clearance wins."""
SLOWDOWN_MARGIN = 0.6
"""Free margin (m) beyond the capsule below which the speed drops towards ``slowdown × speed``."""
HEADING_PROBES = 16
"""Horizontal directions probed for the most open start heading."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """Trajectory settings (speeds in m/s at ``fps`` frames per second)."""

    fps: float = 10.0
    speed: float = 0.8
    """Cruise speed (m/s); the path slows down near obstacles."""
    min_speed: float = 0.2
    max_speed: float = 1.5
    slowdown: float = 0.5
    """Slowest speed near obstacles as a fraction of ``speed``."""
    speed_variation: float = 0.15
    """Relative slow drift of the cruise speed."""
    max_yaw_rate_deg: float = 30.0
    max_yaw_accel_deg: float = 45.0
    """Largest change of yaw rate per second (deg/s²)."""
    max_accel: float = 0.5
    """Largest speed change per second (m/s²)."""
    wobble_deg: float = 2.0
    """Roll/pitch wobble amplitude (deg)."""
    height_bob: float = 0.02
    """Vertical bob amplitude (m)."""
    clearance: float = 0.3
    """Capsule radius (m) that must stay free around the two cameras at every frame."""
    lookahead_s: float = 1.5
    candidates: int = 11
    """Yaw rates tried per frame."""


@dataclass(frozen=True)
class Trajectory:
    """Poses T_world_cam (N, 4, 4) of the bottom camera, timestamps (N,) s, speeds (N−1,) m/s."""

    poses: np.ndarray
    timestamps: np.ndarray
    speeds: np.ndarray


def _distances(scene, pts: np.ndarray) -> np.ndarray:
    import open3d as o3d

    return scene.raycaster().compute_distance(o3d.core.Tensor(np.ascontiguousarray(pts, dtype=np.float32))).numpy()


def _forward(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)


def _start(scene, rng: np.random.Generator, need: float) -> tuple[np.ndarray, float] | None:
    pts = np.stack([scene.sample_free_point(rng) for _ in range(START_CANDIDATES)])
    d = _distances(scene, pts)
    best = int(np.argmax(d))
    if d[best] < need:
        return None
    p = pts[best]
    yaws = np.linspace(-np.pi, np.pi, HEADING_PROBES, endpoint=False)
    probe = p[None, None, :] + _forward(yaws)[:, None, :] * np.linspace(0.5, 3.0, 6)[None, :, None]
    free = _distances(scene, probe.reshape(-1, 3)).reshape(HEADING_PROBES, -1).min(axis=1)
    return p, float(yaws[int(np.argmax(free))])


def _arcs(p: np.ndarray, yaw: float, speed: float, rates: np.ndarray, horizon: float) -> np.ndarray:
    """Points (K, S, 3) along arcs of constant yaw rate from p, every LOOKAHEAD_STEP_S."""
    t = np.arange(1, int(round(horizon / LOOKAHEAD_STEP_S)) + 1) * LOOKAHEAD_STEP_S
    step = speed * LOOKAHEAD_STEP_S
    yaws = yaw + rates[:, None] * t[None, :]
    return p[None, None, :] + np.cumsum(_forward(yaws) * step, axis=1)


def _wobble(rng: np.random.Generator, times: np.ndarray, amplitude: float) -> np.ndarray:
    """Sum of two random sinusoids per call (periods 1.5–5 s), amplitude ≈ ``amplitude``."""
    out = np.zeros_like(times)
    for _ in range(2):
        out += 0.5 * amplitude * np.sin(2 * np.pi * times / rng.uniform(1.5, 5.0) + rng.uniform(0, 2 * np.pi))
    return out


def plan_trajectory(scene, rng: np.random.Generator, frames: int, baseline: float,
                    cfg: TrajectoryConfig = TrajectoryConfig()) -> Trajectory | None:
    """A smooth collision-free trajectory of ``frames`` poses, or None when the wanderer gets stuck."""
    r = cfg.clearance
    start = _start(scene, rng, r + baseline / 2 + 0.3)
    if start is None:
        return None
    p, yaw = start
    dt = 1.0 / cfg.fps
    w_max, dw_max = np.radians(cfg.max_yaw_rate_deg), np.radians(cfg.max_yaw_accel_deg) * dt
    rates = np.linspace(-w_max, w_max, cfg.candidates)
    lift = np.array([0.0, -baseline / 2, 0.0])
    cruise_drift = _wobble(rng, np.arange(frames) * dt, cfg.speed_variation)
    w, v, w_pref = 0.0, cfg.speed, 0.0
    positions, yaws, speeds = [p.copy()], [yaw], []
    for i in range(1, frames):
        w_pref = float(np.clip(w_pref + rng.normal(0, 0.3 * w_max * np.sqrt(dt)), -w_max, w_max))
        allowed = rates[np.abs(rates - w) <= dw_max + 1e-9]
        allowed = np.unique(np.clip(np.r_[allowed, w - dw_max, w, w + dw_max], -w_max, w_max))
        arcs = _arcs(p + lift, yaw, max(v, cfg.min_speed), allowed, cfg.lookahead_s)
        clear = _distances(scene, arcs.reshape(-1, 3)).reshape(arcs.shape[:2]) - baseline / 2
        margin = clear.min(axis=1) - r
        score = np.minimum(margin, 1.0) - 0.3 * np.abs(allowed - w_pref) / w_max
        k = int(np.argmax(np.where(margin > 0, score, -np.inf))) if np.any(margin > 0) else -1
        if k < 0:
            return None
        w = float(allowed[k])
        cruise = cfg.speed * (1.0 + cruise_drift[i])
        target = cruise * float(np.clip(margin[k] / SLOWDOWN_MARGIN, cfg.slowdown, 1.0))
        v = float(np.clip(np.clip(target, v - cfg.max_accel * dt, v + cfg.max_accel * dt),
                          cfg.min_speed, cfg.max_speed))
        yaw += w * dt
        p = p + _forward(np.array(yaw)) * v * dt
        positions.append(p.copy())
        yaws.append(yaw)
        speeds.append(v)
    times = np.arange(frames) * dt
    roll, pitch = _wobble(rng, times, cfg.wobble_deg), _wobble(rng, times, cfg.wobble_deg)
    bob = _wobble(rng, times, cfg.height_bob)
    poses = np.stack([make_pose(euler_rig_rotation(roll[i], pitch[i], np.degrees(yaws[i])),
                                positions[i] + np.array([0.0, bob[i], 0.0])) for i in range(frames)])
    if not all(rig_is_free(scene, Rig(T, baseline), r) for T in poses):
        return None
    return Trajectory(poses=poses, timestamps=times, speeds=np.asarray(speeds))
