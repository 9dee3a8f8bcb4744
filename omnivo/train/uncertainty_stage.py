"""Stage 3 (``omnivo train --stage uncertainty``): the uncertainty ConvGRU, everything else frozen.

Loss (paper, "Uncertainty Training Stage"): Σ_k γ^(K−k)·(|d_k − d̄| / σ_k + log σ_k), σ_k = exp(u_k),
on the stage-2 loss's pixels (:mod:`omnivo.nets.stereo.loss`).  The ``model`` section names the
stage-2 checkpoint only (``stage2_checkpoint``: its ``final.pt``): the network config and all
weights come from it, and every parameter outside ``model.uncertainty`` (the uncertainty ConvGRU
branch: motion encoder, GRUs, log-σ head and its upsampling mask head) gets ``requires_grad=False``.
The result is the complete model (checkpoint stage ``uncertainty``), what ``--stereo hos`` loads.
Validation: the stage-2 figures plus the uncertainty's AUSE and sparsification.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import nn

from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import load_state_strict, load_weights
from omnivo.config import from_dict
from omnivo.nets.stereo.config import HOmniStereoConfig, stored_stereo_config
from omnivo.nets.stereo.inference import STAGE_DISPARITY, STAGE_UNCERTAINTY
from omnivo.nets.stereo.loss import loss_mask, masked_mean, uncertainty_loss
from omnivo.nets.stereo.model import HOmniStereo

from .disparity_stage import DisparityStage, evaluate_batches, freeze, unwrap


@dataclass
class UncertaintySection:
    """The ``model`` section of a stage-3 run config."""

    stage2_checkpoint: str = ""
    """The stage-2 (``--stage disparity``) weights to start from; required."""


@dataclass
class UncertaintyModelConfig:
    net: HOmniStereoConfig
    stage2_checkpoint: Path


class UncertaintyStage(DisparityStage):
    """The :class:`omnivo.train.stages.Stage` of the uncertainty branch (stage 3).

    Same network, data and trainable-parameter rule as stage 2; its own config, freezing and loss.
    """

    name = STAGE_UNCERTAINTY

    def model_config(self, section: Mapping[str, Any], where: str) -> UncertaintyModelConfig:
        s = from_dict(UncertaintySection, section, where)
        if not s.stage2_checkpoint:
            raise ConfigError(f"{where}.stage2_checkpoint: required (the final.pt of 'omnivo train --stage disparity')")
        path = Path(s.stage2_checkpoint)
        payload = load_weights(path, STAGE_DISPARITY)
        return UncertaintyModelConfig(stored_stereo_config(payload["model_config"], f"{path}: model_config"), path)

    def build_model(self, cfg: UncertaintyModelConfig) -> nn.Module:
        model = HOmniStereo(cfg.net)
        load_state_strict(model, load_weights(cfg.stage2_checkpoint, STAGE_DISPARITY)["model"], cfg.stage2_checkpoint)
        freeze(model)
        for p in model.uncertainty.parameters():
            p.requires_grad_(True)
        return model

    def loss(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        out = model(batch["top"], batch["bottom"], batch["lonlat"], uncertainty=True)
        gt = batch["disparity"]
        mask = loss_mask(gt, batch["valid"], unwrap(model).cfg.max_disparity)
        disparities = [d for d, _ in out.iterations]
        loss = uncertainty_loss(disparities, [u for _, u in out.iterations], gt, mask)
        with torch.no_grad():
            d, u = out.iterations[-1]
            logs = {"epe": float(masked_mean((d.float() - gt).abs(), mask)),
                    "mean_sigma": float(masked_mean(torch.exp(u.float()), mask))}
        return loss, logs

    def evaluate(self, model: nn.Module, loader, device: torch.device) -> dict[str, float]:
        return evaluate_batches(model, loader, device, uncertainty=True)


STAGE = UncertaintyStage()
