"""Model card of a finished run: ``model_card.json`` and ``model_card.md`` in the run folder (and,
for shipped weights, ``<weights name>.json/.md`` next to them).

It records what a reader needs to trust or reproduce the weights: stage, model config and size,
data (config and notes, e.g. the generating commands and seeds), seed, steps, wall time,
hardware and the validation metrics.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import Any, Mapping

import torch

CARD_NAME = "model_card"
"""File stem of a run folder's card."""


def hardware_info(device: torch.device, world_size: int) -> dict[str, Any]:
    """CPU model, core count, torch threads, device (name for an accelerator), process count."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "device": str(device), "processes": world_size, "torch": torch.__version__,
            "platform": platform.platform()}
    if device.type != "cpu":
        info["device_name"] = torch.accelerator.current_accelerator().type
        if device.type == "cuda":
            info["device_name"] = torch.cuda.get_device_name(device)
    return info


def _md_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (dict, list)):
        return f"`{json.dumps(v)}`"
    return str(v)


def write_model_card(stem: Path, card: Mapping[str, Any]) -> Path:
    """Write the card (a nested mapping of sections) as ``stem.json`` and ``stem.md`` → the Markdown path."""
    stem = Path(stem)
    stem.with_suffix(".json").write_text(json.dumps(card, indent=1) + "\n")
    lines = [f"# Model card: {card.get('title', 'omnivo model')}", ""]
    for section, body in card.items():
        if section == "title":
            continue
        lines += [f"## {section}", ""]
        if isinstance(body, Mapping):
            lines += [f"- **{k}**: {_md_value(v)}" for k, v in body.items()]
        else:
            lines.append(str(body))
        lines.append("")
    path = stem.with_suffix(".md")
    path.write_text("\n".join(lines))
    return path
