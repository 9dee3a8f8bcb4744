"""Load a trained normal estimator and run it on ERP images (numpy in, numpy out).

The bundled default checkpoint is :data:`DEFAULT_CHECKPOINT` (the ``tiny`` preset trained by
``tools/train_normal_tiny.sh``).  A checkpoint carries its full model config; a state dict that
does not fit that config raises :class:`~omnivo.errors.ConfigError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from omnivo.errors import InputError
from omnivo.geometry.erp import ray_grid
from omnivo.geometry.normals import cam_to_heading_aligned
from omnivo.nets.checkpoint import load_state_strict, load_weights, save_weights, weights_payload
from omnivo.nets.runtime import UINT8_MAX, flush_denormals

from .config import config_dict, stored_normal_config
from .model import NormalEstimator, to_camera_frame
from .ray_embedding import lonlat_map

STAGE = "normal"
"""Stage name stored in the checkpoints of this model."""
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "weights" / "normal_tiny.pt"
"""Bundled trained ``tiny`` checkpoint (model card: ``normal_tiny.md`` next to it)."""


def resolve_checkpoint(path: str | Path | None) -> Path:
    """``path`` or, when None, the bundled checkpoint; InputError when the bundled file is missing."""
    if path is not None:
        return Path(path)
    if not DEFAULT_CHECKPOINT.is_file():
        raise InputError(f"the bundled normal checkpoint {DEFAULT_CHECKPOINT} is missing; "
                         "pass --checkpoint FILE, or train one with tools/train_normal_tiny.sh")
    return DEFAULT_CHECKPOINT


def load_normal_estimator(path: str | Path | None = None, device: str | torch.device = "cpu") -> NormalEstimator:
    """Model from a weights file or training checkpoint (None = bundled), in eval mode on ``device``.

    Raises InputError (missing/unreadable file, nothing bundled) or ConfigError (not a normal
    checkpoint, invalid config, state dict not matching the config).
    """
    path = resolve_checkpoint(path)
    flush_denormals()  # trained weights make subnormals: several times slower on a CPU
    payload = load_weights(path, STAGE)
    cfg = stored_normal_config(payload["model_config"], where=f"{path}: model_config")
    model = NormalEstimator(cfg)
    load_state_strict(model, payload["model"], path)
    return model.to(device).eval()


def save_normal_estimator(path: str | Path, model: NormalEstimator, meta: Mapping[str, Any] | None = None,
                          half: bool = False) -> Path:
    """Write a weights file of ``model`` (``half``: float16 tensors, half the size)."""
    return save_weights(path, weights_payload(STAGE, config_dict(model.cfg), model.state_dict(), meta, half))


def image_to_tensor(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB → (3, H, W) float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float() / UINT8_MAX


def orient_towards_camera(normals_cam: np.ndarray, fov_deg: Sequence[float] | None = None) -> np.ndarray:
    """Flip camera-frame normals (H, W, 3) that face away from the camera (n · d > 0)."""
    rays = ray_grid(normals_cam.shape[0], normals_cam.shape[1], fov_deg, np.float32)
    away = np.sum(normals_cam * rays, axis=-1, keepdims=True) > 0
    return np.where(away, -normals_cam, normals_cam)


@dataclass
class NormalPrediction:
    """Normals of one ERP image, both (H, W, 3) float32, unit, facing the camera."""

    normals_cam: np.ndarray
    normals_ha: np.ndarray


@torch.inference_mode()
def estimate_normals(model: NormalEstimator, image: np.ndarray, fov_deg: Sequence[float] | None = None) -> NormalPrediction:
    """Run ``model`` on one ERP image (H, W, 3) uint8 with field of view ``fov_deg`` (None = full sphere)."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError(f"expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    device = next(model.parameters()).device
    h, w = image.shape[:2]
    lonlat = lonlat_map(h, w, fov_deg)[None].to(device)
    normals_ha = model(image_to_tensor(image)[None].to(device), lonlat).normals_ha
    cam = to_camera_frame(normals_ha, lonlat)[0].permute(1, 2, 0).cpu().numpy()
    cam = orient_towards_camera(cam, fov_deg)
    ha = cam_to_heading_aligned(cam, lonlat[0, 0].cpu().numpy())
    return NormalPrediction(cam.astype(np.float32), ha.astype(np.float32))


def normals_to_rgb(normals: np.ndarray) -> np.ndarray:
    """Unit normals (H, W, 3) → colour image (H, W, 3) uint8, ((n + 1) / 2) · 255; zero vectors → black."""
    rgb = np.clip((normals + 1.0) * 0.5 * UINT8_MAX + 0.5, 0, UINT8_MAX).astype(np.uint8)
    rgb[~np.any(normals != 0, axis=-1)] = 0
    return rgb
