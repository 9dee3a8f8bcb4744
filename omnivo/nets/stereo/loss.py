"""Training losses of the stereo network (paper, "Disparity Training Stage", "Uncertainty Training Stage").

With d₀ the initial (soft-argmin) disparity, d_k (k = 1 … K) the refined ones, d̄ the ground
truth, u_k = log σ_k the predicted log-uncertainties and γ = 0.9, on the valid pixels:

    stage 2:  L_disp = |d₀ − d̄|_smooth + Σ_k γ^(K−k) · |d_k − d̄|
    stage 3:  L_conf = Σ_k γ^(K−k) · (|d_k − d̄| / σ_k + log σ_k),   σ_k = exp(u_k)

Each term is a mean over the valid pixels (0 with a zero gradient when none is valid); smooth L1
has β = 1 px.  The stage-3 loss is the negative log-likelihood of a Laplace distribution of scale
σ_k (up to log 2), so σ is the expected absolute error; the disparities are constants there.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

GAMMA = 0.9
"""Decay of the sequence weights (RAFT)."""
SMOOTH_L1_BETA = 1.0
"""Transition (px) of the smooth L1 loss between quadratic and linear."""


def loss_mask(gt: torch.Tensor, valid: torch.Tensor, max_disparity: float) -> torch.Tensor:
    """Pixels the losses use: valid, finite GT disparity in (0, max_disparity). (B, 1, H, W) → bool."""
    return valid.bool() & torch.isfinite(gt) & (gt > 0) & (gt < max_disparity)


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over ``mask`` (same shape); 0 when the mask is empty."""
    w = mask.to(x.dtype)
    return (torch.nan_to_num(x) * w).sum() / w.sum().clamp_min(1.0)


def sequence_weights(count: int, gamma: float = GAMMA) -> list[float]:
    """γ^(K−k) for k = 1 … K (the last iteration weighs 1)."""
    return [gamma ** (count - k) for k in range(1, count + 1)]


def disparity_loss(init: torch.Tensor, disparities: list[torch.Tensor], gt: torch.Tensor, mask: torch.Tensor,
                   gamma: float = GAMMA) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Stage-2 loss of (B, 1, H, W) maps → (loss, {"init": smooth-L1 term, "sequence": Σ term})."""
    gt = torch.where(mask, gt, torch.zeros_like(gt))
    init_term = masked_mean(F.smooth_l1_loss(init.float(), gt, reduction="none", beta=SMOOTH_L1_BETA), mask)
    seq = sum(w * masked_mean((d.float() - gt).abs(), mask)
              for w, d in zip(sequence_weights(len(disparities), gamma), disparities))
    return init_term + seq, {"init": init_term.detach(), "sequence": seq.detach()}


def uncertainty_loss(disparities: list[torch.Tensor], log_sigmas: list[torch.Tensor], gt: torch.Tensor,
                     mask: torch.Tensor, gamma: float = GAMMA) -> torch.Tensor:
    """Stage-3 loss (Laplace negative log-likelihood per iteration, disparities treated as constants)."""
    gt = torch.where(mask, gt, torch.zeros_like(gt))
    weights = sequence_weights(len(disparities), gamma)
    return sum(w * masked_mean((d.detach().float() - gt).abs() * torch.exp(-u.float()) + u.float(), mask)
               for w, d, u in zip(weights, disparities, log_sigmas))
