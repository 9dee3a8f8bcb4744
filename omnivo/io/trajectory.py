"""Trajectory files: TUM (``timestamp tx ty tz qx qy qz qw``) and KITTI (12 numbers a line).

Poses are ``T_world_cam`` (camera-to-world, 4×4, float64).  Numbers are written with Python's
shortest round-trip float text, so write → read gives back the same floats.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from omnivo.errors import InputError, SequenceError
from omnivo.geometry.poses import pose_from_quat, pose_to_quat

TUM_COLUMNS = 8
"""timestamp, tx, ty, tz, qx, qy, qz, qw."""

KITTI_COLUMNS = 12
"""The first three rows of T_world_cam, row-major."""

MIN_QUAT_NORM = 1e-6
"""A TUM quaternion shorter than this cannot be normalised: the line is refused."""

_COMMENT = "#"


def _fmt(x: float) -> str:
    return repr(float(x))


def _data_lines(path: Path):
    """(line number, numbers) for each non-blank, non-comment line; SequenceError on bad text."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SequenceError(f"{path}: trajectory file is missing") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SequenceError(f"{path}: cannot read trajectory ({e})") from e
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith(_COMMENT):
            continue
        try:
            values = [float(tok) for tok in stripped.replace(",", " ").split()]
        except ValueError:
            raise SequenceError(f"{path}: line {lineno}: not a list of numbers: {stripped[:60]!r}") from None
        if not np.all(np.isfinite(values)):
            raise SequenceError(f"{path}: line {lineno}: non-finite number")
        yield lineno, values


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file → ``(timestamps (N,), T_world_cam (N, 4, 4))`` (float64).

    ``#`` comment lines and blank lines are skipped; quaternions are normalised.
    Raises SequenceError naming the file and line for a malformed line.
    """
    path = Path(path)
    stamps, trans, quats = [], [], []
    for lineno, values in _data_lines(path):
        if len(values) != TUM_COLUMNS:
            raise SequenceError(
                f"{path}: line {lineno}: expected {TUM_COLUMNS} numbers "
                f"(timestamp tx ty tz qx qy qz qw), got {len(values)}"
            )
        if np.linalg.norm(values[4:]) < MIN_QUAT_NORM:
            raise SequenceError(f"{path}: line {lineno}: zero quaternion")
        stamps.append(values[0])
        trans.append(values[1:4])
        quats.append(values[4:])
    if not stamps:
        return np.zeros(0), np.zeros((0, 4, 4))
    return np.asarray(stamps, dtype=np.float64), pose_from_quat(np.asarray(trans), np.asarray(quats))


def _check_poses(path: Path, poses) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise InputError(f"{path}: poses must be (N, 4, 4), got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise InputError(f"{path}: poses contain non-finite values")
    return poses


def write_tum(path: str | Path, timestamps, poses) -> None:
    """Write ``timestamps (N,)`` and ``T_world_cam (N, 4, 4)`` as a TUM file (qw ≥ 0)."""
    path = Path(path)
    poses = _check_poses(path, poses)
    timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    if timestamps.shape[0] != poses.shape[0]:
        raise InputError(f"{path}: {timestamps.shape[0]} timestamps for {poses.shape[0]} poses")
    t, q = pose_to_quat(poses)
    lines = [" ".join(_fmt(x) for x in (s, *ti, *qi)) for s, ti, qi in zip(timestamps, t, q)]
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")


def write_kitti(path: str | Path, poses) -> None:
    """Write ``T_world_cam (N, 4, 4)`` as a KITTI file: 12 numbers (rows 0–2, row-major) a line."""
    path = Path(path)
    poses = _check_poses(path, poses)
    rows = poses[:, :3, :].reshape(-1, KITTI_COLUMNS)
    path.write_text("".join(" ".join(_fmt(x) for x in row) + "\n" for row in rows), encoding="utf-8")


def read_kitti(path: str | Path) -> np.ndarray:
    """Read a KITTI file → ``T_world_cam (N, 4, 4)``; SequenceError naming file and line on a bad line."""
    path = Path(path)
    rows = []
    for lineno, values in _data_lines(path):
        if len(values) != KITTI_COLUMNS:
            raise SequenceError(f"{path}: line {lineno}: expected {KITTI_COLUMNS} numbers, got {len(values)}")
        rows.append(values)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    if rows:
        poses[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    return poses
