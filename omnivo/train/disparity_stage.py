"""Stage 2 (``omnivo train --stage disparity``): the H-OmniStereo matching network, prior frozen.

Loss (paper, "Disparity Training Stage"): smooth L1 on the initial soft-argmin disparity plus
Σ_k γ^(K−k)·|d_k − d̄| over the refinement iterations, γ = 0.9, on valid pixels with a ground
truth below the network's ``max_disparity`` (:mod:`omnivo.nets.stereo.loss`).

The ``model`` section is the network's (:func:`omnivo.nets.stereo.stereo_config`) plus
``prior_checkpoint``: the trained normal estimator whose weights (and config) become the frozen
prior (default the bundled ``omnivo/nets/weights/normal_tiny.pt``; not needed with
``use_prior: false``).  The prior and the (stage-3) uncertainty branch get ``requires_grad=False``;
the checkpoint holds the whole network, prior included.  Validation: disparity figures of
:mod:`omnivo.eval.stereo_metrics` on the held-out folders' whole images (overall and, prefixed
``lowtex_``, on low-texture pixels), the initial disparity's MAE and the network time per pair.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import torch
from torch import nn

from omnivo.errors import ConfigError
from omnivo.eval.stereo_metrics import aggregate, low_texture_mask, pair_metrics
from omnivo.nets.checkpoint import load_state_strict, load_weights
from omnivo.nets.normal.config import config_dict as normal_config_dict
from omnivo.nets.normal.config import normal_config, stored_normal_config
from omnivo.nets.normal.inference import DEFAULT_CHECKPOINT as NORMAL_CHECKPOINT
from omnivo.nets.normal.inference import STAGE as NORMAL_STAGE
from omnivo.nets.runtime import UINT8_MAX
from omnivo.nets.stereo.config import HOmniStereoConfig, config_dict, stereo_config
from omnivo.nets.stereo.inference import STAGE_DISPARITY
from omnivo.nets.stereo.loss import disparity_loss, loss_mask, masked_mean
from omnivo.nets.stereo.model import HOmniStereo

from .stereo_data import build_stereo_datasets

PRIOR_KEY = "prior_checkpoint"
LOW_TEXTURE_PREFIX = "lowtex_"
BAD_PIXEL_PX = 1.0


@dataclass
class DisparityModelConfig:
    """Stage-2 model: the network config (its prior taken from the prior checkpoint) and that file."""

    net: HOmniStereoConfig
    prior_checkpoint: Path | None
    """Normal estimator weights loaded into the frozen prior (None without a prior)."""


def unwrap(model: nn.Module) -> HOmniStereo:
    """The network inside a DDP wrapper (or the model itself)."""
    return getattr(model, "module", model)


def freeze(module: nn.Module | None) -> None:
    for p in ([] if module is None else module.parameters()):
        p.requires_grad_(False)


def images_uint8(batch_images: torch.Tensor) -> np.ndarray:
    """(B, 3, H, W) float in [0, 1] → (B, H, W, 3) uint8."""
    scaled = batch_images.permute(0, 2, 3, 1).float().cpu().numpy() * UINT8_MAX + 0.5
    return scaled.clip(0, UINT8_MAX).astype(np.uint8)


def evaluate_batches(model: HOmniStereo, batches: Iterable[dict[str, torch.Tensor]], device: torch.device,
                     uncertainty: bool = False) -> dict[str, float]:
    """Pooled stereo figures of ``model`` (eval mode) over batches of whole held-out images.

    Disparity figures of the last iteration (:func:`omnivo.eval.stereo_metrics.pair_metrics`, each
    image weighs the same), ``init_mae`` of the soft-argmin disparity, ``seconds_per_pair`` (network
    only); with ``uncertainty`` also ``ause`` and ``sparsification_half`` of σ.
    """
    overall, low, init = [], [], []
    seconds, pairs = 0.0, 0
    for batch in batches:
        start = time.perf_counter()
        out = model(batch["top"].to(device), batch["bottom"].to(device), batch["lonlat"].to(device),
                    all_iterations=False, uncertainty=uncertainty)
        disp, log_sigma = out.iterations[-1]
        disp = disp[:, 0].float().cpu().numpy()
        sigma = torch.exp(log_sigma[:, 0].float()).cpu().numpy() if uncertainty else None
        seconds += time.perf_counter() - start
        gt = torch.where(batch["valid"], batch["disparity"], torch.zeros_like(batch["disparity"]))[:, 0].numpy()
        init_disp = out.init_disparity[:, 0].float().cpu().numpy()
        for i, bottom in enumerate(images_uint8(batch["bottom"])):
            valid = np.isfinite(disp[i]) & (disp[i] > 0)  # as the backend's StereoResult
            unc = None if sigma is None else sigma[i]
            overall.append(pair_metrics(disp[i], valid, gt[i], uncertainty=unc))
            low.append(pair_metrics(disp[i], valid, gt[i], uncertainty=unc, subset=low_texture_mask(bottom)))
            init.append({"mae": pair_metrics(init_disp[i], valid, gt[i]).get("mae", float("nan"))})
            pairs += 1
    metrics = aggregate(overall)
    metrics.update({LOW_TEXTURE_PREFIX + k: v for k, v in aggregate(low).items()})
    metrics["init_mae"] = aggregate(init)["mae"]
    metrics["seconds_per_pair"] = seconds / max(pairs, 1)
    return metrics


def training_figures(disparity: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> dict[str, float]:
    """Scalars logged per step: end-point error and share of errors ≥ 1 px of the last iteration."""
    with torch.no_grad():
        err = (disparity.float() - gt).abs()
        return {"epe": float(masked_mean(err, mask)), "bp1": float(masked_mean((err >= BAD_PIXEL_PX).float(), mask))}


def prior_section(given: Mapping[str, Any] | None, path: Path, where: str) -> dict[str, Any]:
    """The prior config of the checkpoint ``path``; ConfigError if an explicitly given one differs."""
    payload = load_weights(path, NORMAL_STAGE)
    prior = normal_config_dict(stored_normal_config(payload["model_config"], f"{path}: model_config"))
    if given is not None and normal_config(given, f"{where}.prior") != normal_config(prior):
        raise ConfigError(f"{where}.prior: differs from the config of {PRIOR_KEY} {path} "
                          "(the prior's config comes from its checkpoint; drop model.prior)")
    return prior


class DisparityStage:
    """The :class:`omnivo.train.stages.Stage` of the matching network (stage 2)."""

    name = STAGE_DISPARITY

    def model_config(self, section: Mapping[str, Any], where: str) -> DisparityModelConfig:
        section = dict(section or {})
        given_path = section.pop(PRIOR_KEY, None)
        net = stereo_config(section, where)
        if not net.use_prior:
            return DisparityModelConfig(net, None)
        path = Path(given_path) if given_path else NORMAL_CHECKPOINT
        if not path.is_file():
            raise ConfigError(f"{where}.{PRIOR_KEY}: {path} not found; stage 2 needs the trained normal prior "
                              "(tools/train_normal_tiny.sh), or model.use_prior: false for the side CNN alone")
        net = replace(net, prior=prior_section(section.get("prior"), path, where))
        return DisparityModelConfig(net, path)

    def model_config_dict(self, cfg: DisparityModelConfig) -> dict[str, Any]:
        return config_dict(cfg.net)

    def build_model(self, cfg: DisparityModelConfig) -> nn.Module:
        model = HOmniStereo(cfg.net)
        if cfg.prior_checkpoint is not None:
            load_state_strict(model.prior, load_weights(cfg.prior_checkpoint, NORMAL_STAGE)["model"],
                              cfg.prior_checkpoint)
        freeze(model.prior)
        freeze(model.uncertainty)
        return model

    def build_datasets(self, section: Mapping[str, Any], seed: int, where: str):
        return build_stereo_datasets(section, seed, where)

    def trainable_parameters(self, model: nn.Module):
        return [p for p in model.parameters() if p.requires_grad]

    def loss(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        out = model(batch["top"], batch["bottom"], batch["lonlat"], uncertainty=False)
        gt = batch["disparity"]
        mask = loss_mask(gt, batch["valid"], unwrap(model).cfg.max_disparity)
        loss, parts = disparity_loss(out.init_disparity, [d for d, _ in out.iterations], gt, mask)
        logs = {k: float(v) for k, v in parts.items()}
        return loss, {**logs, **training_figures(out.iterations[-1][0], gt, mask)}

    def evaluate(self, model: nn.Module, loader, device: torch.device) -> dict[str, float]:
        return evaluate_batches(model, loader, device)


STAGE = DisparityStage()
