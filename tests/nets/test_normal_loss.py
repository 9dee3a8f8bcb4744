import math

import pytest
import torch
import torch.nn.functional as F

from omnivo.nets.normal import NormalEstimator, lonlat_map, normal_config
from omnivo.nets.normal.loss import angular_error, squared_angular_loss

MICRO = {"vit": {"dim": 32, "depth": 2, "heads": 2, "feature_blocks": [0, 1]}, "cross": {"heads": 2},
         "decoder": {"level_channels": [8, 16], "scales": [4.0, 2.0], "fusion_channels": 8},
         "head": {"hidden_channels": 8}}


def _unit(*shape):
    return F.normalize(torch.randn(*shape), dim=1)


class TestAngularError:
    def test_known_angles(self):
        a = torch.tensor([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [0, 0, 2.0]]).T
        b = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, 1.0, 1.0]]).T
        assert torch.allclose(angular_error(a, b, dim=0), torch.tensor([0, math.pi / 2, math.pi, math.pi / 4]),
                              atol=1e-6)


class TestSquaredAngularLoss:
    def test_zero_for_perfect_prediction_with_finite_gradient(self):
        n = _unit(2, 3, 4, 5).requires_grad_()
        loss = squared_angular_loss(n, n.detach(), torch.ones(2, 4, 5, dtype=torch.bool))
        loss.backward()
        assert loss.item() < 1e-12
        assert torch.isfinite(n.grad).all()

    def test_value_is_mean_squared_angle_over_valid(self):
        gt = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 1, 2)
        pred = torch.tensor([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]]).view(1, 3, 1, 2)  # 0° and 90°
        both = torch.ones(1, 1, 2, dtype=torch.bool)
        assert squared_angular_loss(pred, gt, both).item() == pytest.approx((math.pi / 2) ** 2 / 2, rel=1e-6)
        second = torch.tensor([[[False, True]]])
        assert squared_angular_loss(pred, gt, second).item() == pytest.approx((math.pi / 2) ** 2, rel=1e-6)
        assert squared_angular_loss(pred, gt, ~both).item() == 0.0

    def test_invariant_to_a_common_rotation(self):
        """Heading-aligned and camera-frame normals give the same loss."""
        p, g = _unit(1, 3, 2, 3), _unit(1, 3, 2, 3)
        c, s = math.cos(0.7), math.sin(0.7)
        R = torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        rot = lambda n: torch.einsum("ij,bjhw->bihw", R, n)  # noqa: E731
        valid = torch.ones(1, 2, 3, dtype=torch.bool)
        assert squared_angular_loss(rot(p), rot(g), valid).item() == pytest.approx(
            squared_angular_loss(p, g, valid).item(), rel=1e-5)


@pytest.mark.slow  # a training loop
def test_overfits_a_fixed_batch():
    """Two regions (red: facing wall, blue: floor): the loss falls fast on one fixed batch."""
    torch.manual_seed(0)
    model = NormalEstimator(normal_config(MICRO))
    img = torch.zeros(1, 3, 32, 64)
    img[:, 0, :, :32], img[:, 2, :, 32:] = 1.0, 1.0
    ll = lonlat_map(32, 64)[None]
    gt = torch.zeros(1, 3, 32, 64)
    gt[:, 2, :, :32], gt[:, 1, :, 32:] = -1.0, -1.0
    valid = torch.ones(1, 32, 64, dtype=torch.bool)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(10):
        loss = squared_angular_loss(model(img, ll).normals_ha, gt, valid)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.3 * losses[0]
