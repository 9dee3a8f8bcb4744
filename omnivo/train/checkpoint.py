"""Resumable training checkpoints: an omnivo weights file plus optimizer, scaler and loop state.

``last.pt`` in the run folder is rewritten every ``train.checkpoint_every`` steps and at the end;
``omnivo train --resume`` continues from it.  Because it is also a weights file
(:mod:`omnivo.nets.checkpoint`), the models' loaders read it directly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from omnivo.errors import ConfigError
from omnivo.nets.checkpoint import load_state_strict, load_weights, save_weights, weights_payload

LAST = "last.pt"
"""Resumable checkpoint in the run folder."""
FINAL = "final.pt"
"""Model-only weights of the finished run (what ships)."""


@dataclass
class LoopState:
    """Where the loop stands: optimizer steps done and training wall time so far."""

    step: int = 0
    elapsed_s: float = 0.0


def save_training_checkpoint(path: Path, stage: str, model_config: dict, model: torch.nn.Module,
                             optimizer: torch.optim.Optimizer, scaler: torch.amp.GradScaler,
                             state: LoopState, run_config: dict[str, Any]) -> Path:
    payload = weights_payload(stage, model_config, model.state_dict(), {"run_config": run_config})
    payload.update(optimizer=optimizer.state_dict(), scaler=scaler.state_dict(), loop=asdict(state),
                   rng=torch.get_rng_state())
    return save_weights(path, payload)


def load_training_checkpoint(path: Path, stage: str, model_config: dict, model: torch.nn.Module,
                             optimizer: torch.optim.Optimizer, scaler: torch.amp.GradScaler) -> LoopState:
    """Restore model, optimizer, scaler and RNG from ``path`` → the loop state to continue from.

    ConfigError when the checkpoint's model config differs from the run's (resuming another model).
    """
    payload = load_weights(path, stage)
    if payload["model_config"] != model_config:
        raise ConfigError(f"{path}: the checkpoint's model config differs from the run config's; "
                          "resume with the config it was trained with, or use another --out")
    if "optimizer" not in payload:
        raise ConfigError(f"{path}: weights only, not a resumable training checkpoint")
    load_state_strict(model, payload["model"], path)
    optimizer.load_state_dict(payload["optimizer"])
    scaler.load_state_dict(payload["scaler"])
    torch.set_rng_state(payload["rng"])
    return LoopState(**payload["loop"])
