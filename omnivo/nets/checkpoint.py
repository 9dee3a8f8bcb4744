"""Weights files of the learned models: the state dict together with the full model config.

A file is a ``torch.save`` mapping (loaded with ``weights_only=True``)::

    {"format": "omnivo-weights", "version": 1, "stage": "normal",
     "model_config": {...full config...}, "model": state_dict, "meta": {...}}

Training checkpoints (:mod:`omnivo.train.checkpoint`) hold the same keys plus the optimizer and
loop state, so both load here.  The config is stored in full (not as a preset name) so that a
file stays loadable when presets change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from omnivo.errors import ConfigError, InputError

FORMAT = "omnivo-weights"
VERSION = 1
REQUIRED_KEYS = ("format", "stage", "model_config", "model")
MAX_LISTED = 4
"""Mismatching parameter names listed in an error message."""


def weights_payload(stage: str, model_config: Mapping[str, Any], state_dict: Mapping[str, Any],
                    meta: Mapping[str, Any] | None = None, half: bool = False) -> dict[str, Any]:
    """The mapping stored in a weights file (``half``: floating tensors stored as float16)."""
    sd = {k: (v.half() if half and v.is_floating_point() else v).detach().cpu().clone()
          for k, v in state_dict.items()}
    return {"format": FORMAT, "version": VERSION, "stage": stage, "model_config": dict(model_config),
            "model": sd, "meta": dict(meta or {})}


def save_weights(path: str | Path, payload: Mapping[str, Any]) -> Path:
    """Write a payload atomically (temporary file, then rename)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(dict(payload), tmp)
    tmp.replace(path)
    return path


def load_weights(path: str | Path, stage: str) -> dict[str, Any]:
    """Read a weights file or training checkpoint of ``stage``.

    Raises InputError when the file is missing or unreadable, ConfigError when it is not an omnivo
    weights file or belongs to another stage.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for corrupt files
        raise InputError(f"{path}: cannot read checkpoint ({str(e).splitlines()[0]})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT \
            or any(k not in payload for k in REQUIRED_KEYS):
        raise ConfigError(f"{path}: not an omnivo weights file (expected keys {list(REQUIRED_KEYS)})")
    if payload["stage"] != stage:
        raise ConfigError(f"{path}: checkpoint of stage '{payload['stage']}', expected '{stage}'")
    return payload


def load_state_strict(model, state_dict: Mapping[str, Any], path: str | Path) -> None:
    """``model.load_state_dict`` that reports a mismatch as a ConfigError naming the file."""
    own = model.state_dict()
    missing = [k for k in own if k not in state_dict]
    unexpected = [k for k in state_dict if k not in own]
    shapes = [f"{k} {tuple(state_dict[k].shape)} vs {tuple(v.shape)}" for k, v in own.items()
              if k in state_dict and tuple(state_dict[k].shape) != tuple(v.shape)]
    problems = [f"{name}: {', '.join(items[:MAX_LISTED])}" + (" …" if len(items) > MAX_LISTED else "")
                for name, items in (("missing", missing), ("unexpected", unexpected), ("shape", shapes))
                if items]
    if problems:
        raise ConfigError(f"{path}: checkpoint does not match the model config ({'; '.join(problems)})")
    model.load_state_dict(state_dict)
