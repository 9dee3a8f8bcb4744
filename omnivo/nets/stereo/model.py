"""H-OmniStereo: the paper's top-bottom ERP stereo network over the frozen normal prior.

    bottom, top ─┬─ frozen normal prior → latent ─ adapter (kernel = stride conv) ─┐
                 └─ side CNN (1/4) ───────────────────────────────────────────── concat → hybrid features
    hybrid cost volume (1/4, vertical candidates) → attentive cost filtering → soft-argmin d₀
    correlation pyramid of [filtered volume | pairwise correlation]
    context net (bottom) → per GRU level: initial hidden state + context
    K iterations: look-up at d → disparity ConvGRU → d += Δd  ║  uncertainty ConvGRU → u = log σ
    convex upsampling ×4 of d (and of u, with its own mask)

Disparity follows ``shared/CONVENTIONS.md`` (bottom pixel (u, v) ↔ top (u, v + d), px of the input).
The longitude wraps (circular padding, :mod:`.wrap`) when the lonlat map spans 360° and the width
is a multiple of :attr:`HOmniStereo.size_multiple`; other sizes are padded (edge replication) to
that multiple and the outputs cropped back, so any input size works.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from omnivo.nets.normal.config import normal_config
from omnivo.nets.normal.model import NormalEstimator

from .adapter import SideTuningAdapter
from .config import HOmniStereoConfig
from .corr_lookup import CorrelationPyramid, lookup_channels
from .cost_filter import AttentiveCostFilter, soft_argmin
from .cost_volume import HybridCostVolume
from .features import FEATURE_STRIDE, ContextNet, SideCNN
from .update import RefinementGRU
from .upsample import convex_upsample
from .wrap import spans_full_longitude, upsample

LOG_SIGMA_LIMIT = 6.0
"""log σ is squashed to (−limit, limit) (σ between 0.0025 and 400 px) by limit · tanh(u / limit)."""
LONLAT_CHANNELS = 2
MIN_POOLINGS = 1
"""The cost filter halves the 1/4-resolution maps once even with a single GRU level."""


@dataclass
class HOmniStereoOutput:
    """What :class:`HOmniStereo` returns; every map is (B, 1, H, W) at the input resolution."""

    init_disparity: torch.Tensor
    """Soft-argmin disparity of the filtered cost volume (px), bilinearly upsampled."""
    iterations: list[tuple[torch.Tensor, torch.Tensor | None]]
    """(disparity px, log σ in px or None) after each refinement iteration k = 1 … K (only the last
    with ``all_iterations=False``); log σ is None without the uncertainty branch."""


def bound_log_sigma(u: torch.Tensor) -> torch.Tensor:
    return LOG_SIGMA_LIMIT * torch.tanh(u / LOG_SIGMA_LIMIT)


class HOmniStereo(nn.Module):
    """forward(top, bottom, lonlat) → :class:`HOmniStereoOutput` (images (B, 3, H, W) in [0, 1],
    lonlat (B, 2, H, W) radians: the true longitude/latitude of every pixel of both images).

    Submodules: ``prior`` (frozen, None with ``use_prior: false``), ``side``, ``adapter``,
    ``cost_volume``, ``cost_filter``, ``context``, ``refine`` (disparity ConvGRU) and
    ``uncertainty`` (the parallel uncertainty ConvGRU).  Holds parameters only (no buffers), so it
    builds on the ``meta`` device.  ``train()`` keeps the prior in eval mode.
    """

    def __init__(self, cfg: HOmniStereoConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or HOmniStereoConfig()
        self.prior = NormalEstimator(normal_config(cfg.prior)) if cfg.use_prior else None
        self.side = SideCNN(cfg.features)
        self.adapter = None
        channels = self.side.out_channels
        if self.prior is not None:
            self.adapter = SideTuningAdapter(self.prior.latent_channels, self.prior.latent_stride, channels,
                                             cfg.adapter)
            channels = self.adapter.out_channels
        self.candidates = cfg.max_disparity // FEATURE_STRIDE
        self.cost_volume = HybridCostVolume(channels, self.candidates, cfg.cost_volume)
        self.cost_filter = AttentiveCostFilter(self.cost_volume.out_channels, cfg.cost_filter)
        lookup = lookup_channels(self.cost_filter.out_channels + 1, cfg.lookup)
        self.context = ContextNet(cfg.update.hidden_dims, cfg.features)
        self.refine = RefinementGRU(lookup, cfg.update, upsample_factor=FEATURE_STRIDE)
        self.uncertainty = RefinementGRU(lookup, cfg.update, upsample_factor=FEATURE_STRIDE)

    @property
    def size_multiple(self) -> int:
        """Input sizes are padded to a multiple of this (the coarsest GRU level's stride)."""
        return FEATURE_STRIDE * 2 ** max(len(self.cfg.update.hidden_dims) - 1, MIN_POOLINGS)

    def train(self, mode: bool = True) -> "HOmniStereo":
        super().train(mode)
        if self.prior is not None:
            self.prior.eval()
        return self

    def features(self, top: torch.Tensor, bottom: torch.Tensor, lonlat: torch.Tensor,
                 wrap: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """Hybrid matching features (bottom, top), each (B, C, H/4, W/4)."""
        both = torch.cat([bottom, top])
        feats = self.side(both, wrap)
        if self.prior is not None:
            with torch.no_grad():  # the prior is never trained here (paper: unfreezing corrupts it)
                latent = self.prior(both, torch.cat([lonlat, lonlat])).latent
            feats = self.adapter(latent, feats, wrap)
        return feats.chunk(2)

    def _check(self, top: torch.Tensor, bottom: torch.Tensor, lonlat: torch.Tensor) -> None:
        b, c, h, w = bottom.shape
        if c != 3 or top.shape != bottom.shape or lonlat.shape != (b, LONLAT_CHANNELS, h, w):
            raise ValueError(f"expected top and bottom (B, 3, H, W) and lonlat (B, 2, H, W), got "
                             f"{tuple(top.shape)}, {tuple(bottom.shape)} and {tuple(lonlat.shape)}")

    def forward(self, top: torch.Tensor, bottom: torch.Tensor, lonlat: torch.Tensor, iterations: int | None = None,
                all_iterations: bool = True, uncertainty: bool = True) -> HOmniStereoOutput:
        """iterations: refinement steps (None = ``cfg.iterations``); all_iterations: upsample and return
        every iteration (training) or only the last (inference); uncertainty: run the uncertainty branch."""
        self._check(top, bottom, lonlat)
        h, w = bottom.shape[-2:]
        m = self.size_multiple
        wrap = spans_full_longitude(lonlat) and w % m == 0
        pad = (0, (-w) % m, 0, (-h) % m)
        top, bottom, lonlat = (F.pad(x, pad, mode="replicate") for x in (top, bottom, lonlat))

        f_bottom, f_top = self.features(top, bottom, lonlat, wrap)
        volume, correlation = self.cost_volume(f_bottom, f_top)
        cost, filtered = self.cost_filter(volume, wrap)
        d = soft_argmin(cost)
        init = upsample(d, FEATURE_STRIDE, wrap) * FEATURE_STRIDE
        pyramid = CorrelationPyramid(torch.cat([filtered, correlation], dim=1), self.cfg.lookup)

        levels = self.context(bottom, wrap)
        contexts = [c for _, c in levels]
        hidden_d = [hid for hid, _ in levels]
        gates_d = self.refine.context_gates(contexts, wrap)
        hidden_u, gates_u = (hidden_d, self.uncertainty.context_gates(contexts, wrap)) if uncertainty else (None, None)

        steps = iterations or self.cfg.iterations
        outputs: list[tuple[torch.Tensor, torch.Tensor | None]] = []
        d = d.detach()
        for k in range(steps):
            lookup = pyramid(d)
            hidden_d, delta, mask_d = self.refine(hidden_d, gates_d, lookup, d, wrap)
            if uncertainty:
                hidden_u, u, mask_u = self.uncertainty(hidden_u, gates_u, lookup, d, wrap)
            d = d + delta
            if all_iterations or k == steps - 1:
                disp = convex_upsample(d, mask_d, FEATURE_STRIDE, wrap) * FEATURE_STRIDE
                log_sigma = convex_upsample(bound_log_sigma(u), mask_u, FEATURE_STRIDE, wrap) if uncertainty else None
                outputs.append((disp[..., :h, :w], None if log_sigma is None else log_sigma[..., :h, :w]))
            d = d.detach()
        return HOmniStereoOutput(init[..., :h, :w], outputs)
