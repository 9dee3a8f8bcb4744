"""``calib.yaml``: the calibration of a top-bottom stereo rig (``shared/CONVENTIONS.md``).

Keys: ``baseline`` (metres, required, > 0); optional ``fov_deg`` ([lon_min, lon_max, lat_min,
lat_max] degrees, full sphere when absent), ``fps`` (frames per second, > 0), ``name``, ``notes``,
``rig`` (the measured extrinsics ``R_bottom_top`` and ``t_bottom_top``, "Real rigs" in
CONVENTIONS.md; absent = the ideal rig).  Any other key is an error.  ``width``/``height`` are not stored: the sequence reader fills them
from the images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from pathlib import Path

import numpy as np
import yaml

from omnivo.errors import InputError, SequenceError
from omnivo.geometry.erp import fov_radians
from omnivo.geometry.poses import ROTATION_TOLERANCE, is_rotation

CALIB_FILE = "calib.yaml"
"""Name of the calibration file inside a sequence folder."""

CALIB_KEYS: tuple[str, ...] = ("baseline", "fov_deg", "fps", "name", "notes", "rig")
"""Keys allowed in calib.yaml, in the order they are written."""

RIG_KEYS: tuple[str, ...] = ("R_bottom_top", "t_bottom_top")
"""Keys of the ``rig:`` block, both required."""

BASELINE_AGREEMENT_M = 1e-3
"""|t_bottom_top| must agree with ``baseline`` to this (metres)."""

MAX_TILT_DEG = 30.0
"""t_bottom_top must lie within this angle of the vertical (0, −1, 0): a top-bottom rig."""


def _is_number(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def _positive(name: str, value) -> float:
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _fov(value) -> tuple[float, float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 4 or not all(_is_number(x) for x in value):
        raise InputError(f"fov_deg must be 4 numbers [lon_min, lon_max, lat_min, lat_max], got {value!r}")
    try:
        fov_radians(value)
    except ValueError as e:
        raise InputError(str(e)) from e
    return tuple(float(x) for x in value)  # type: ignore[return-value]


def _optional_text(name: str, value) -> str | None:
    if value is not None and not isinstance(value, str):
        raise InputError(f"{name} must be text, got {value!r}")
    return value


def _optional_size(name: str, value) -> int | None:
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value <= 0):
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return value


class _FlowList(list):
    """A list that calib.yaml writes on one line (``[a, b, c]``): the rows of the ``rig:`` block."""


class _CalibDumper(yaml.SafeDumper):
    pass


_CalibDumper.add_representer(
    _FlowList, lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True))


def _vector3(name: str, value) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(_is_number(x) and math.isfinite(x)
                                                                         for x in value):
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}")
    return tuple(float(x) for x in value)  # type: ignore[return-value]


def _rotation(name: str, value) -> tuple[tuple[float, float, float], ...]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise InputError(f"{name} must be a 3x3 matrix (3 rows of 3 numbers), got {value!r}")
    R = np.array([_vector3(f"{name} row {i + 1}", row) for i, row in enumerate(value)])
    if not is_rotation(R):
        raise InputError(f"{name} is not a proper rotation (orthonormal within {ROTATION_TOLERANCE:g}, det +1; "
                         f"det = {np.linalg.det(R):.6f})")
    return tuple(tuple(float(x) for x in row) for row in R)  # type: ignore[return-value]


@dataclass(frozen=True)
class RigExtrinsics:
    """The top camera's orientation and centre in the bottom camera frame:
    p_bottom = R_bottom_top · p_top + t_bottom_top (3×3 row-major, metres).  Checked on
    construction (InputError naming the key); the baseline checks are :class:`Calib`'s."""

    R_bottom_top: tuple[tuple[float, float, float], ...]
    t_bottom_top: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "R_bottom_top", _rotation("rig.R_bottom_top", self.R_bottom_top))
        object.__setattr__(self, "t_bottom_top", _vector3("rig.t_bottom_top", self.t_bottom_top))

    @classmethod
    def from_yaml(cls, value) -> "RigExtrinsics":
        if isinstance(value, RigExtrinsics):
            return value
        if not isinstance(value, dict):
            raise InputError(f"rig must be a mapping with {' and '.join(RIG_KEYS)}, got {value!r}")
        unknown = sorted(str(k) for k in value if k not in RIG_KEYS)
        missing = [k for k in RIG_KEYS if k not in value]
        if unknown or missing:
            what = f"unknown key(s) rig.{', rig.'.join(unknown)}" if unknown else f"rig.{missing[0]} is missing"
            raise InputError(f"{what}; the rig block has {' and '.join(RIG_KEYS)}")
        return cls(value["R_bottom_top"], value["t_bottom_top"])

    def to_yaml(self) -> dict:
        return {"R_bottom_top": [_FlowList(row) for row in self.R_bottom_top],
                "t_bottom_top": _FlowList(self.t_bottom_top)}

    def check_baseline(self, baseline: float) -> None:
        """InputError unless |t| agrees with ``baseline`` and t is within MAX_TILT_DEG of vertical."""
        t = np.array(self.t_bottom_top)
        length = float(np.linalg.norm(t))
        if abs(length - baseline) > BASELINE_AGREEMENT_M:
            raise InputError(f"rig.t_bottom_top has length {length:.4f} m but baseline is {baseline:g} m "
                             f"(they must agree to {BASELINE_AGREEMENT_M * 1000:g} mm)")
        tilt = math.degrees(math.acos(min(1.0, -t[1] / length)))
        if tilt > MAX_TILT_DEG:
            raise InputError(f"rig.t_bottom_top points {tilt:.1f}° away from straight up (0, -B, 0): this is "
                             f"not a top-bottom rig (at most {MAX_TILT_DEG:g}°; side-by-side rigs are not supported)")


