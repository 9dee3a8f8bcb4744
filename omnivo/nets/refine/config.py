"""Typed config of :class:`omnivo.nets.refine.model.RefineNet` (stored in full in checkpoints)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

from omnivo.config import from_dict
from omnivo.errors import ConfigError

EVIDENCE_CHANNELS = 10
"""sgbm evidence feature maps fed to the net (``stereo.matching.EVIDENCE_FEATURES``, in that order)."""

NORMAL_PRIOR_CHANNELS = 3
"""Channels of the normal prior among the inputs when it is on: the heading-aligned normals
(``shared/CONVENTIONS.md``) that ``omnivo.nets.normal`` predicts for the bottom image."""


@dataclass(frozen=True)
class RefineConfig:
    """Size of the refinement network (half-resolution U-Net of depthwise-separable blocks)."""

    widths: tuple[int, int, int] = (24, 32, 48)
    """Channels at 1/2, 1/4 and 1/8 of the input resolution."""
    blocks: tuple[int, int, int] = (2, 2, 2)
    """Residual depthwise-separable blocks at each of those scales (encoder side)."""
    evidence_channels: int = EVIDENCE_CHANNELS
    """sgbm evidence maps among the inputs (0 = none)."""
    normal_prior: bool = False
    """Feed the heading-aligned normal prior (:data:`NORMAL_PRIOR_CHANNELS` channels, 2 × 2 means) of
    the bottom image, as the paper does with its stereo network (issue 19's ablation; the prior costs a
    normal-network pass per pair: off by default)."""
    cost_offsets: tuple[float, ...] = (-2.0, -1.0, 1.0, 2.0)
    """Extra disparity offsets (px at ``ref_height``) at which the top image is also warped: their
    absolute grey differences to the bottom image are a local cost volume around the sgbm disparity."""
    ref_height: int = 256
    """ERP height at which disparities are fed unscaled; other heights are scaled by ref / H."""
    log_sigma_range: tuple[float, float] = (-3.0, 4.0)
    """Clamp of the predicted log σ (σ in px at ``ref_height``)."""

    def __post_init__(self):
        if len(self.widths) != 3 or min(self.widths) < 4:
            raise ConfigError(f"refine model.widths: need three channel counts ≥ 4, got {list(self.widths)}")
        if len(self.blocks) != 3 or min(self.blocks) < 0:
            raise ConfigError(f"refine model.blocks: need three counts ≥ 0, got {list(self.blocks)}")
        if self.evidence_channels < 0:
            raise ConfigError("refine model.evidence_channels: must be ≥ 0")
        if self.ref_height < 8:
            raise ConfigError("refine model.ref_height: must be ≥ 8")
        lo, hi = self.log_sigma_range
        if not lo < hi:
            raise ConfigError("refine model.log_sigma_range: need min < max")


def refine_config(section: Mapping[str, Any] | None, where: str = "model") -> RefineConfig:
    """Mapping → :class:`RefineConfig` (ConfigError for unknown keys)."""
    return from_dict(RefineConfig, section, where)


def config_dict(cfg: RefineConfig) -> dict[str, Any]:
    """Plain dict of a config (lists for tuples, as stored in checkpoints)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}
