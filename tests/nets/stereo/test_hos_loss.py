"""Stage-2/3 losses, hand-checked on tiny tensors."""

import math

import pytest
import torch

from omnivo.nets.stereo.loss import GAMMA, disparity_loss, loss_mask, masked_mean, sequence_weights, uncertainty_loss


def t(rows):
    return torch.tensor(rows, dtype=torch.float32).view(1, 1, 2, 2)


GT = t([[0.5, 2.0], [3.0, 1.0]])
ALL = torch.ones(1, 1, 2, 2, dtype=torch.bool)


class TestMask:
    def test_excludes_invalid_nonpositive_nonfinite_and_out_of_range(self):
        gt = t([[1.0, 0.0], [float("nan"), 40.0]])
        valid = torch.tensor([True, True, True, True]).view(1, 1, 2, 2)
        assert loss_mask(gt, valid, 32).flatten().tolist() == [True, False, False, False]
        assert not loss_mask(gt, ~valid, 32).any()

    def test_masked_mean_of_nothing_is_zero(self):
        assert float(masked_mean(t([[1.0, float("nan")], [3.0, 4.0]]), ~ALL)) == 0.0


class TestDisparityLoss:
    def test_hand_computed(self):
        init = t([[0.0, 2.0], [5.0, 1.0]])       # errors 0.5, 0, 2, 0 → smooth L1 0.125, 0, 1.5, 0
        d1 = t([[0.5, 4.0], [3.0, 1.0]])         # |e| mean 0.5
        d2 = t([[1.5, 2.0], [3.0, 1.0]])         # |e| mean 0.25
        loss, parts = disparity_loss(init, [d1, d2], GT, ALL)
        assert float(parts["init"]) == pytest.approx(1.625 / 4)
        assert float(parts["sequence"]) == pytest.approx(GAMMA * 0.5 + 0.25)
        assert float(loss) == pytest.approx(1.625 / 4 + GAMMA * 0.5 + 0.25)

    def test_only_masked_pixels_count(self):
        mask = torch.tensor([True, False, False, False]).view(1, 1, 2, 2)
        wild = t([[0.5, 1e6], [-1e6, float("nan")]])
        loss, _ = disparity_loss(wild, [wild], GT, mask)
        assert float(loss) == 0.0

    def test_sequence_weights(self):
        assert sequence_weights(3) == pytest.approx([GAMMA ** 2, GAMMA, 1.0])


class TestUncertaintyLoss:
    def test_hand_computed(self):
        d = t([[2.5, 2.0], [3.0, 3.0]])          # |e| = 2, 0, 0, 2
        u = torch.log(t([[2.0, 1.0], [1.0, 4.0]]))
        want = (2 / 2 + math.log(2) + 0 + 0 + 0 + 0 + 2 / 4 + math.log(4)) / 4
        assert float(uncertainty_loss([d], [u], GT, ALL)) == pytest.approx(want, rel=1e-6)
        assert float(uncertainty_loss([d, d], [u, u], GT, ALL)) == pytest.approx((1 + GAMMA) * want, rel=1e-6)

    def test_minimised_at_sigma_equal_to_the_error_and_disparity_is_constant(self):
        d = t([[2.5, 4.0], [3.5, 1.25]]).requires_grad_()
        u = torch.log((d.detach() - GT).abs()).requires_grad_()
        uncertainty_loss([d], [u], GT, ALL).backward()
        assert u.grad.abs().max() < 1e-6  # ∂/∂u (|e| e^-u + u) = 1 - |e| e^-u = 0 at σ = |e|
        assert d.grad is None or d.grad.abs().max() == 0
