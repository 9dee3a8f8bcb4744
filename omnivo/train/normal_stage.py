"""Stage 1 (``omnivo train --stage normal``): the heading-aligned normal estimator.

Loss: the squared angular error of the heading-aligned normals over valid pixels (paper,
"Normal Training Stage").  Validation: the pooled angular metrics of
:mod:`omnivo.eval.normal_metrics` on the held-out folders at ``data.eval_size``.
"""

from __future__ import annotations

import time
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from omnivo.errors import ConfigError
from omnivo.eval.normal_metrics import NormalMetricsAccumulator
from omnivo.nets.normal.config import NormalNetConfig, config_dict, normal_config
from omnivo.nets.normal.loss import angular_error, squared_angular_loss
from omnivo.nets.normal.model import NormalEstimator

from .normal_data import NormalEvalDataset, NormalTrainDataset, data_config, find_items


def evaluate_normals(model: NormalEstimator, batches: Iterable[dict[str, torch.Tensor]],
                     device: torch.device) -> dict[str, float]:
    """Pooled normal metrics of ``model`` over batches of :class:`NormalEvalDataset` samples,
    plus ``seconds_per_image`` (network time only).

    Angles between heading-aligned normals equal those between camera-frame normals.
    """
    acc = NormalMetricsAccumulator()
    seconds, images = 0.0, 0
    for batch in batches:
        start = time.perf_counter()
        out = model(batch["image"].to(device), batch["lonlat"].to(device))
        pred = out.normals_ha.float().permute(0, 2, 3, 1).cpu().numpy()
        seconds += time.perf_counter() - start
        images += pred.shape[0]
        gt = batch["normals_ha"].permute(0, 2, 3, 1).numpy()
        acc.add(pred, gt, batch["valid"].numpy())
    return {**acc.result().to_dict(), "seconds_per_image": seconds / max(images, 1)}


@torch.no_grad()
def evaluate_folders(model: NormalEstimator, paths: Sequence[str], eval_size: tuple[int, int],
                     crop_deg: tuple[float, float] | None = None, batch_size: int = 1,
                     progress: bool = False) -> dict[str, float]:
    """Metrics of ``model`` (eval mode, on its device) on the GT folders ``paths`` (pairs/sequences).

    Images are resized to ``eval_size`` (scaled by their FoV), optionally centre-cropped to
    ``crop_deg`` = (lon span, lat span) degrees; the crop keeps its true (lon, lat).
    """
    from torch.utils.data import DataLoader
    from tqdm import tqdm

    dataset = NormalEvalDataset(find_items(paths), eval_size, crop_deg)
    loader = tqdm(DataLoader(dataset, batch_size=batch_size), desc="eval normals", unit="batch",
                  disable=not progress)
    device = next(model.parameters()).device
    return {**evaluate_normals(model.eval(), loader, device), "images": len(dataset)}


class NormalStage:
    """The :class:`omnivo.train.stages.Stage` of the normal estimator."""

    name = "normal"

    def model_config(self, section: Mapping[str, Any], where: str) -> NormalNetConfig:
        return normal_config(section, where)

    def model_config_dict(self, cfg: NormalNetConfig) -> dict[str, Any]:
        return config_dict(cfg)

    def build_model(self, cfg: NormalNetConfig) -> nn.Module:
        return NormalEstimator(cfg)

    def build_datasets(self, section: Mapping[str, Any], seed: int, where: str):
        cfg = data_config(section, where)
        if not cfg.train:
            raise ConfigError(f"{where}.train: no training folders given")
        train = NormalTrainDataset(find_items(cfg.train), cfg.augment, seed)
        val = NormalEvalDataset(find_items(cfg.val), cfg.eval_size) if cfg.val else None
        return train, val

    def trainable_parameters(self, model: nn.Module):
        return [p for p in model.parameters() if p.requires_grad]

    def loss(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        out = model(batch["image"], batch["lonlat"])
        loss = squared_angular_loss(out.normals_ha, batch["normals_ha"], batch["valid"])
        with torch.no_grad():
            err = angular_error(out.normals_ha.float(), batch["normals_ha"])[batch["valid"]]
            mean_deg = float(np.degrees(err.mean().item())) if err.numel() else float("nan")
        return loss, {"mean_deg": mean_deg}

    def evaluate(self, model: nn.Module, loader, device: torch.device) -> dict[str, float]:
        return evaluate_normals(model, loader, device)


STAGE = NormalStage()
