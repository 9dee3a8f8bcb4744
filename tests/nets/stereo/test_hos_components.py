"""Components of the H-OmniStereo network: longitude wrap, features, adapter, cost volume, cost
filtering, look-ups, ConvGRUs and convex upsampling."""

import pytest
import torch

from omnivo.nets.normal import lonlat_map
from omnivo.nets.stereo.adapter import AdapterConfig, SideTuningAdapter
from omnivo.nets.stereo.corr_lookup import (CorrelationPyramid, LookupConfig, level_position, lookup_channels,
                                            sample_candidates)
from omnivo.nets.stereo.cost_filter import AttentiveCostFilter, CostFilterConfig, soft_argmin
from omnivo.nets.stereo.cost_volume import (CostVolumeConfig, HybridCostVolume, concatenation_volume,
                                            groupwise_correlation, shift_up)
from omnivo.nets.stereo.features import ContextNet, FeatureConfig, SideCNN
from omnivo.nets.stereo.update import RefinementGRU, UpdateConfig
from omnivo.nets.stereo.upsample import NEIGHBOURS, convex_upsample, mask_channels
from omnivo.nets.stereo.wrap import WrapConv2d, pad_lon, pool2x, spans_full_longitude, upsample

SMALL_FEATURES = FeatureConfig(side_channels=(8, 16), context_channels=(8, 16))
SMALL_UPDATE = UpdateConfig(hidden_dims=(16, 16), corr_channels=16, disparity_channels=8, motion_channels=16,
                            head_channels=16)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def tiled_middle(fn, x: torch.Tensor, factor: int = 1) -> torch.Tensor:
    """fn on x tiled three times along the columns, middle third: the periodic ground truth."""
    w = x.shape[-1] * factor
    return fn(torch.cat([x, x, x], dim=-1))[..., w:2 * w]


class TestWrap:
    def test_pad_lon(self):
        x = torch.arange(4.0).view(1, 1, 1, 4)
        assert pad_lon(x, 2, True).flatten().tolist() == [2, 3, 0, 1, 2, 3, 0, 1]
        assert pad_lon(x, 1, False).flatten().tolist() == [0, 0, 1, 2, 3, 0]

    def test_spans_full_longitude(self):
        full = lonlat_map(16, 32)[None]
        assert spans_full_longitude(full)
        assert spans_full_longitude(torch.roll(full, 5, dims=-1))  # the seam inside the image
        assert not spans_full_longitude(lonlat_map(32, 64, crop=(0, 0, 16, 32))[None])
        assert not spans_full_longitude(lonlat_map(16, 32, (-90, 90, -45, 45))[None])

    @pytest.mark.parametrize("ndim", [4, 5])
    def test_upsample_is_periodic_with_wrap(self, ndim):
        x = torch.randn((1, 2, 4, 3, 6) if ndim == 5 else (1, 2, 3, 6))
        mode = "bilinear" if ndim == 4 else "trilinear"
        want = tiled_middle(lambda t: torch.nn.functional.interpolate(t, scale_factor=2, mode=mode), x, 2)
        torch.testing.assert_close(upsample(x, 2, True), want)

    def test_upsample_without_wrap_is_plain_interpolation(self):
        x = torch.randn(1, 2, 3, 6)
        want = torch.nn.functional.interpolate(x, scale_factor=4, mode="bilinear")
        torch.testing.assert_close(upsample(x, 4, False), want)

    def test_conv_wraps_columns_and_zero_pads_rows(self):
        conv = WrapConv2d(2, 3, 3)
        x = torch.randn(1, 2, 5, 8)
        plain = torch.nn.functional.conv2d
        want = tiled_middle(lambda t: plain(t, conv.weight, conv.bias, padding=(1, 1)), x)
        torch.testing.assert_close(conv(x, True), want)
        torch.testing.assert_close(conv(x, False), plain(x, conv.weight, conv.bias, padding=1))

    def test_strided_ops_commute_with_even_rolls(self):
        conv = WrapConv2d(2, 3, 3, stride=2)
        x = torch.randn(1, 2, 8, 16)
        roll = lambda t, k: torch.roll(t, k, dims=-1)  # noqa: E731
        torch.testing.assert_close(conv(roll(x, 4), True), roll(conv(x, True), 2))
        torch.testing.assert_close(pool2x(roll(x, 6), True), roll(pool2x(x, True), 3))
        assert conv(x, True).shape == (1, 3, 4, 8)


