"""``hos``: the learned H-OmniStereo network (:mod:`omnivo.nets.stereo`) as a stereo backend.

``omnivo stereo SEQ --stereo hos`` / ``omnivo run SEQ --stereo hos``; settings with ``--set``:
``checkpoint`` (a stage-3 ``final.pt``; default the bundled ``omnivo/nets/weights/hos_tiny.pt``),
``iterations`` (ConvGRU refinement steps; default the checkpoint's) and ``device`` (``auto``: the
accelerator torch finds, else the CPU; or a torch device string).

The disparity is the last refinement iteration's, in ERP px on the bottom image; the uncertainty
is the predicted σ = exp(u) in disparity px (the scale of a Laplace error model, i.e. the expected
absolute error); depth comes from the disparity with the spherical-stereo geometry
(:meth:`StereoResult.from_disparity`, the cached form of
``omnivo.geometry.spherical_stereo.disparity_px_to_depth``).  Pixels with a disparity ≤ 0 or no
finite positive depth are invalid.  The network (and torch) is loaded on first use, so registering
the backend is free and a missing checkpoint is reported when the matcher first runs: a
:class:`~omnivo.errors.ConfigError` saying that no trained checkpoint is bundled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..nets.runtime import AUTO_DEVICE, resolve_device as nets_resolve_device
from .base import RigGeometry, StereoMatcher, StereoResult, config_where, register, require


@dataclass(frozen=True)
class HosConfig:
    """Settings of the ``hos`` backend."""

    checkpoint: str | None = None
    """Stage-3 checkpoint (``omnivo train --stage uncertainty`` final.pt); None = the bundled one."""
    iterations: int | None = None
    """Refinement iterations; None = the checkpoint's ``iterations``."""
    device: str = AUTO_DEVICE
    """``auto`` (an accelerator if torch finds one, else CPU) or a torch device string."""

    def __post_init__(self):
        require("hos", self.iterations is None or self.iterations >= 1, "iterations", "must be ≥ 1")
        require("hos", bool(self.device), "device", "must be a device name or 'auto'")


def resolve_device(spec: str):
    """``auto`` → the accelerator torch finds, else CPU; other strings as torch devices (ConfigError if not)."""
    return nets_resolve_device(spec, f"{config_where('hos')}.device")


@register("hos")
class HosMatcher(StereoMatcher):
    """The H-OmniStereo network behind the stereo interface (module docstring)."""

    Config = HosConfig
    overlaps_tracking = False  # torch keeps both cores busy: 1.42 fps serial vs 0.89–1.00 in a worker thread

    def __init__(self, config=None):
        super().__init__(config)
        self._model = None

    @classmethod
    def weights_missing(cls) -> str | None:
        """Why the default config cannot run (no bundled checkpoint), or None when it can."""
        from omnivo.nets.stereo.inference import bundled_checkpoint_missing

        return bundled_checkpoint_missing()

    @property
    def model(self):
        """The network (loaded from the checkpoint on first access)."""
        if self._model is None:
            from omnivo.nets.stereo.inference import load_hos_model

            self._model = load_hos_model(self.config.checkpoint, resolve_device(self.config.device))
        return self._model

    def build_tables(self, rig: RigGeometry) -> Any:
        from omnivo.nets.stereo.inference import lonlat_tensor

        device = next(self.model.parameters()).device
        return lonlat_tensor(rig.height, rig.width, rig.fov_deg, device)

    def match(self, top: np.ndarray, bottom: np.ndarray, rig: RigGeometry, tables) -> StereoResult:
        from omnivo.nets.stereo.inference import predict

        disparity, sigma = predict(self.model, top, bottom, tables, self.config.iterations)
        return StereoResult.from_disparity(disparity, sigma, np.ones(disparity.shape, bool), rig.baseline, rig.fov_deg)
