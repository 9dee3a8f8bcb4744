"""Configuration of the H-OmniStereo matching network: one dataclass per component, presets
``tiny`` and ``paper``.

A model section names a preset and overrides any field::

    model:
      preset: tiny
      use_prior: false          # the prior ablation: the side CNN alone
      update: {hidden_dims: [64, 64]}

``prior`` is the normal estimator's own model section (:func:`omnivo.nets.normal.normal_config`);
:func:`stereo_config` expands it to the prior's full config, which is what checkpoints store.
Unknown keys raise :class:`~omnivo.errors.ConfigError` naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from omnivo.errors import ConfigError
from omnivo.config import from_dict, merge, to_dict
from omnivo.nets.normal.config import config_dict as normal_config_dict
from omnivo.nets.normal.config import normal_config, with_stored_defaults

from .adapter import AdapterConfig
from .corr_lookup import LookupConfig
from .cost_filter import CostFilterConfig
from .cost_volume import CostVolumeConfig
from .features import FEATURE_STRIDE, FeatureConfig
from .update import UpdateConfig

PRESET_KEY = "preset"
CANDIDATE_MULTIPLE = 2
"""The 1/4-resolution candidate count is halved once in the cost filter."""


@dataclass
class HOmniStereoConfig:
    """The whole network.  Defaults = the ``tiny`` preset."""

    prior: dict[str, Any] = field(default_factory=lambda: {PRESET_KEY: "tiny"})
    """Model section of the frozen normal prior (stored expanded to its full config)."""
    use_prior: bool = True
    """False: no prior and no adapter, the side CNN's features alone (the paper's prior ablation)."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    adapter: AdapterConfig = field(default_factory=AdapterConfig)
    cost_volume: CostVolumeConfig = field(default_factory=CostVolumeConfig)
    cost_filter: CostFilterConfig = field(default_factory=CostFilterConfig)
    lookup: LookupConfig = field(default_factory=LookupConfig)
    update: UpdateConfig = field(default_factory=UpdateConfig)
    max_disparity: int = 128
    """Disparity range of the cost volume in full-resolution px (multiple of 8): max_disparity / 4
    candidates at 1/4 resolution.  The GRU refinement may go beyond it."""
    iterations: int = 4
    """ConvGRU refinement iterations (training and default inference)."""


PRESETS: dict[str, dict[str, Any]] = {
    "tiny": {},
    "paper": {  # the paper's sizes: ViT-L prior, max disparity 256, 22 iterations, three GRU levels of 128
        "prior": {PRESET_KEY: "paper"},
        "features": {"side_channels": [64, 128], "context_channels": [64, 128], "blocks": 2},
        "adapter": {"channels": 128},
        "cost_volume": {"groups": 8, "concat_channels": 16},
        "cost_filter": {"channels": 32, "heads": 4, "attention_layers": 2, "mlp_ratio": 4.0},
        "update": {"hidden_dims": [128, 128, 128], "corr_channels": 64, "disparity_channels": 64,
                   "motion_channels": 128, "head_channels": 256},
        "max_disparity": 256,
        "iterations": 22,
    },
    "micro": {  # a minimal network (≈ 0.2 M parameters) for tests and pipeline smoke runs, not for use
        "prior": {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "stem": {"channels": [4, 8, 8, 16]},
                  "cross": {"heads": 2},
                  "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
                  "head": {"hidden_channels": 8}},
        "features": {"side_channels": [8, 16], "context_channels": [8, 16]},
        "adapter": {"channels": 8},
        "cost_volume": {"groups": 4, "concat_channels": 4},
        "cost_filter": {"channels": 4},
        "update": {"hidden_dims": [16, 16], "corr_channels": 16, "disparity_channels": 8, "motion_channels": 16,
                   "head_channels": 16},
        "max_disparity": 32,
        "iterations": 3,
    },
}
"""Overrides of the defaults per preset name."""


def _check(cfg: HOmniStereoConfig, where: str) -> None:
    def need(ok: bool, key: str, message: str) -> None:
        if not ok:
            raise ConfigError(f"{where}.{key}: {message}")

    step = FEATURE_STRIDE * CANDIDATE_MULTIPLE
    need(cfg.max_disparity > 0 and cfg.max_disparity % step == 0, "max_disparity",
         f"must be a positive multiple of {step}")
    need(cfg.iterations >= 1, "iterations", "must be ≥ 1")
    need(len(cfg.update.hidden_dims) >= 1 and min(cfg.update.hidden_dims) > 0, "update.hidden_dims",
         "needs at least one positive width")
    need(cfg.update.motion_channels > 1, "update.motion_channels", "must be > 1")
    need(cfg.lookup.radius >= 0, "lookup.radius", "must be ≥ 0")
    candidates = cfg.max_disparity // FEATURE_STRIDE
    need(cfg.lookup.levels >= 1 and candidates % 2 ** (cfg.lookup.levels - 1) == 0, "lookup.levels",
         f"must be ≥ 1 and halve the {candidates} candidates evenly")
    features = cfg.features.side_channels[1] + (cfg.adapter.channels if cfg.use_prior else 0)
    need(cfg.cost_volume.groups >= 1 and features % cfg.cost_volume.groups == 0, "cost_volume.groups",
         f"must divide the {features} matching feature channels")
    need((2 * cfg.cost_filter.channels) % cfg.cost_filter.heads == 0, "cost_filter.heads",
         f"must divide the bottleneck width {2 * cfg.cost_filter.channels}")


def stereo_config(section: Mapping[str, Any] | None = None, where: str = "model") -> HOmniStereoConfig:
    """Model section (``{"preset": name, **overrides}``, preset default ``tiny``) → config.

    Raises ConfigError for an unknown preset, an unknown key, a wrong type or inconsistent sizes.
    """
    section = dict(section or {})
    name = section.pop(PRESET_KEY, "tiny")
    if name not in PRESETS:
        raise ConfigError(f"{where}.{PRESET_KEY}: unknown preset {name!r} (known: {', '.join(PRESETS)})")
    cfg = from_dict(HOmniStereoConfig, merge(PRESETS[name], section), where)
    cfg = replace(cfg, prior=normal_config_dict(normal_config(cfg.prior, f"{where}.prior")))
    _check(cfg, where)
    return cfg


def stored_stereo_config(stored: Mapping[str, Any], where: str = "model_config") -> HOmniStereoConfig:
    """A config read back from a checkpoint (:func:`config_dict` output) → config; its prior section
    is read as a stored normal config (:func:`omnivo.nets.normal.config.with_stored_defaults`)."""
    stored = dict(stored)
    if isinstance(stored.get("prior"), Mapping):
        stored["prior"] = with_stored_defaults(stored["prior"])
    return stereo_config(stored, where)


def config_dict(cfg: HOmniStereoConfig) -> dict[str, Any]:
    """Full config as a plain dict (stored in checkpoints; :func:`stereo_config` reads it back)."""
    return to_dict(cfg)