class TestFeaturesAndAdapter:
    def test_side_cnn_and_context_shapes(self):
        img = torch.rand(2, 3, 24, 40)
        assert SideCNN(SMALL_FEATURES)(img, False).shape == (2, 16, 6, 10)
        levels = ContextNet((16, 12, 8), SMALL_FEATURES)(torch.rand(1, 3, 32, 64), True)
        assert [tuple(h.shape) for h, _ in levels] == [(1, 16, 8, 16), (1, 12, 4, 8), (1, 8, 2, 4)]
        assert all(c.min() >= 0 and h.abs().max() <= 1 for h, c in levels)  # ReLU context, tanh hidden

    @pytest.mark.parametrize("stride, kernel", [(1, 4), (2, 2), (4, 1)])
    def test_adapter_kernel_equals_stride(self, stride, kernel):
        a = SideTuningAdapter(6, stride, 16, AdapterConfig(channels=5))
        assert a.proj.kernel_size == (kernel, kernel) and a.proj.stride == (kernel, kernel)
        out = a(torch.rand(1, 6, 32 // stride, 64 // stride), torch.rand(1, 16, 8, 16), False)
        assert out.shape == (1, 21, 8, 16) and a.out_channels == 21

    def test_adapter_refuses_a_latent_coarser_than_the_features(self):
        with pytest.raises(ValueError, match="latent stride 8"):
            SideTuningAdapter(6, 8, 16)


class TestCostVolume:
    def test_shift_up_pairs_row_v_with_row_v_plus_d(self):
        x = torch.arange(5.0).view(1, 1, 5, 1)
        assert shift_up(x, 2).flatten().tolist() == [2, 3, 4, 0, 0]
        assert shift_up(x, 7).abs().sum() == 0

    def test_groupwise_correlation_peaks_at_the_true_shift(self):
        d_true, h = 3, 12
        top = torch.nn.functional.normalize(torch.randn(1, 8, h, 5), dim=1)  # unit: the dot product peaks at equality
        bottom = torch.cat([top[:, :, d_true:], torch.randn(1, 8, d_true, 5)], dim=2)  # bottom(v) = top(v + 3)
        gwc = groupwise_correlation(bottom, top, groups=2, candidates=6)
        assert gwc.shape == (1, 2, 6, h, 5)
        want = (bottom * bottom).view(1, 2, 4, h, 5).mean(2)
        torch.testing.assert_close(gwc[:, :, d_true, : h - d_true], want[..., : h - d_true, :])
        assert (gwc.sum(1).argmax(dim=1)[:, : h - d_true] == d_true).all()
        assert gwc[:, :, 5, h - 5:].abs().sum() == 0  # no partner below the last row

    def test_concatenation_volume(self):
        rb, rt = torch.randn(1, 2, 4, 3), torch.randn(1, 2, 4, 3)
        vol = concatenation_volume(rb, rt, 3)
        assert vol.shape == (1, 4, 3, 4, 3)
        torch.testing.assert_close(vol[:, 2:, 1, :3], rt[:, :, 1:])
        torch.testing.assert_close(vol[:, :2, 1, :3], rb[:, :, :3])
        assert vol[:, :, 2, 2:].abs().sum() == 0

    def test_hybrid_volume_channels_and_correlation(self):
        cv = HybridCostVolume(8, 4, CostVolumeConfig(groups=4, concat_channels=3))
        vol, corr = cv(torch.randn(2, 8, 6, 5), torch.randn(2, 8, 6, 5))
        assert vol.shape == (2, 10, 4, 6, 5) and cv.out_channels == 10
        torch.testing.assert_close(corr[:, 0], vol[:, :4].mean(1))
        with pytest.raises(ValueError, match="groups"):
            HybridCostVolume(10, 4, CostVolumeConfig(groups=4))


class TestCostFilter:
    def test_shapes(self):
        f = AttentiveCostFilter(10, CostFilterConfig(channels=4, heads=2))
        cost, filtered = f(torch.randn(1, 10, 8, 6, 10), True)
        assert cost.shape == (1, 8, 6, 10) and filtered.shape == (1, 4, 8, 6, 10)

    def test_soft_argmin(self):
        logits = torch.full((1, 5, 1, 2), -50.0)
        logits[0, 3, 0, 0] = 50.0
        logits[0, :, 0, 1] = 0.0  # uniform: the mean index
        d = soft_argmin(logits)
        torch.testing.assert_close(d[0, 0, 0], torch.tensor([3.0, 2.0]))


class TestLookup:
    def test_linear_interpolation_zero_outside(self):
        d = 6
        ramp = torch.arange(float(d)).view(1, 1, d, 1, 1).expand(1, 2, d, 1, 1)
        pos = torch.tensor([0.0, 2.25, 5.0, 5.5, -1.0, 9.0]).view(1, 6, 1, 1)
        out = sample_candidates(ramp, pos)
        assert out.shape == (1, 2, 6, 1, 1)
        torch.testing.assert_close(out[0, 0, :, 0, 0], torch.tensor([0.0, 2.25, 5.0, 2.5, 0.0, 0.0]))

    def test_every_level_reads_the_estimate_on_a_ramp(self):
        d, r = 16, 2
        ramp = torch.arange(float(d)).view(1, 1, d, 1, 1).expand(1, 1, d, 2, 3).contiguous()
        pyramid = CorrelationPyramid(ramp, LookupConfig(radius=r, levels=3))
        disp = torch.tensor([[4.3, 6.0, 7.5], [5.0, 6.6, 8.0]]).view(1, 1, 2, 3)
        feats = pyramid(disp)
        assert feats.shape == (1, lookup_channels(1, pyramid.cfg), 2, 3)
        for level in range(3):  # the centre tap of each level interpolates the ramp at d
            torch.testing.assert_close(feats[:, level * (2 * r + 1) + r], disp[:, 0])
        assert level_position(torch.tensor(2.5), 1) == 1.0  # level-1 candidate 1 = mean of 2 and 3


class TestUpdateAndUpsample:
    @pytest.mark.parametrize("dims", [(16,), (16, 16), (16, 12, 8)])
    def test_gru_levels(self, dims):
        cfg = UpdateConfig(hidden_dims=dims, corr_channels=8, disparity_channels=4, motion_channels=8, head_channels=8)
        gru = RefinementGRU(18, cfg)
        sizes = [(8 // 2 ** i, 16 // 2 ** i) for i in range(len(dims))]
        hidden = [torch.zeros(1, c, *s) for c, s in zip(dims, sizes)]
        gates = gru.context_gates([torch.rand(1, c, *s) for c, s in zip(dims, sizes)], True)
        new, out, mask = gru(hidden, gates, torch.rand(1, 18, 8, 16), torch.rand(1, 1, 8, 16), True)
        assert [tuple(h.shape) for h in new] == [tuple(h.shape) for h in hidden]
        assert out.shape == (1, 1, 8, 16) and mask.shape == (1, mask_channels(4), 8, 16)

    def test_convex_upsample_keeps_constants_and_can_be_nearest(self):
        x = torch.full((1, 1, 3, 4), 2.5)
        torch.testing.assert_close(convex_upsample(x, torch.randn(1, mask_channels(4), 3, 4), 4, True),
                                   torch.full((1, 1, 12, 16), 2.5))
        x = torch.randn(1, 1, 3, 4)
        mask = torch.full((1, NEIGHBOURS, 2, 2, 3, 4), -1e4)
        mask[:, NEIGHBOURS // 2] = 1e4  # all weight on the centre neighbour
        up = convex_upsample(x, mask.view(1, -1, 3, 4), 2, False)
        torch.testing.assert_close(up, x.repeat_interleave(2, -2).repeat_interleave(2, -1))

    def test_convex_upsample_wraps(self):
        x, mask = torch.randn(1, 1, 3, 8), torch.randn(1, mask_channels(2), 3, 8)
        roll = lambda t, k: torch.roll(t, k, dims=-1)  # noqa: E731
        torch.testing.assert_close(convex_upsample(roll(x, 3), roll(mask, 3), 2, True),
                                   roll(convex_upsample(x, mask, 2, True), 6))
        assert not torch.allclose(convex_upsample(roll(x, 3), roll(mask, 3), 2, False),
                                  roll(convex_upsample(x, mask, 2, False), 6))
