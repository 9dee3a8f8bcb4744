"""The training loop shared by all stages (``omnivo train``).

AdamW (no decay on biases and norms), warm-up + cosine / one-cycle schedule, gradient clipping,
mixed precision on an accelerator only (the device is picked at run time), resumable
checkpoints, tqdm progress, CSV/JSON logs, fixed seeds, multi-worker loading with a resumable
DistributedSampler, and torch DDP when launched by ``torchrun``.  The run folder receives
``last.pt`` (resumable), ``final.pt`` (weights + metrics), the logs and the model card.
"""

from __future__ import annotations

import contextlib
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import save_weights, weights_payload
from omnivo.nets.runtime import flush_denormals
from omnivo.config import to_dict

from .checkpoint import FINAL, LAST, LoopState, load_training_checkpoint, save_training_checkpoint
from .config import LoopConfig, OptimConfig, RunConfig
from .distributed import DistContext, barrier, init_distributed, mean_across, shutdown
from .logs import RunLogger
from .model_card import CARD_NAME, hardware_info, write_model_card
from .sampler import ResumableDistributedSampler
from .schedule import lr_factor
from .stages import Stage, get_stage

SECONDS_PER_MINUTE = 60.0


@dataclass
class TrainResult:
    """What a finished run produced."""

    out_dir: Path
    steps: int
    wall_s: float
    train_loss: float
    metrics: dict[str, float] = field(default_factory=dict)
    weights: Path | None = None
    card: Path | None = None
    model: torch.nn.Module | None = None
    """The trained model (unwrapped, on the training device)."""
    finished: bool = True
    """False when the run stopped at ``stop_at`` before the end (resume it to finish)."""


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def make_optimizer(params: list[torch.nn.Parameter], cfg: OptimConfig) -> torch.optim.AdamW:
    """AdamW with weight decay on matrices/kernels only (not on biases and norm parameters)."""
    decay = [p for p in params if p.ndim > 1]
    rest = [p for p in params if p.ndim <= 1]
    groups = [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": rest, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas)


def autocast_context(device: torch.device, cfg: LoopConfig):
    """Mixed precision on accelerators when ``train.amp``; a no-op context on CPU."""
    if not cfg.amp or device.type == "cpu":
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=getattr(torch, cfg.amp_dtype))


def _worker_init(_worker_id: int) -> None:
    import cv2

    cv2.setNumThreads(1)


