"""Dense optical flow between two grey images, behind a small interface.

A flow backend maps a batch of image pairs to flow fields::

    flow = make_flow(FlowConfig())             # OpenCV DIS by default
    f = flow(images_0, images_1)               # (B, H, W) uint8 ×2 → (B, H, W, 2) float32

``f[b, y, x] = (dx, dy)``: the pixel (x, y) of ``images_0[b]`` moves to (x + dx, y + dy) in
``images_1[b]``.  A learned model implements :class:`OpticalFlow` (batched, so it can run all the
cubemap faces at once) and registers itself with :func:`register_flow`.
"""

from __future__ import annotations

from typing import Callable, Protocol

import cv2
import numpy as np

from omnivo.errors import ConfigError
from .config import FlowConfig

DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class OpticalFlow(Protocol):
    """``flow(images_0 (B, H, W) uint8, images_1 (B, H, W) uint8) -> (B, H, W, 2) float32``."""

    def __call__(self, images_0: np.ndarray, images_1: np.ndarray) -> np.ndarray: ...


class DISFlow:
    """OpenCV's Dense Inverse Search flow, one face at a time (the CPU default)."""

    def __init__(self, preset: str = "fast"):
        if preset not in DIS_PRESETS:
            raise ConfigError(f"flow.preset: unknown DIS preset '{preset}' (known: {', '.join(DIS_PRESETS)})")
        self.preset = preset
        self._dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])

    def __call__(self, images_0: np.ndarray, images_1: np.ndarray) -> np.ndarray:
        a, b = np.asarray(images_0), np.asarray(images_1)
        if a.shape != b.shape or a.ndim != 3 or a.dtype != np.uint8:
            raise ValueError(f"DISFlow expects two (B, H, W) uint8 batches, got {a.shape} {a.dtype}, {b.shape}")
        out = np.empty(a.shape + (2,), np.float32)
        for i in range(len(a)):
            out[i] = self._dis.calc(a[i], b[i], None)
        return out


_FLOW_BACKENDS: dict[str, Callable[[FlowConfig], OpticalFlow]] = {
    "dis": lambda cfg: DISFlow(cfg.preset),
}


def register_flow(name: str, factory: Callable[[FlowConfig], OpticalFlow]) -> None:
    """Make ``flow.method: <name>`` build ``factory(config)``."""
    _FLOW_BACKENDS[name] = factory


def flow_backends() -> tuple[str, ...]:
    return tuple(sorted(_FLOW_BACKENDS))


def make_flow(cfg: FlowConfig = FlowConfig()) -> OpticalFlow:
    """The flow backend named by ``cfg.method`` (ConfigError when unknown)."""
    if cfg.method not in _FLOW_BACKENDS:
        raise ConfigError(f"flow.method: unknown flow backend '{cfg.method}' (known: {', '.join(flow_backends())})")
    return _FLOW_BACKENDS[cfg.method](cfg)