@dataclass(frozen=True)
class Calib:
    """Top-bottom rig calibration.

    baseline: distance between the camera centres (m); the top camera is at (0, −baseline, 0)
        in the bottom camera frame.
    fov_deg: [lon_min, lon_max, lat_min, lat_max] in degrees, None = full sphere.
    fps: frame rate used for timestamps when a sequence has no timestamps.txt.
    width, height: image size in pixels (filled by the sequence reader, not stored in calib.yaml).
    name, notes: free text.
    rig: measured extrinsics (:class:`RigExtrinsics`, or its calib.yaml mapping), None = ideal rig.

    Values are checked on construction (InputError for a bad one).
    """

    baseline: float
    fov_deg: tuple[float, float, float, float] | None = None
    fps: float | None = None
    width: int | None = None
    height: int | None = None
    name: str | None = None
    notes: str | None = None
    rig: RigExtrinsics | None = None

    def __post_init__(self) -> None:
        checked = {
            "baseline": _positive("baseline", self.baseline),
            "fov_deg": None if self.fov_deg is None else _fov(self.fov_deg),
            "fps": None if self.fps is None else _positive("fps", self.fps),
            "width": _optional_size("width", self.width),
            "height": _optional_size("height", self.height),
            "name": _optional_text("name", self.name),
            "notes": _optional_text("notes", self.notes),
            "rig": None if self.rig is None else RigExtrinsics.from_yaml(self.rig),
        }
        for key, value in checked.items():
            object.__setattr__(self, key, value)
        if self.rig is not None:
            self.rig.check_baseline(self.baseline)

    @property
    def is_ideal(self) -> bool:
        """True when calib.yaml has no ``rig:`` block (the ideal top-bottom rig)."""
        return self.rig is None

    def extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """(R_bottom_top (3, 3), t_bottom_top (3,)): the ``rig:`` block, else the ideal rig
        (identity, (0, −baseline, 0))."""
        if self.rig is None:
            return np.eye(3), np.array([0.0, -self.baseline, 0.0])
        return np.array(self.rig.R_bottom_top), np.array(self.rig.t_bottom_top)

    def to_yaml_dict(self) -> dict:
        """The calib.yaml mapping: set keys only, in :data:`CALIB_KEYS` order."""
        out = {}
        for key in CALIB_KEYS:
            value = getattr(self, key)
            if value is not None:
                out[key] = list(value) if key == "fov_deg" else value.to_yaml() if key == "rig" else value
        return out


def load_calib(path: str | Path) -> Calib:
    """Read a calib.yaml file (or the calib.yaml of a sequence folder) → :class:`Calib`.

    Raises SequenceError naming the file for a missing file, malformed YAML, unknown keys or a
    bad value (baseline missing / ≤ 0 / not finite, bad fov_deg, fps ≤ 0).
    """
    path = Path(path)
    if path.is_dir():
        path = path / CALIB_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SequenceError(f"{path}: calibration file is missing (it needs at least 'baseline: <metres>')") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SequenceError(f"{path}: cannot read calibration ({e})") from e
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise SequenceError(f"{path}: malformed YAML{line}") from e
    if not isinstance(data, dict):
        raise SequenceError(f"{path}: expected a mapping of keys (baseline, ...), got {type(data).__name__}")
    unknown = sorted(str(k) for k in data if k not in CALIB_KEYS)
    if unknown:
        raise SequenceError(f"{path}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(CALIB_KEYS)}")
    if "baseline" not in data:
        raise SequenceError(f"{path}: 'baseline' (metres) is missing")
    try:
        return Calib(**data)
    except InputError as e:
        raise SequenceError(f"{path}: {e}") from e


def save_calib(path: str | Path, calib: Calib) -> None:
    """Write ``calib`` as calib.yaml (width/height are not stored). Output is deterministic."""
    text = yaml.dump(calib.to_yaml_dict(), Dumper=_CalibDumper, sort_keys=False, allow_unicode=True,
                     default_flow_style=False)
    Path(path).write_text(text, encoding="utf-8")
