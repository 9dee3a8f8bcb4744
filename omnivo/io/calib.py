"""``calib.yaml``: the calibration of a top-bottom stereo rig (``shared/CONVENTIONS.md``).

Keys: ``baseline`` (metres, required, > 0); optional ``fov_deg`` ([lon_min, lon_max, lat_min,
lat_max] degrees, full sphere when absent), ``fps`` (frames per second, > 0), ``name``, ``notes``.
Any other key is an error.  ``width``/``height`` are not stored: the sequence reader fills them
from the images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from pathlib import Path

import yaml

from omnivo.errors import InputError, SequenceError
from omnivo.geometry.erp import fov_radians

CALIB_FILE = "calib.yaml"
"""Name of the calibration file inside a sequence folder."""

CALIB_KEYS: tuple[str, ...] = ("baseline", "fov_deg", "fps", "name", "notes")
"""Keys allowed in calib.yaml, in the order they are written."""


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


@dataclass(frozen=True)
class Calib:
    """Top-bottom rig calibration.

    baseline: distance between the camera centres (m); the top camera is at (0, −baseline, 0)
        in the bottom camera frame.
    fov_deg: [lon_min, lon_max, lat_min, lat_max] in degrees, None = full sphere.
    fps: frame rate used for timestamps when a sequence has no timestamps.txt.
    width, height: image size in pixels (filled by the sequence reader, not stored in calib.yaml).
    name, notes: free text.

    Values are checked on construction (InputError for a bad one).
    """

    baseline: float
    fov_deg: tuple[float, float, float, float] | None = None
    fps: float | None = None
    width: int | None = None
    height: int | None = None
    name: str | None = None
    notes: str | None = None

    def __post_init__(self) -> None:
        checked = {
            "baseline": _positive("baseline", self.baseline),
            "fov_deg": None if self.fov_deg is None else _fov(self.fov_deg),
            "fps": None if self.fps is None else _positive("fps", self.fps),
            "width": _optional_size("width", self.width),
            "height": _optional_size("height", self.height),
            "name": _optional_text("name", self.name),
            "notes": _optional_text("notes", self.notes),
        }
        for key, value in checked.items():
            object.__setattr__(self, key, value)

    def to_yaml_dict(self) -> dict:
        """The calib.yaml mapping: set keys only, in :data:`CALIB_KEYS` order."""
        out = {}
        for key in CALIB_KEYS:
            value = getattr(self, key)
            if value is not None:
                out[key] = list(value) if key == "fov_deg" else value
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
    text = yaml.safe_dump(calib.to_yaml_dict(), sort_keys=False, allow_unicode=True, default_flow_style=False)
    Path(path).write_text(text, encoding="utf-8")
