"""Learning-rate schedules as a pure function of the step and the run's progress.

``progress`` ∈ [0, 1] is ``step / steps`` (or, with a time budget, the larger of that and the
elapsed share of the budget); warm-up counts steps.  The factor multiplies ``optim.lr``.
"""

from __future__ import annotations

import math

from .config import OptimConfig

ONECYCLE_START_DIV = 25.0
"""One-cycle warm-up starts at lr / this (the usual one-cycle default)."""


def _cosine(a: float, b: float, t: float) -> float:
    """Cosine interpolation from a (t = 0) to b (t = 1)."""
    return b + (a - b) * 0.5 * (1.0 + math.cos(math.pi * min(max(t, 0.0), 1.0)))


def lr_factor(cfg: OptimConfig, step: int, progress: float, total_steps: int) -> float:
    """Multiplier of the peak learning rate at ``step`` (0-based) and ``progress``."""
    warm = cfg.warmup_steps
    if step < warm:
        t = (step + 1) / warm
        if cfg.schedule == "onecycle":
            return _cosine(1.0 / ONECYCLE_START_DIV, 1.0, t)
        return t
    if cfg.schedule == "constant":
        return 1.0
    warm_share = min(warm / max(total_steps, 1), 1.0)
    t = (progress - warm_share) / max(1.0 - warm_share, 1e-12)
    return _cosine(1.0, cfg.final_lr_ratio, t)
