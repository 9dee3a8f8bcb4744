"""Trajectory files (TUM, KITTI, EuRoC) → evo trajectories, via ``evo.tools.file_interface``.

Formats (one pose per line, ``#`` starts a comment line, blank lines are ignored):

- ``tum``: ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, Hamilton quaternion), whitespace
  separated → ``evo.core.trajectory.PoseTrajectory3D``.
- ``kitti``: the first 3 rows of the 4×4 pose, row major, 12 numbers → ``PosePath3D`` (KITTI files
  have no timestamps: evaluations associate them with the other trajectory by index).
- ``euroc``: the EuRoC/ASL ground-truth csv ``timestamp[ns], px, py, pz, qw, qx, qy, qz, ...``
  (comma separated, at least 8 columns) → ``PoseTrajectory3D`` with timestamps in seconds.

``fmt="auto"`` recognises the format from the first data line (comma separated → EuRoC,
8 numbers → TUM, 12 numbers → KITTI); a known extension (``.tum``, ``.kitti``, ``.csv``) that
contradicts the content is an error rather than a guess.

The file is validated before evo parses it, so that a bad file raises :class:`InputError` naming
the file, the line and the problem: wrong column count, a non-number, a non-finite value, a
quaternion that is not unit length, a KITTI rotation that is not orthonormal, or timestamps that do
not increase.  Runs of spaces/tabs are accepted (evo's parser wants single spaces).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from omnivo.errors import InputError

if TYPE_CHECKING:
    from evo.core.trajectory import PosePath3D

AUTO = "auto"
FORMATS = ("tum", "kitti", "euroc")
COMMENT = "#"
TUM_COLUMNS = 8
KITTI_COLUMNS = 12
EUROC_MIN_COLUMNS = 8
EXTENSION_FORMATS = {".tum": "tum", ".kitti": "kitti", ".csv": "euroc"}
QUATERNION_NORM_TOL = 1e-2
"""Largest accepted |‖q‖ − 1| (files with 4 decimals have ~1e-4; evo normalises)."""
ROTATION_ORTHONORMAL_TOL = 1e-3
"""Largest accepted entry of |RᵀR − I| for KITTI rotations."""


@dataclass(frozen=True)
class _Table:
    """Numeric rows of a trajectory file with their 1-based line numbers in the file."""

    values: np.ndarray  # (N, C) float64
    line_numbers: np.ndarray  # (N,) int


def detect_format(path: str | Path) -> str:
    """Format name (one of :data:`FORMATS`) of the trajectory file at ``path``, from its content."""
    path = Path(path)
    return _detect(path, _data_lines(path))


def load_trajectory(path: str | Path, fmt: str = AUTO) -> PosePath3D:
    """Load a TUM / KITTI / EuRoC file as an evo ``PoseTrajectory3D`` (TUM, EuRoC) or ``PosePath3D`` (KITTI).

    ``fmt``: ``"auto"`` or one of :data:`FORMATS`.  The returned trajectory's ``name`` is the path.
    Raises :class:`InputError` naming the file (and line) when it is missing or malformed.
    """
    from evo.tools import file_interface

    path = Path(path)
    if fmt != AUTO and fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r} for {path}; use auto, {', '.join(FORMATS)}")
    lines = _data_lines(path)
    if fmt == AUTO:
        fmt = _detect(path, lines)
    delimiter = "," if fmt == "euroc" else None
    table = _parse(path, lines, fmt, delimiter)
    _validate(path, fmt, table)
    separator = delimiter or " "
    text = "\n".join(separator.join(_fields(line, delimiter)) for _, line in lines)
    readers = {
        "tum": file_interface.read_tum_trajectory_file,
        "kitti": file_interface.read_kitti_poses_file,
        "euroc": file_interface.read_euroc_csv_trajectory,
    }
    try:
        traj = readers[fmt](io.StringIO(text))
    except Exception as exc:  # evo's FileInterfaceException or a numpy error on a file we validated
        raise InputError(f"{path}: evo could not read it as {fmt}: {exc}") from exc
    traj.name = str(path)
    return traj


def _data_lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of the non-blank, non-comment lines of ``path``."""
    if not path.is_file():
        raise InputError(f"trajectory file {path} does not exist" if not path.exists() else f"{path} is not a file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path} is not a text trajectory file ({exc.reason} at byte {exc.start})") from exc
    lines = [(i, line.strip()) for i, line in enumerate(text.splitlines(), start=1)]
    lines = [(i, line) for i, line in lines if line and not line.startswith(COMMENT)]
    if not lines:
        raise InputError(f"trajectory file {path} has no poses (only blank or comment lines)")
    return lines


