"""Configuration of the normal estimator: one dataclass per component, presets ``tiny`` and ``paper``.

A model section of a YAML file names a preset and overrides any field::

    model:
      preset: tiny
      vit: {depth: 4}
      output_frame: camera      # the ablation's camera-frame variant

Unknown keys raise :class:`~omnivo.errors.ConfigError` naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Mapping

from omnivo.errors import ConfigError
from omnivo.config import from_dict, merge, to_dict

from .cross_attention import CrossAttentionConfig
from .decoder import DecoderConfig
from .head import HeadConfig
from .ray_embedding import RayEmbeddingConfig
from .stem import StemConfig
from .vit import ViTConfig

HEADING_ALIGNED = "heading_aligned"
CAMERA = "camera"
PRESET_KEY = "preset"


@dataclass
class NormalNetConfig:
    """The whole network.  Defaults = the ``tiny`` preset."""

    vit: ViTConfig = field(default_factory=ViTConfig)
    stem: StemConfig = field(default_factory=StemConfig)
    rays: RayEmbeddingConfig = field(default_factory=RayEmbeddingConfig)
    cross: CrossAttentionConfig = field(default_factory=CrossAttentionConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    head: HeadConfig = field(default_factory=HeadConfig)
    output_frame: Literal["heading_aligned", "camera"] = HEADING_ALIGNED
    """Frame the head predicts in.  The model always returns heading-aligned normals (a camera-frame
    prediction is rotated by the pixel's longitude), so the loss is the same; ``camera`` is the
    paper's ablation baseline."""


PRESETS: dict[str, dict[str, Any]] = {
    "tiny": {},
    "paper": {  # ViT-L backbone (DINOv2-L sizes, plain patch projection), DPT-L-like decoder, full-resolution latent
        "vit": {"dim": 1024, "depth": 24, "heads": 16, "feature_blocks": [5, 11, 17, 23]},
        "stem": {"channels": []},
        "rays": {"num_freqs": 16},
        "cross": {"heads": 16, "mlp_ratio": 4.0},
        "decoder": {"level_channels": [256, 512, 1024, 1024], "scales": [4.0, 2.0, 1.0, 0.5],
                    "fusion_channels": 256, "out_stride": 1},
        "head": {"hidden_channels": 64},
    },
}
"""Overrides of the defaults per preset name."""


def normal_config(section: Mapping[str, Any] | None = None, where: str = "model") -> NormalNetConfig:
    """Model section (``{"preset": name, **overrides}``, preset default ``tiny``) → config.

    Raises ConfigError for an unknown preset, an unknown key or a wrong type.
    """
    section = dict(section or {})
    name = section.pop(PRESET_KEY, "tiny")
    if name not in PRESETS:
        raise ConfigError(f"{where}.{PRESET_KEY}: unknown preset {name!r} (known: {', '.join(PRESETS)})")
    cfg = from_dict(NormalNetConfig, merge(PRESETS[name], section), where)
    n_levels = len(cfg.vit.feature_blocks)
    for key in ("level_channels", "scales"):
        if len(getattr(cfg.decoder, key)) != n_levels:
            raise ConfigError(f"{where}.decoder.{key}: needs one value per vit.feature_blocks "
                              f"entry ({n_levels})")
    return cfg


STORED_DEFAULTS: dict[str, Any] = {"stem": {"channels": []}}
"""For keys added to the config after checkpoints were written: the value those models had (the
convolutional stem came in December 2026; configs stored before have no ``stem`` and plain patches)."""


def with_stored_defaults(stored: Mapping[str, Any]) -> dict[str, Any]:
    """A stored config dict with the keys it lacks because it predates them set to
    :data:`STORED_DEFAULTS` (what those models had), not to today's defaults."""
    return {**STORED_DEFAULTS, **stored}


def stored_normal_config(stored: Mapping[str, Any], where: str = "model_config") -> NormalNetConfig:
    """A config read back from a checkpoint (:func:`config_dict` output) → config; older checkpoints
    keep loading (:func:`with_stored_defaults`)."""
    return normal_config(with_stored_defaults(stored), where)


def config_dict(cfg: NormalNetConfig) -> dict[str, Any]:
    """Full config as a plain dict (stored in checkpoints; :func:`normal_config` reads it back)."""
    return to_dict(cfg)
