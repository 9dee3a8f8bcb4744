"""Load a trained refinement checkpoint and run it on one pair's sgbm result (numpy in, numpy out).

The bundled default is :data:`DEFAULT_CHECKPOINT` (trained by the recipe in
``tools/configs/refine.yaml``; model card ``refine.md`` next to it).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from omnivo.config import from_dict
from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import load_state_strict, load_weights, save_weights, weights_payload
from omnivo.nets.runtime import UINT8_MAX, flush_denormals

from .config import RefineConfig, config_dict
from .cpu_inputs import build_inputs_cpu
from .inputs import INVALID_SIGMA_PX
from .model import RefineNet

STAGE = "refine"
"""Stage name of the checkpoints (``omnivo train --stage refine``)."""
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "weights" / "refine.pt"
"""Bundled trained checkpoint."""
RECIPE = "tools/configs/refine.yaml"


def bundled_checkpoint_missing() -> str | None:
    """Why the bundled checkpoint cannot be used (one line), or None when it is there."""
    if DEFAULT_CHECKPOINT.is_file():
        return None
    return (f"no trained refine checkpoint is bundled ({DEFAULT_CHECKPOINT} is missing); pass "
            f"checkpoint=FILE (RUN/final.pt of 'omnivo train --stage refine'), or train one with {RECIPE}")


def load_refine_model(path: str | Path | None = None, device: str | torch.device = "cpu") -> RefineNet:
    """Model of a refine checkpoint (None = bundled), in eval mode on ``device``.

    Raises ConfigError (nothing bundled, another stage, invalid config, mismatching weights) or
    InputError (missing or unreadable file).
    """
    if path is None:
        missing = bundled_checkpoint_missing()
        if missing:
            raise ConfigError(missing)
        path = DEFAULT_CHECKPOINT
    flush_denormals()
    payload = load_weights(path, STAGE)
    model = RefineNet(from_dict(RefineConfig, payload["model_config"], f"{path}: model_config"))
    state = {k: v.float() if v.is_floating_point() else v for k, v in payload["model"].items()}
    load_state_strict(model, state, path)
    return model.to(device).eval()


def save_refine_model(path: str | Path, model: RefineNet, meta: Mapping[str, Any] | None = None,
                      half: bool = False) -> Path:
    """Write a weights file of ``model`` (``half``: float16 tensors)."""
    return save_weights(path, weights_payload(STAGE, config_dict(model.cfg), model.state_dict(), meta, half))


FROZEN_SHAPES = 4
"""Input shapes whose traced network :class:`FrozenNet` keeps (the oldest is dropped beyond)."""


class FrozenNet:
    """``model``'s forward for CPU inference: traced once per input shape, then frozen and optimised
    (``torch.jit.freeze`` + ``torch.jit.optimize_for_inference``: convolutions fused with their ReLU
    and additions, oneDNN layouts). It cuts the network's time on a CPU by a quarter (CPU time, one
    thread) to a half (wall clock on a busy machine), and gives the eager outputs within ~1e-5. On other devices it runs the
    model itself. Call as the model: ``net(x, size)``."""

    def __init__(self, model: RefineNet):
        self.model = model
        self._traced: dict[tuple, torch.jit.ScriptModule] = {}

    def __call__(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        if x.device.type != "cpu" or x.requires_grad:
            return self.model(x, size)
        key = (tuple(x.shape), x.dtype, tuple(size))
        if key not in self._traced:
            if len(self._traced) >= FROZEN_SHAPES:
                self._traced.pop(next(iter(self._traced)))
            self._traced[key] = _freeze(self.model, x, size)
        return self._traced[key](x)


class _AtSize(torch.nn.Module):
    """The model's forward at a fixed output size (what tracing needs: tensors in, tensors out)."""

    def __init__(self, model: RefineNet, size: tuple[int, int]):
        super().__init__()
        self.model, self.size = model, size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x, self.size)


