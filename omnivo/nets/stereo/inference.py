"""Load a trained H-OmniStereo checkpoint and run it on ERP image pairs (numpy in, numpy out).

The bundled default is :data:`DEFAULT_CHECKPOINT` (the ``tiny`` preset trained by
``tools/train_hos_tiny.sh``: stage 2, then stage 3).  A checkpoint (``omnivo train`` ``final.pt``)
carries the full model config, the frozen prior's weights included; a state dict that does not fit
that config raises :class:`~omnivo.errors.ConfigError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from omnivo.errors import ConfigError, InputError
from omnivo.nets.checkpoint import load_state_strict, load_weights, save_weights, weights_payload
from omnivo.nets.runtime import flush_denormals
from omnivo.nets.normal.inference import image_to_tensor
from omnivo.nets.normal.ray_embedding import lonlat_map

from .config import config_dict, stored_stereo_config
from .model import HOmniStereo

STAGE_DISPARITY = "disparity"
"""Stage name of stage-2 checkpoints (disparity trained, uncertainty branch untrained)."""
STAGE_UNCERTAINTY = "uncertainty"
"""Stage name of stage-3 checkpoints: the complete model, what ``--stereo hos`` loads."""
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "weights" / "hos_tiny.pt"
"""Bundled trained ``tiny`` checkpoint (model card: ``hos_tiny.md`` next to it)."""
RECIPE = "tools/train_hos_tiny.sh"


def bundled_checkpoint_missing() -> str | None:
    """Why the bundled checkpoint cannot be used (a one-line message), or None when it is there."""
    if DEFAULT_CHECKPOINT.is_file():
        return None
    return (f"no trained hos checkpoint is bundled ({DEFAULT_CHECKPOINT} is missing); pass "
            f"checkpoint=FILE (e.g. --set checkpoint=RUN/final.pt of 'omnivo train --stage uncertainty'), "
            f"or train one with {RECIPE}")


def resolve_checkpoint(path: str | Path | None) -> Path:
    """``path``, or the bundled checkpoint when None (ConfigError when none is bundled)."""
    if path is not None:
        return Path(path)
    missing = bundled_checkpoint_missing()
    if missing:
        raise ConfigError(missing)
    return DEFAULT_CHECKPOINT


def model_from_payload(payload: Mapping[str, Any], path: str | Path) -> HOmniStereo:
    """The model of a loaded weights payload (config checked, state dict loaded strictly)."""
    cfg = stored_stereo_config(payload["model_config"], where=f"{path}: model_config")
    model = HOmniStereo(cfg)
    load_state_strict(model, payload["model"], path)
    return model


def load_hos_model(path: str | Path | None = None, device: str | torch.device = "cpu",
                   stage: str = STAGE_UNCERTAINTY) -> HOmniStereo:
    """Model of a ``stage`` checkpoint (None = bundled), in eval mode on ``device``.

    Raises ConfigError (nothing bundled, another stage, invalid config, mismatching weights) or
    InputError (missing or unreadable file).
    """
    path = resolve_checkpoint(path)
    flush_denormals()  # trained weights make subnormals: several times slower on a CPU
    model = model_from_payload(load_weights(path, stage), path)
    return model.to(device).eval()


def save_hos_model(path: str | Path, model: HOmniStereo, stage: str = STAGE_UNCERTAINTY,
                   meta: Mapping[str, Any] | None = None, half: bool = False) -> Path:
    """Write a weights file of ``model`` as a checkpoint of ``stage`` (``half``: float16 tensors)."""
    return save_weights(path, weights_payload(stage, config_dict(model.cfg), model.state_dict(), meta, half))


def lonlat_tensor(height: int, width: int, fov_deg: Sequence[float] | None, device) -> torch.Tensor:
    """(1, 2, H, W) longitude/latitude of an ERP image of field of view ``fov_deg`` on ``device``."""
    return lonlat_map(height, width, fov_deg)[None].to(device)


@torch.inference_mode()
def predict(model: HOmniStereo, top: np.ndarray, bottom: np.ndarray, lonlat: torch.Tensor,
            iterations: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Disparity (px) and uncertainty σ (px) of one (H, W, 3) uint8 pair → two (H, W) float32 maps.

    lonlat: (1, 2, H, W) from :func:`lonlat_tensor` on the model's device.
    """
    if top.shape != bottom.shape or top.ndim != 3 or top.shape[2] != 3 or top.dtype != np.uint8:
        raise InputError(f"expected two (H, W, 3) uint8 images of one size, got {top.shape} {top.dtype} "
                         f"and {bottom.shape} {bottom.dtype}")
    device = lonlat.device
    out = model(image_to_tensor(top)[None].to(device), image_to_tensor(bottom)[None].to(device), lonlat,
                iterations=iterations, all_iterations=False)
    disparity, log_sigma = out.iterations[-1]
    return (disparity[0, 0].float().cpu().numpy().astype(np.float32),
            torch.exp(log_sigma[0, 0].float()).cpu().numpy().astype(np.float32))
