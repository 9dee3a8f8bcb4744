"""The stereo interface: results, typed backend configs, input checks and the backend registry
(a real rig's pairs and the frame protocol: ``stereo.rig_stereo``).

A backend is a :class:`StereoMatcher` subclass registered by name::

    matcher = omnivo.stereo.load("sgbm", min_depth=0.5)
    result = matcher(top, bottom, calib)      # StereoResult, all maps (H, W) on the BOTTOM image

Conventions (``shared/CONVENTIONS.md``): disparity in ERP pixels (the bottom pixel (u, v) sees the
top image at (u, v + d)), radial depth in metres with 0 = invalid, uncertainty in disparity pixels
(a standard-deviation-like scale). Invalid pixels have disparity 0, depth 0 and uncertainty +inf.

Lookup tables that depend only on the image geometry (H, W, field of view, baseline) are built once
per geometry and cached in the matcher, so streaming use does not rebuild them per frame.
"""

from __future__ import annotations

import importlib
import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from ..config import from_dict
from ..errors import ConfigError, InputError
from ..geometry.erp import fov_radians, lat_range, polar_angle_rows
from ..geometry.rig import RigGeometry

MAX_CACHED_GEOMETRIES = 4
"""Lookup-table sets kept per matcher (one per distinct image geometry seen recently)."""

_BUILTIN_MODULES = ("sgbm", "cubemap_backend", "hos", "gt_depth", "refine")
"""Modules of this package that register built-in backends (imported on first registry use)."""


@dataclass
class StereoResult:
    """Per-pixel stereo output on the bottom image; every map is (H, W).

    disparity: float32 px (≥ 0; 0 where invalid). depth: float32 radial metres (0 = invalid).
    uncertainty: float32 disparity px (+inf where invalid). valid: bool.
    disparity_rectified: for a non-ideal rig (``stereo.rig_stereo``), the matcher's disparity on the
    RECTIFIED bottom image (``disparity`` is then the one an ideal rig would see from ``depth``);
    None for an ideal rig.
    """

    disparity: np.ndarray
    depth: np.ndarray
    uncertainty: np.ndarray
    valid: np.ndarray
    disparity_rectified: np.ndarray | None = None

    @classmethod
    def from_disparity(cls, disparity, uncertainty, valid, baseline: float, fov_deg=None) -> "StereoResult":
        """Assemble a result from a disparity map: computes depth, applies the invalid marking.

        Pixels whose disparity gives no finite positive depth are made invalid too.
        """
        disparity = np.asarray(disparity, np.float32)
        valid = np.asarray(valid, bool) & np.isfinite(disparity) & (disparity > 0)
        invalid = ~valid
        safe = disparity.copy()  # masked copies and products: a mask is mostly one value, np.where is slower
        np.copyto(safe, np.float32(1.0), where=invalid)
        depth = radial_depth(safe, baseline, fov_deg)
        valid &= np.isfinite(depth) & (depth > 0)
        np.invert(valid, out=invalid)
        uncertainty = np.array(np.broadcast_to(uncertainty, valid.shape), np.float32)
        np.copyto(uncertainty, np.float32(np.inf), where=invalid)
        np.copyto(safe, disparity)
        np.copyto(safe, np.float32(0.0), where=invalid)
        depth *= valid  # depth is finite
        return cls(disparity=safe, depth=depth, uncertainty=uncertainty, valid=valid)


@lru_cache(maxsize=MAX_CACHED_GEOMETRIES)
def _row_trig(height: int, fov_deg) -> tuple[np.ndarray, np.ndarray, float]:
    """(sin θ, cos θ) of the rows as (H, 1), and radians per disparity pixel."""
    theta = polar_angle_rows(height, fov_deg)
    return (np.sin(theta)[:, None].astype(np.float32), np.cos(theta)[:, None].astype(np.float32),
            lat_range(fov_deg) / height)


def radial_depth(disparity_px: np.ndarray, baseline: float, fov_deg=None) -> np.ndarray:
    """``r = B · (sin θ / tan d − cos θ)`` (float32) of an (H, W) disparity map > 0 (px) with cached row
    trigonometry: the per-frame fast path of ``geometry.spherical_stereo.disparity_px_to_depth``.
    Negative values mean no valid depth."""
    sin_t, cos_t, rad_per_px = _row_trig(disparity_px.shape[0], fov_deg)
    d = np.asarray(disparity_px, np.float32) * np.float32(rad_per_px)
    depth = np.cos(d)  # cos / sin: float32 sin and cos are vectorised, numpy's tan is not (4× slower)
    depth /= np.sin(d, out=d)
    depth *= sin_t
    depth -= cos_t
    depth *= np.float32(baseline)
    return depth


def _check_image(name: str, img) -> None:
    if not isinstance(img, np.ndarray):
        raise InputError(f"{name} image: expected a numpy array, got {type(img).__name__}")
    if img.ndim == 2:
        raise InputError(f"{name} image is grey {img.shape}: the matcher needs (H, W, 3) RGB "
                         "(omnivo.io.images.read_rgb expands grey images)")
    if img.ndim != 3 or img.shape[2] != 3:
        what = "RGBA (drop the alpha channel)" if img.ndim == 3 and img.shape[2] == 4 else "not (H, W, 3)"
        raise InputError(f"{name} image has shape {img.shape}, {what}: the matcher needs (H, W, 3) RGB")
    if img.dtype != np.uint8:
        raise InputError(f"{name} image has dtype {img.dtype}: the matcher needs uint8 RGB")