_TRACE_LOCK = threading.Lock()
"""One trace at a time: ``torch.jit.trace`` names the traced classes from process-wide state, so two
threads tracing at once (two stereo workers, each with its own matcher) fail its check."""


def _freeze(model: RefineNet, x: torch.Tensor, size: tuple[int, int]) -> torch.jit.ScriptModule:
    with _TRACE_LOCK, torch.no_grad():
        traced = torch.jit.trace(_AtSize(model, size).eval(), torch.zeros_like(x))
        return torch.jit.optimize_for_inference(torch.jit.freeze(traced))


def grey_image(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB → (H, W) float32 grey in [0, 1] with the network's weights
    (:data:`.inputs.GREY`, those of OpenCV's RGB2GRAY): the network's grey input, made in one pass (the
    torch conversion of a strided RGB tensor cost more than all the other input maps)."""
    import cv2

    return cv2.cvtColor(rgb.astype(np.float32), cv2.COLOR_RGB2GRAY) * np.float32(1.0 / UINT8_MAX)


def normal_prior_maps(normal_model, bottom: np.ndarray, fov_deg=None) -> np.ndarray:
    """The normal prior of a model with ``normal_prior``: (3, H, W) float32 heading-aligned normals that
    ``normal_model`` (an :class:`omnivo.nets.normal.model.NormalEstimator`) predicts for the bottom
    image (H, W, 3) uint8 of field of view ``fov_deg`` (None = full sphere)."""
    from omnivo.nets.normal.inference import estimate_normals

    return np.ascontiguousarray(estimate_normals(normal_model, bottom, fov_deg).normals_ha.transpose(2, 0, 1))


def _tensor(a: np.ndarray, device) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a)).to(device)


@torch.inference_mode()
def predict(model: RefineNet, top: np.ndarray, bottom: np.ndarray, disparity: np.ndarray, valid: np.ndarray,
            sigma: np.ndarray, evidence: list[np.ndarray], theta: torch.Tensor, full_sphere: bool,
            net: FrozenNet | None = None, normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Refined disparity (px) and σ (px) of one pair → two (H, W) float32 maps.

    top, bottom: (H, W, 3) uint8; disparity, valid, sigma: (H, W) sgbm maps (σ +inf where invalid);
    evidence: the sgbm evidence maps, (H, W) each; theta: (1, 1, H, 1) row polar angles on the
    model's device; net: the model's :class:`FrozenNet` (None: the eager model); normals: (3, H, W) the
    normal prior (:func:`normal_prior_maps`; models with ``normal_prior`` only).
    """
    device = theta.device
    img = lambda a: _tensor(grey_image(a), device)[None, None]  # noqa: E731
    m = lambda a: _tensor(a, device)[None, None]  # noqa: E731
    sig = np.where(np.isfinite(sigma), sigma, INVALID_SIGMA_PX).astype(np.float32)
    disparity = disparity.astype(np.float32, copy=False)
    if device.type == "cpu":  # the same input, built without torch's per-op overhead
        x = build_inputs_cpu(model.cfg, grey_image(bottom), grey_image(top), disparity, valid.astype(bool), sig,
                             evidence, theta.view(-1).numpy(), normals)
        d, log_sigma = model.refine_inputs(torch.from_numpy(x)[None], m(disparity), full_sphere, net=net)
    else:
        ev = _tensor(np.stack(evidence[:model.cfg.evidence_channels]) if model.cfg.evidence_channels
                     else np.zeros((0,) + disparity.shape, np.float32), device)[None].float()
        prior = None if normals is None else _tensor(normals.astype(np.float32), device)[None]
        d, log_sigma = model.refine(img(bottom), img(top), m(disparity), m(valid.astype(bool)),
                                    m(sig), ev, theta, full_sphere, net=net, normals=prior)
    return d[0, 0].float().cpu().numpy(), torch.exp(log_sigma[0, 0].float()).cpu().numpy()
