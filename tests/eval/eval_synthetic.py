"""Synthetic trajectories with known errors for the eval tests (evo objects built from 4×4 poses)."""

from __future__ import annotations

import numpy as np
from evo.core.trajectory import PosePath3D, PoseTrajectory3D

from omnivo.geometry.poses import exp_so3, make_pose

FR1_GT = "../shared/data/trajectories/freiburg1_xyz-groundtruth.txt"
FR1_EST = "../shared/data/trajectories/freiburg1_xyz-rgbdslam.txt"
RATE_HZ = 10.0
T0 = 100.0


def wavy_poses(n: int, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) a smooth, non-planar camera path with turning orientation (metres)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 2.0 * np.pi, n)
    t = np.stack([np.sin(s) * 2.0, 0.3 * np.sin(3 * s), np.cos(s) * 1.5 + s], axis=-1)
    omega = np.stack([0.05 * np.cos(s), s * 0.5, 0.1 * np.sin(2 * s)], axis=-1) + rng.normal(0, 1e-3, (n, 3))
    return make_pose(exp_so3(omega), t)


def chain(T_world_first: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Compose relative steps (M, 4, 4) after a first pose → (M + 1, 4, 4)."""
    out = [T_world_first]
    for step in steps:
        out.append(out[-1] @ step)
    return np.stack(out)


def with_step_error(poses: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Estimate whose every relative step is the true step times E: RPE(delta=1) = E for each pair."""
    steps = np.linalg.inv(poses[:-1]) @ poses[1:]
    return chain(poses[0], steps @ E)


def stamps(n: int) -> np.ndarray:
    return T0 + np.arange(n) / RATE_HZ


def timed(poses: np.ndarray, times: np.ndarray | None = None, name: str | None = None) -> PoseTrajectory3D:
    times = stamps(len(poses)) if times is None else times
    return PoseTrajectory3D(poses_se3=list(poses), timestamps=np.asarray(times, dtype=np.float64), name=name)


def untimed(poses: np.ndarray, name: str | None = None) -> PosePath3D:
    return PosePath3D(poses_se3=list(poses), name=name)
