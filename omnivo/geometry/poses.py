"""SE(3) / SO(3) helpers on 4×4 homogeneous matrices (numpy, batched).

Naming: ``T_a_b`` maps points from frame b to frame a (``p_a = T_a_b @ p_b``).  Poses in omnivo are
``T_world_cam`` of the bottom camera.  Quaternions are Hamilton ``(qx, qy, qz, qw)`` as in TUM files.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """R: (*, 3, 3), t: (*, 3) → T: (*, 4, 4)."""
    R, t = np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)
    T = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms T: (*, 4, 4) → (*, 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def compose(*Ts: np.ndarray) -> np.ndarray:
    """T_0 @ T_1 @ … (each (*, 4, 4), broadcast)."""
    out = np.asarray(Ts[0], dtype=np.float64)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def relative(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    """T_a_b = T_world_a⁻¹ · T_world_b, (*, 4, 4)."""
    return invert(T_world_a) @ np.asarray(T_world_b, dtype=np.float64)


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """points_b: (*, N, 3), T_a_b: (*, 4, 4) → points_a: (*, N, 3)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    return np.einsum("...ij,...nj->...ni", T[..., :3, :3], points_b) + T[..., None, :3, 3]


def pose_from_quat(t: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """Translation (*, 3) and Hamilton quaternion (*, 4) ``(x, y, z, w)`` → T (*, 4, 4)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    R = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))
    return make_pose(R, t)


def pose_to_quat(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T (*, 4, 4) → (t (*, 3), q_xyzw (*, 4)) with qw ≥ 0."""
    T = np.asarray(T, dtype=np.float64)
    q = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(T.shape[:-2] + (4,))
    q = np.where(q[..., 3:4] < 0, -q, q)
    return T[..., :3, 3].copy(), q


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) of rotation matrices (*, 3, 3) → (*)."""
    R = np.asarray(R, dtype=np.float64)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


ROTATION_TOLERANCE = 1e-6
"""Largest |RᵀR − I| entry and |det R − 1| of a matrix taken for a rotation (``is_rotation``)."""


def is_rotation(R: np.ndarray, tolerance: float = ROTATION_TOLERANCE) -> bool:
    """Whether R (3, 3) is a proper rotation: orthonormal within ``tolerance`` and det +1."""
    R = np.asarray(R, dtype=np.float64)
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tolerance and abs(np.linalg.det(R) - 1) <= tolerance)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices: vectors (*, 3) → (*, 3, 3) with ``skew(a) @ b = a × b``."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def exp_so3(omega: np.ndarray) -> np.ndarray:
    """Rotation vectors (*, 3) (rad) → rotation matrices (*, 3, 3)."""
    w = np.asarray(omega, dtype=np.float64)
    return Rotation.from_rotvec(w.reshape(-1, 3)).as_matrix().reshape(w.shape[:-1] + (3, 3))


SMALL_ANGLE_RAD = 1e-8
"""Below this rotation angle Rodrigues' formula is taken to first order (sin θ / θ = 1 up to rounding)."""


def _rodrigues(omega) -> np.ndarray:
    """One rotation vector (3,) → its rotation matrix (3, 3) by Rodrigues' formula (plain floats: a
    few microseconds, against 60 for scipy's ``Rotation``; the two agree to rounding)."""
    x, y, z = (float(c) for c in omega)
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < SMALL_ANGLE_RAD:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array([[1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
                     [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
                     [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)]])


def retract(T: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """T · Exp(δ) for a pose T (4, 4) and a tangent step δ = (ω, v) (6,) with the translation part
    taken to first order: R ← R Exp(ω), t ← t + R v (the Gauss-Newton update of the right
    perturbation, as GTSAM's Pose3 retract)."""
    R = T[:3, :3]
    out = np.zeros((4, 4))
    out[:3, :3] = R @ _rodrigues(delta[:3])
    out[:3, 3] = T[:3, 3] + R @ delta[3:6]
    out[3, 3] = 1.0
    return out


def adjoint(T: np.ndarray) -> np.ndarray:
    """Adjoint (*, 6, 6) of poses T (*, 4, 4) in GTSAM's tangent order (ω, v):
    ``T · Exp(δ) · T⁻¹ = Exp(Ad(T) δ)``, ``Ad = [[R, 0], [[t]× R, R]]``."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    A = np.zeros(T.shape[:-2] + (6, 6))
    A[..., :3, :3] = R
    A[..., 3:, 3:] = R
    A[..., 3:, :3] = skew(t) @ R
    return A


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (*, 3, 3) → rotation vectors (*, 3)."""
    R = np.asarray(R, dtype=np.float64)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def euler_rig_rotation(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Rig rotation in the camera frame (y down): yaw about y, pitch about x, roll about z.

    Returns R (3, 3) = R_y(yaw) · R_x(pitch) · R_z(roll).
    """
    return Rotation.from_euler("YXZ", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_matrix()


OPENCV_TO_OPENGL_AXES = np.diag([1.0, -1.0, -1.0, 1.0])
"""Change of camera axes between OpenCV (x right, y down, z forward: omnivo's camera frame) and
OpenGL / Blender / NeRF (x right, y up, z backward); a rotation of π about x, its own inverse."""


def opencv_to_opengl_camera(T_world_cam: np.ndarray) -> np.ndarray:
    """Camera-to-world poses (*, 4, 4) with OpenCV camera axes → the same poses with OpenGL camera
    axes (*, 4, 4), and back (the change is its own inverse).  The world frame and the camera centres
    are unchanged: ``T_world_cam_gl = T_world_cam_cv · diag(1, −1, −1, 1)``."""
    return np.asarray(T_world_cam, dtype=np.float64) @ OPENCV_TO_OPENGL_AXES