def _fields(line: str, delimiter: str | None) -> list[str]:
    return [f.strip() for f in line.split(delimiter)]


def _detect(path: Path, lines: list[tuple[int, str]]) -> str:
    line_no, first = lines[0]
    n_comma = len(_fields(first, ","))
    n_space = len(_fields(first, None))
    if n_comma >= EUROC_MIN_COLUMNS:
        detected = "euroc"
    elif n_comma == 1 and n_space == TUM_COLUMNS:
        detected = "tum"
    elif n_comma == 1 and n_space == KITTI_COLUMNS:
        detected = "kitti"
    else:
        raise InputError(
            f"{path} line {line_no}: cannot tell the trajectory format: expected {TUM_COLUMNS} numbers (TUM), "
            f"{KITTI_COLUMNS} (KITTI) or ≥{EUROC_MIN_COLUMNS} comma-separated (EuRoC), got {first[:80]!r}"
        )
    by_extension = EXTENSION_FORMATS.get(path.suffix.lower())
    if by_extension is not None and by_extension != detected:
        raise InputError(
            f"{path}: the extension {path.suffix} says {by_extension} but the content looks like {detected}; "
            f"pass the format explicitly"
        )
    return detected


def _parse(path: Path, lines: list[tuple[int, str]], fmt: str, delimiter: str | None) -> _Table:
    columns = {"tum": TUM_COLUMNS, "kitti": KITTI_COLUMNS, "euroc": EUROC_MIN_COLUMNS}[fmt]
    rows = []
    for line_no, line in lines:
        fields = _fields(line, delimiter)
        if len(fields) != columns and not (fmt == "euroc" and len(fields) > columns):
            raise InputError(
                f"{path} line {line_no}: a {fmt} line needs {'≥' if fmt == 'euroc' else ''}{columns} "
                f"{'comma-separated ' if delimiter else ''}values, got {len(fields)}"
            )
        try:
            rows.append([float(f) for f in fields[:columns]])
        except ValueError as exc:
            raise InputError(f"{path} line {line_no}: not a number ({exc})") from exc
    return _Table(np.array(rows, dtype=np.float64), np.array([i for i, _ in lines]))


def _validate(path: Path, fmt: str, table: _Table) -> None:
    values, lines = table.values, table.line_numbers
    _first_bad(path, lines, ~np.isfinite(values).all(axis=1), "value is not finite")
    if fmt == "kitti":
        R = values[:, [0, 1, 2, 4, 5, 6, 8, 9, 10]].reshape(-1, 3, 3)
        deviation = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
        _first_bad(path, lines, deviation > ROTATION_ORTHONORMAL_TOL, "rotation is not orthonormal")
        _first_bad(path, lines, np.linalg.det(R) < 0, "rotation is a reflection (det < 0)")
        return
    norms = np.linalg.norm(values[:, 4:8], axis=1)
    _first_bad(path, lines, np.abs(norms - 1.0) > QUATERNION_NORM_TOL, "quaternion is not unit length")
    not_increasing = np.concatenate([[False], np.diff(values[:, 0]) <= 0])
    _first_bad(path, lines, not_increasing, "timestamp does not increase")


def _first_bad(path: Path, line_numbers: np.ndarray, bad: np.ndarray, problem: str) -> None:
    if bad.any():
        raise InputError(f"{path} line {int(line_numbers[np.argmax(bad)])}: {problem}")
