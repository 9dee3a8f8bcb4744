"""Dense optical flow between two grey images, behind a small interface.

A flow backend maps a batch of image pairs to flow fields::

    flow = make_flow(FlowConfig())             # OpenCV DIS by default
    f = flow(images_0, images_1)               # (B, H, W) uint8 ×2 → (B, H, W, 2) float32

``f[b, y, x] = (dx, dy)``: the pixel (x, y) of ``images_0[b]`` moves to (x + dx, y + dy) in
``images_1[b]``.  A learned model implements :class:`OpticalFlow` (batched, so it can run all the
cubemap faces at once) and registers itself with :func:`register_flow`.

A backend that estimates the flow on a level of an image pyramid may also offer
``coarser_levels`` (how many levels it can give up) and ``coarser(k)``: the same flow for images
halved ``k`` times, estimated on the same (absolute) resolution, so the finer levels it never
estimates on are not built (:class:`DISFlow`: its finest scale lowered by ``k``).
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

    def __init__(self, preset: str = "fast", finer_levels_dropped: int = 0):
        if preset not in DIS_PRESETS:
            raise ConfigError(f"flow.preset: unknown DIS preset '{preset}' (known: {', '.join(DIS_PRESETS)})")
        self.preset = preset
        self._dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])
        self._dropped = finer_levels_dropped
        if finer_levels_dropped:
            self._dis.setFinestScale(self._dis.getFinestScale() - finer_levels_dropped)

    @property
    def coarser_levels(self) -> int:
        """How many times the images may be halved with the flow's resolution kept (the finest scale)."""
        return self._dis.getFinestScale()

    def coarser(self, levels: int) -> "DISFlow":
        """The same preset for images halved ``levels`` times: its finest scale that much lower."""
        if not 0 <= levels <= self.coarser_levels:
            raise ValueError(f"DIS can drop 0 … {self.coarser_levels} levels, not {levels}")
        return DISFlow(self.preset, self._dropped + levels)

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