def check_pair(top, bottom, calib) -> RigGeometry:
    """Validate a top-bottom pair and its calibration; returns the pair's :class:`RigGeometry`.

    calib: any object with ``baseline`` (m) and ``fov_deg`` (4 degrees or None), e.g.
    ``omnivo.io.calib.Calib``. Raises InputError with a message naming the problem.
    """
    _check_image("top", top)
    _check_image("bottom", bottom)
    if top.shape != bottom.shape:
        raise InputError(f"top image {top.shape[:2]} and bottom image {bottom.shape[:2]} differ in size")
    try:
        baseline = float(calib.baseline)
    except (AttributeError, TypeError, ValueError) as exc:
        raise InputError(f"calibration has no numeric baseline: {exc}") from None
    if not math.isfinite(baseline) or baseline <= 0:
        raise InputError(f"baseline must be a finite positive number of metres, got {calib.baseline!r}")
    fov = getattr(calib, "fov_deg", None)
    if fov is not None:
        try:
            fov_radians(fov)
        except (ValueError, TypeError) as exc:
            raise InputError(f"calibration fov_deg: {exc}") from None
        fov = tuple(float(x) for x in fov)
    h, w = top.shape[:2]
    for attr, size in (("height", h), ("width", w)):
        expected = getattr(calib, attr, None)
        if expected is not None and int(expected) != size:
            raise InputError(f"calibration {attr} {expected} does not match the images' {size}")
    return RigGeometry(h, w, fov, baseline)


def require(backend: str, condition: bool, key: str, message: str) -> None:
    """Range check helper for config ``__post_init__``: ConfigError naming the key if not ``condition``
    (the key path as :func:`omnivo.config.from_dict` names it)."""
    if not condition:
        raise ConfigError(f"{config_where(backend)}.{key}: {message}")


def config_where(backend: str) -> str:
    """How config errors name the backend ``backend``'s config (the key path's root)."""
    return f"{backend} config"


class StereoMatcher:
    """Base class of stereo backends: ``matcher(top, bottom, calib) -> StereoResult``.

    Subclasses set ``name`` and ``Config`` (a dataclass) and implement ``build_tables(rig)``
    (geometry-only lookup tables, cached) and ``match(top, bottom, rig, tables)``.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type]
    overlaps_tracking: ClassVar[bool] = True
    """Whether running this backend in a worker thread beside the tracker pays (``omnivo run``'s
    pipeline); False for a backend that already keeps every core busy (a torch network: its
    intra-op threads and the tracker then only compete)."""

    def __init__(self, config=None):
        self.config = config if config is not None else self.Config()
        self._tables: OrderedDict[RigGeometry, Any] = OrderedDict()

    def __call__(self, top, bottom, calib) -> StereoResult:
        rig = check_pair(top, bottom, calib)
        return self.match(top, bottom, rig, self.tables(rig))

    def clone(self) -> StereoMatcher:
        """A new matcher of this backend and config with its own caches: the lookup tables (OpenCV
        matcher objects among them) are not safe to share between threads, so each thread that
        matches at the same time as another uses its own clone (``omnivo run``'s stereo workers)."""
        return type(self)(self.config)

    def tables(self, rig: RigGeometry):
        """The cached lookup tables of ``rig`` (built on first use)."""
        if rig in self._tables:
            self._tables.move_to_end(rig)
        else:
            self._tables[rig] = self.build_tables(rig)
            while len(self._tables) > MAX_CACHED_GEOMETRIES:
                self._tables.popitem(last=False)
        return self._tables[rig]

    def build_tables(self, rig: RigGeometry):
        raise NotImplementedError

    def match(self, top: np.ndarray, bottom: np.ndarray, rig: RigGeometry, tables) -> StereoResult:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"


_REGISTRY: dict[str, type[StereoMatcher]] = {}


def register(name: str):
    """Class decorator registering a :class:`StereoMatcher` subclass under ``name``."""

    def deco(cls: type[StereoMatcher]) -> type[StereoMatcher]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"stereo backend '{name}' is already registered by {_REGISTRY[name].__module__}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def _load_builtins() -> None:
    for module in _BUILTIN_MODULES:
        importlib.import_module(f"{__package__}.{module}")


def available() -> tuple[str, ...]:
    """Names of the registered backends, sorted."""
    _load_builtins()
    return tuple(sorted(_REGISTRY))


def backend_class(name: str) -> type[StereoMatcher]:
    """The class registered as ``name`` (ConfigError listing the known names otherwise)."""
    _load_builtins()
    if name not in _REGISTRY:
        raise ConfigError(f"unknown stereo backend '{name}' (available: {', '.join(sorted(_REGISTRY))})")
    return _REGISTRY[name]


def load(name: str, **config) -> StereoMatcher:
    """Create the backend ``name`` with config keys overriding its documented defaults."""
    cls = backend_class(name)
    return cls(from_dict(cls.Config, config, config_where(name)))
