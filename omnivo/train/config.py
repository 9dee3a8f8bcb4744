"""Run config of ``omnivo train`` (all stages): a YAML file with these sections::

    stage: normal            # normal | disparity | uncertainty (must match --stage)
    model: {preset: tiny}    # the stage's model config (validated by the stage)
    data: {train: [...], val: [...]}   # the stage's data config (validated by the stage)
    optim: {lr: 4.0e-4, schedule: cosine, warmup_steps: 200}
    train: {steps: 6000, batch_size: 8, seed: 0}
    notes: "how the data were made"    # copied into the model card

Unknown keys raise :class:`~omnivo.errors.ConfigError` naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping

from omnivo.config import from_dict, load_yaml, merge


@dataclass
class OptimConfig:
    """AdamW and the learning-rate schedule."""

    lr: float = 4e-4
    """Peak learning rate (the batch is per process; DDP averages gradients)."""
    weight_decay: float = 0.05
    """Decoupled weight decay on weights (not on biases and norm parameters)."""
    betas: tuple[float, float] = (0.9, 0.999)
    grad_clip: float = 1.0
    """Maximum global gradient norm; 0 = no clipping."""
    schedule: Literal["cosine", "onecycle", "constant"] = "cosine"
    """``cosine``: linear warm-up then cosine decay; ``onecycle``: cosine warm-up from
    lr / ONECYCLE_START_DIV then cosine decay; ``constant``: linear warm-up then constant."""
    warmup_steps: int = 200
    final_lr_ratio: float = 0.01
    """Learning rate at the end of the decay, relative to ``lr``."""


@dataclass
class LoopConfig:
    """The ``train`` section: loop length, batches, devices, logging and checkpoints."""

    steps: int = 1000
    """Optimizer steps of the whole run (the schedule spans them)."""
    batch_size: int = 8
    """Samples per step and process."""
    num_workers: int = 2
    """DataLoader worker processes (0 = load in the main process)."""
    seed: int = 0
    """Seeds the model initialisation, the data order and the augmentation."""
    device: str = "auto"
    """``auto`` (the accelerator torch finds, else CPU), or a torch device string."""
    amp: bool = True
    """Mixed precision on an accelerator (never on CPU)."""
    amp_dtype: Literal["bfloat16", "float16"] = "bfloat16"
    """Autocast dtype; float16 also enables gradient scaling."""
    threads: int = 0
    """torch intra-op threads per process (0 = torch's default)."""
    log_every: int = 10
    """Steps between rows of the training log."""
    checkpoint_every: int = 500
    """Steps between resumable checkpoints (last.pt); one is always written at the end."""
    eval_every: int = 0
    """Steps between validations (0 = only at the end)."""
    eval_batch_size: int = 2
    time_budget_min: float | None = None
    """Wall-clock budget (minutes): the schedule follows max(step / steps, time / budget) and the run
    stops when either reaches 1, so a run fits a fixed time slot with a fully decayed learning
    rate.  Resume stays exact only without a budget (the time progress is not reproducible)."""


@dataclass
class RunConfig:
    """A whole ``omnivo train`` run."""

    stage: str = "normal"
    model: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    optim: OptimConfig = field(default_factory=OptimConfig)
    train: LoopConfig = field(default_factory=LoopConfig)
    notes: str = ""
    """Free text for the model card (e.g. the commands that generated the data)."""


def run_config(data: Mapping[str, Any] | None = None, where: str = "config") -> RunConfig:
    """Mapping → :class:`RunConfig` (ConfigError for unknown keys or wrong types)."""
    return from_dict(RunConfig, data, where)


def load_run_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> RunConfig:
    """Read a run config YAML file, with ``overrides`` (nested mapping) merged over it."""
    return run_config(merge(load_yaml(path), overrides), str(path))
