"""``omnivo train --stage refine``: the sgbm refinement network (issue 19, :mod:`omnivo.nets.refine`).

Loss: the Laplace negative log-likelihood |d − d_gt| / σ + log σ of the refined disparity over the
GT pixels (σ is then the expected absolute error: calibrated), plus ``l1_weight`` × the plain
|d − d_gt| (keeps the residual learning where σ is still large). Data: the rolling pool of
:mod:`omnivo.train.refine_data` (fresh pairs keep arriving from ``tools/refine_pool.py``).
Validation: the figures of :mod:`omnivo.eval.stereo_metrics` of the refined result and, for
reference, of sgbm itself on the held-out pools (whole images).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import torch
from torch import nn

from omnivo.config import from_dict
from omnivo.errors import ConfigError
from omnivo.eval import stereo_metrics as sm
from omnivo.nets.refine.config import RefineConfig, config_dict, refine_config
from omnivo.nets.refine.model import RefineNet

from .refine_data import HeldOut, RefinePool

EVAL_FIGURES = ("mae", "bp1", "bp2", "d1", "ause")
"""Held-out figures logged for the refined result and for sgbm."""


@dataclass
class RefineDataConfig:
    """The ``data`` section of a refine run."""

    pool: str = ""
    """The training pool folder (``tools/refine_pool.py``)."""
    val: list[str] = field(default_factory=list)
    """Held-out pool folders (``tools/refine_pool.py --from-pairs``)."""
    max_val_pairs: int | None = None
    samples_per_epoch: int = 256
    """Random crops per epoch (the pool is re-listed every epoch)."""
    crop_width: int | None = 256
    """Full-height crops of this many columns (None = whole images)."""
    l1_weight: float = 0.2
    """Weight of the plain L1 term beside the Laplace NLL."""


def data_config(section: Mapping[str, Any] | None, where: str) -> RefineDataConfig:
    cfg = from_dict(RefineDataConfig, section, where)
    if not cfg.pool:
        raise ConfigError(f"{where}.pool: no training pool given")
    if cfg.samples_per_epoch < 1:
        raise ConfigError(f"{where}.samples_per_epoch: must be ≥ 1")
    if cfg.crop_width is not None and (cfg.crop_width < 8 or cfg.crop_width % 8):
        raise ConfigError(f"{where}.crop_width: must be a multiple of 8")
    if cfg.l1_weight < 0:
        raise ConfigError(f"{where}.l1_weight: must be ≥ 0")
    return cfg


def refine_batch(model: RefineNet, batch: dict[str, torch.Tensor], full_sphere: bool = False
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """(refined disparity, log σ) of a batch of pool samples (crops: no seam wrap; whole 360° images:
    ``full_sphere``)."""
    return model.refine(batch["bottom"], batch["top"], batch["disparity"], batch["valid"], batch["sigma"],
                        batch["evidence"], batch["theta"], full_sphere, normals=batch.get("normals"))


def laplace_nll(disparity: torch.Tensor, log_sigma: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean Laplace NLL, mean |error|) over the pixels with GT (gt > 0)."""
    mask = gt > 0
    err = (disparity - gt).abs()[mask]
    ls = log_sigma[mask]
    if err.numel() == 0:
        zero = disparity.sum() * 0.0
        return zero, zero
    return (err * torch.exp(-ls) + ls).mean(), err.mean()


class RefineStage:
    """The :class:`omnivo.train.stages.Stage` of the refinement network."""

    name = "refine"

    def __init__(self):
        self.l1_weight = RefineDataConfig.l1_weight

    def model_config(self, section: Mapping[str, Any], where: str) -> RefineConfig:
        return refine_config(section, where)

    def model_config_dict(self, cfg: RefineConfig) -> dict[str, Any]:
        return config_dict(cfg)

    def build_model(self, cfg: RefineConfig) -> nn.Module:
        return RefineNet(cfg)

    def build_datasets(self, section: Mapping[str, Any], seed: int, where: str):
        cfg = data_config(section, where)
        self.l1_weight = cfg.l1_weight
        train = RefinePool(cfg.pool, cfg.samples_per_epoch, cfg.crop_width, seed)
        return train, (HeldOut(cfg.val, cfg.max_val_pairs) if cfg.val else None)

    def trainable_parameters(self, model: nn.Module):
        return [p for p in model.parameters() if p.requires_grad]

    def loss(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        disparity, log_sigma = refine_batch(model, batch)
        nll, l1 = laplace_nll(disparity, log_sigma, batch["gt_disparity"])
        with torch.no_grad():
            _, sgbm_l1 = laplace_nll(batch["disparity"], torch.zeros_like(log_sigma), batch["gt_disparity"])
        return nll + self.l1_weight * l1, {"nll": float(nll.detach()), "mae": float(l1.detach()), "sgbm_mae": float(sgbm_l1)}

    def evaluate(self, model: nn.Module, loader, device: torch.device) -> dict[str, float]:
        return evaluate_refine(model, loader, device)


def evaluate_refine(model: RefineNet, loader, device: torch.device) -> dict[str, float]:
    """Held-out figures (:data:`EVAL_FIGURES`, images weighted equally) of the refined result
    (``refine_*``) and of sgbm (``sgbm_*``), and the network seconds per image."""
    refined, base = [], []
    seconds = 0.0
    for batch in loader:
        batch = {k: v.to(device) for k, v in batch.items()}
        start = time.perf_counter()
        disparity, log_sigma = refine_batch(model, batch, full_sphere=True)
        seconds += time.perf_counter() - start
        for i in range(disparity.shape[0]):
            gt = batch["gt_disparity"][i, 0].float().cpu().numpy()
            d = np.maximum(disparity[i, 0].float().cpu().numpy(), 0.0)
            u = torch.exp(log_sigma[i, 0]).float().cpu().numpy()
            refined.append(sm.pair_metrics(d, d > 0, gt, uncertainty=u))
            sv = batch["valid"][i, 0].cpu().numpy()
            base.append(sm.pair_metrics(batch["disparity"][i, 0].cpu().numpy(), sv, gt,
                                        uncertainty=np.where(sv, batch["sigma"][i, 0].cpu().numpy(), np.inf)))
    out = {}
    for prefix, rows in (("refine", refined), ("sgbm", base)):
        agg = sm.aggregate(rows)
        out.update({f"{prefix}_{k}": agg[k] for k in EVAL_FIGURES if k in agg})
    out["seconds_per_image"] = seconds / max(len(refined), 1)
    return out


STAGE = RefineStage()