def _to_device(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    """Tensors to ``device``; other values (e.g. collated names) as they are."""
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def _batches(loader: DataLoader, sampler: ResumableDistributedSampler, start_step: int,
             per_epoch: int, batch_size: int) -> Iterator[dict[str, torch.Tensor]]:
    """Endless batches starting at global step ``start_step`` (epochs roll over).

    The dataset's ``set_epoch`` (if any) is called before each epoch's iterator is made, so
    DataLoader workers (not persistent) receive the epoch with their copy of the dataset.
    """
    epoch, offset = divmod(start_step, per_epoch)
    while True:
        sampler.set_epoch(epoch)
        sampler.set_start(offset * batch_size)
        if hasattr(loader.dataset, "set_epoch"):
            loader.dataset.set_epoch(epoch)
        yield from loader
        epoch, offset = epoch + 1, 0


class _Run:
    """State of one training run in one process (a class so the loop's pieces stay short)."""

    def __init__(self, cfg: RunConfig, out_dir: Path, ctx: DistContext, where: str):
        self.cfg, self.out, self.ctx = cfg, out_dir, ctx
        if cfg.train.threads:
            torch.set_num_threads(cfg.train.threads)
        self.stage: Stage = get_stage(cfg.stage)
        self.model_cfg = self.stage.model_config(cfg.model, f"{where}.model")
        self.model_cfg_dict = self.stage.model_config_dict(self.model_cfg)
        self.train_ds, self.val_ds = self.stage.build_datasets(cfg.data, cfg.train.seed, f"{where}.data")
        seed_everything(cfg.train.seed)
        self.model = self.stage.build_model(self.model_cfg).to(ctx.device)
        self.params = [p for p in self.stage.trainable_parameters(self.model)]
        self.optimizer = make_optimizer(self.params, cfg.optim)
        scaling = cfg.train.amp and cfg.train.amp_dtype == "float16" and ctx.device.type != "cpu"
        self.scaler = torch.amp.GradScaler(ctx.device.type, enabled=scaling)
        self.state = LoopState()
        self.logger = RunLogger(out_dir) if ctx.is_main else None
        self.sampler = ResumableDistributedSampler(self.train_ds, ctx.world_size, ctx.rank, cfg.train.seed)
        self.per_epoch = self.sampler.num_samples // cfg.train.batch_size
        if self.per_epoch < 1:
            raise ConfigError(f"{where}.train.batch_size {cfg.train.batch_size}: larger than the "
                              f"{self.sampler.num_samples} training samples per process")

    # -- pieces ---------------------------------------------------------------------------------
    def loader(self, dataset, sampler=None, batch_size=None) -> DataLoader:
        t = self.cfg.train
        return DataLoader(dataset, batch_size=batch_size or t.batch_size, sampler=sampler,
                          num_workers=t.num_workers, drop_last=sampler is not None,
                          pin_memory=self.ctx.device.type != "cpu", worker_init_fn=_worker_init,
                          persistent_workers=False)

    def progress(self) -> float:
        p = self.state.step / self.cfg.train.steps
        budget = self.cfg.train.time_budget_min
        if budget:
            p = max(p, self.state.elapsed_s / (budget * SECONDS_PER_MINUTE))
        return min(p, 1.0)

    def save_last(self) -> None:
        if self.ctx.is_main:
            save_training_checkpoint(self.out / LAST, self.stage.name, self.model_cfg_dict, self.model,
                                     self.optimizer, self.scaler, self.state, to_dict(self.cfg))
        barrier(self.ctx)

    def resume(self) -> None:
        path = self.out / LAST
        if not path.is_file():
            raise ConfigError(f"--resume: {path} does not exist (nothing to resume in {self.out})")
        self.state = load_training_checkpoint(path, self.stage.name, self.model_cfg_dict, self.model,
                                              self.optimizer, self.scaler)

    def evaluate(self) -> dict[str, float]:
        """Validation on the main process (the others wait); {} without a validation set."""
        metrics: dict[str, float] = {}
        if self.ctx.is_main and self.val_ds is not None:
            self.model.eval()
            loader = self.loader(self.val_ds, batch_size=self.cfg.train.eval_batch_size)
            with torch.no_grad(), autocast_context(self.ctx.device, self.cfg.train):
                metrics = self.stage.evaluate(self.model, loader, self.ctx.device)
            self.model.train()
            self.logger.log_eval(self.state.step, metrics)
        barrier(self.ctx)
        return metrics

    def step(self, net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        o, t = self.cfg.optim, self.cfg.train
        lr = o.lr * lr_factor(o, self.state.step, self.progress(), t.steps)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        with autocast_context(self.ctx.device, t):
            loss, logs = self.stage.loss(net, _to_device(batch, self.ctx.device))
        self.scaler.scale(loss).backward()
        self.scaler.unscale_(self.optimizer)
        gnorm = torch.nn.utils.clip_grad_norm_(self.params, o.grad_clip if o.grad_clip > 0 else math.inf)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.optimizer.zero_grad(set_to_none=True)
        return {"loss": float(loss.detach()), "lr": lr, "grad_norm": float(gnorm), **logs}

    def _log_row(self, window: list[dict[str, float]], seconds: float) -> dict[str, float]:
        """Means of the window's step records (over processes too), written to the logs."""
        t, ctx = self.cfg.train, self.ctx
        means = mean_across(ctx, {k: float(np.mean([w[k] for w in window])) for k in window[0]})
        row = {"step": self.state.step, "epoch": self.state.step // self.per_epoch, **means,
               "samples_per_s": len(window) * t.batch_size * ctx.world_size / max(seconds, 1e-9),
               "elapsed_s": self.state.elapsed_s}
        if self.logger:
            self.logger.log_train(row)
        return row

    # -- the loop -------------------------------------------------------------------------------
    def fit(self, progress_bar: bool, stop_at: int | None = None) -> float:
        from tqdm import tqdm

        t = self.cfg.train
        ctx = self.ctx
        net = self.model
        if ctx.distributed:
            ids = None if ctx.device.type == "cpu" else [ctx.device.index]
            net = DistributedDataParallel(self.model, device_ids=ids)
        batches = _batches(self.loader(self.train_ds, self.sampler), self.sampler, self.state.step,
                           self.per_epoch, t.batch_size)
        bar = tqdm(total=t.steps, initial=self.state.step, unit="step", desc=f"train {self.stage.name}",
                   disable=not (progress_bar and ctx.is_main))
        window: list[dict[str, float]] = []
        start = time.monotonic() - self.state.elapsed_s
        window_start = self.state.elapsed_s
        last_loss = math.nan
        self.model.train()
        while self.state.step < t.steps and self.progress() < 1.0 and self.state.step != stop_at:
            window.append(self.step(net, next(batches)))
            self.state.step += 1
            self.state.elapsed_s = time.monotonic() - start
            bar.update(1)
            done = self.state.step >= t.steps or self.progress() >= 1.0 or self.state.step == stop_at
            if self.state.step % t.log_every == 0 or done:
                row = self._log_row(window, self.state.elapsed_s - window_start)
                last_loss, window, window_start = row["loss"], [], self.state.elapsed_s
                bar.set_postfix(loss=f"{last_loss:.4f}", lr=f"{row['lr']:.2e}")
            if t.checkpoint_every and self.state.step % t.checkpoint_every == 0 and not done:
                self.save_last()
            if t.eval_every and self.state.step % t.eval_every == 0 and not done:
                self.evaluate()
        bar.close()
        return last_loss


def _finish(run: _Run, train_loss: float) -> TrainResult:
    """Final checkpoint, validation, weights file and model card."""
    run.save_last()
    metrics = run.evaluate()
    result = TrainResult(run.out, run.state.step, run.state.elapsed_s, train_loss, metrics, model=run.model)
    if run.ctx.is_main:
        n_params = sum(p.numel() for p in run.model.parameters())
        meta = {"steps": run.state.step, "wall_s": run.state.elapsed_s, "train_loss": train_loss,
                "val_metrics": metrics, "seed": run.cfg.train.seed, "data": run.cfg.data, "notes": run.cfg.notes}
        result.weights = save_weights(run.out / FINAL, weights_payload(
            run.stage.name, run.model_cfg_dict, run.model.state_dict(), meta))
        result.card = write_model_card(run.out / CARD_NAME, {
            "title": f"{run.stage.name} stage ({run.out.name})",
            "model": {"stage": run.stage.name, "parameters": n_params,
                      "weights": FINAL, "weights_mb": result.weights.stat().st_size / 1e6,
                      "config": run.model_cfg_dict},
            "data": {**run.cfg.data, "notes": run.cfg.notes},
            "training": {"seed": run.cfg.train.seed, "steps": run.state.step, "steps_planned": run.cfg.train.steps,
                         "time_budget_min": run.cfg.train.time_budget_min,
                         "wall_min": run.state.elapsed_s / SECONDS_PER_MINUTE,
                         "batch_size_per_process": run.cfg.train.batch_size, "optim": to_dict(run.cfg.optim),
                         "final_train_loss": train_loss},
            "hardware": hardware_info(run.ctx.device, run.ctx.world_size),
            "validation (held-out)": metrics,
        })
    return result


def train(cfg: RunConfig, out_dir: str | Path, *, resume: bool = False, progress: bool = True,
          stop_at: int | None = None, where: str = "config") -> TrainResult:
    """Run (or, with ``resume``, continue) the training described by ``cfg`` into ``out_dir``.

    ``stop_at``: stop (with a resumable checkpoint, no validation) when the global step reaches
    it; the schedule still spans ``train.steps``, so a run can be done in slices.
    Under ``torchrun`` every process calls this; only the main process writes files.
    Raises ConfigError for an invalid config or an impossible resume.
    """
    out = Path(out_dir)
    flush_denormals()
    ctx = init_distributed(cfg.train.device)
    try:
        if ctx.is_main:
            out.mkdir(parents=True, exist_ok=True)
        barrier(ctx)
        run = _Run(cfg, out, ctx, where)
        if resume:
            run.resume()
        loss = run.fit(progress, stop_at)
        if stop_at is not None and run.state.step == stop_at < cfg.train.steps:
            run.save_last()
            return TrainResult(out, run.state.step, run.state.elapsed_s, loss, model=run.model, finished=False)
        return _finish(run, loss)
    finally:
        shutdown(ctx)
