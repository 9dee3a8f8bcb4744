import math

import numpy as np
import pytest
import torch

from omnivo.geometry.erp import lonlat_grid, lonlat_to_ray
from omnivo.nets.normal.cross_attention import CrossAttentionConfig, RayCrossAttention
from omnivo.nets.normal.decoder import DecoderConfig, FPNDecoder
from omnivo.nets.normal.head import HeadConfig, NormalHead
from omnivo.nets.normal.ray_embedding import RayEmbedding, RayEmbeddingConfig, lonlat_map
from omnivo.nets.normal.stem import ConvStem, StemConfig
from omnivo.nets.normal.vit import RotaryEmbedding2D, ViT, ViTConfig, apply_rope

torch.manual_seed(0)


class TestViT:
    def test_multiscale_feature_shapes(self):
        vit = ViT(ViTConfig(dim=32, depth=3, heads=2, feature_blocks=(0, 2)))
        feats = vit(torch.rand(2, 3, 32, 80))
        assert len(feats) == 2
        assert all(f.shape == (2, 2 * 5, 32) for f in feats)

    def test_feature_blocks_must_end_with_last_block(self):
        with pytest.raises(ValueError, match="feature_blocks"):
            ViT(ViTConfig(dim=32, depth=3, heads=2, feature_blocks=(0, 1)))
        with pytest.raises(ValueError, match="feature_blocks"):
            ViT(ViTConfig(dim=32, depth=3, heads=2, feature_blocks=(2, 1, 2)))

    def test_crop_translation_equivariance_of_attention_scores(self):
        """RoPE: q·k depends on the patch offset only, so a crop sees the same scores."""
        rope = RotaryEmbedding2D(16, 100.0)
        q = torch.randn(16).expand(1, 1, 12, 16)
        k = torch.randn(16).expand(1, 1, 12, 16)
        cos, sin = rope(3, 4, torch.device("cpu"))
        qr, kr = apply_rope(q, (cos, sin))[0, 0], apply_rope(k, (cos, sin))[0, 0]
        # token (r, c) = index 4 r + c; offsets (1, 1): pairs (0,0)-(1,1) and (1,2)-(2,3)
        s1 = qr[0] @ kr[5]
        s2 = qr[6] @ kr[11]
        assert torch.allclose(s1, s2, atol=1e-5)
        assert not torch.allclose(qr[0] @ kr[1], qr[0] @ kr[4], atol=1e-3)

    def test_rope_is_a_rotation(self):
        rope = RotaryEmbedding2D(8, 10.0)
        x = torch.randn(1, 1, 6, 8)
        y = apply_rope(x, rope(2, 3, torch.device("cpu")))
        assert torch.allclose(x.norm(dim=-1), y.norm(dim=-1), atol=1e-5)
        assert torch.allclose(x[..., 0, :], y[..., 0, :])  # position (0, 0) is not rotated


class TestConvStem:
    def test_tokens_and_detail_maps(self):
        stem = ConvStem(16, 32, StemConfig(channels=(4, 8, 8, 16)))
        tokens, maps = stem(torch.rand(2, 3, 32, 80))
        assert tokens.shape == (2, 2 * 5, 32)
        assert stem.strides == {2: 4, 4: 8, 8: 8, 16: 16}
        assert {s: tuple(m.shape) for s, m in maps.items()} == {
            2: (2, 4, 16, 40), 4: (2, 8, 8, 20), 8: (2, 8, 4, 10), 16: (2, 16, 2, 5)}

    def test_tokens_feed_the_vit(self):
        stem = ConvStem(16, 32, StemConfig(channels=(4, 8, 8, 16)))
        vit = ViT(ViTConfig(dim=32, depth=2, heads=2, feature_blocks=(0, 1)), patch_embed=False)
        assert vit.patch_embed is None
        feats = vit.encode(stem(torch.rand(1, 3, 32, 48))[0], (2, 3))
        assert [f.shape for f in feats] == [(1, 6, 32)] * 2
        with pytest.raises(RuntimeError, match="without a patch embedding"):
            vit(torch.rand(1, 3, 32, 48))

    def test_tokens_are_local(self):
        """A token sees its patch and a border (receptive field 91 px: 37 px each side), not the far side."""
        stem = ConvStem(16, 8, StemConfig(channels=(4, 4, 4, 4)))
        img = torch.rand(1, 3, 32, 128)
        changed = img.clone()
        changed[..., 96:] = 0.0  # patches 6 and 7 of each row
        with torch.no_grad():
            a, b = stem(img)[0], stem(changed)[0]
        diff = (a - b).abs().amax(-1).view(2, 8)
        assert torch.all(diff[:, :3] == 0) and torch.all(diff[:, 6:] > 0)

    @pytest.mark.parametrize("channels", [(), (4, 8, 8), (4, 8, 8, 8, 8)])
    def test_stage_count_must_match_patch_size(self, channels):
        with pytest.raises(ValueError, match="stem.channels"):
            ConvStem(16, 32, StemConfig(channels=channels))


class TestRayEmbedding:
    def test_shape_and_channels(self):
        emb = RayEmbedding(RayEmbeddingConfig(num_freqs=4, include_ray=True))
        out = emb(lonlat_map(8, 16)[None])
        assert emb.out_channels == 4 * 4 + 3
        assert out.shape == (1, 19, 8, 16)

    def test_known_values(self):
        emb = RayEmbedding(RayEmbeddingConfig(num_freqs=2, include_ray=True))
        ll = torch.tensor([0.3, -0.2]).view(1, 2, 1, 1)
        out = emb(ll)[0, :, 0, 0]
        lon, lat = 0.3, -0.2
        expected = [math.sin(lon), math.sin(2 * lon), math.cos(lon), math.cos(2 * lon),
                    math.sin(lat), math.sin(2 * lat), math.cos(lat), math.cos(2 * lat)]
        ray = lonlat_to_ray(np.array(lon), np.array(lat))
        assert np.allclose(out.numpy(), expected + list(ray), atol=1e-6)

    def test_crop_equals_crop_of_full_embedding(self):
        emb = RayEmbedding()
        full = emb(lonlat_map(32, 64)[None])
        crop = emb(lonlat_map(32, 64, crop=(5, 17, 12, 20))[None])
        assert torch.allclose(crop, full[..., 5:17, 17:37], atol=1e-6)

    def test_partial_fov_uses_true_coordinates(self):
        fov = (-90.0, 90.0, -45.0, 45.0)
        ll = lonlat_map(16, 32, fov)
        lon, lat = lonlat_grid(16, 32, fov)
        assert np.allclose(ll[0].numpy(), lon, atol=1e-6) and np.allclose(ll[1].numpy(), lat, atol=1e-6)
        assert ll[0].min() > -math.pi / 2 and ll[0].max() < math.pi / 2

    def test_continuous_across_the_seam(self):
        emb = RayEmbedding()
        ll = torch.tensor([[math.pi - 1e-6, -math.pi + 1e-6], [0.1, 0.1]]).view(1, 2, 1, 2)
        out = emb(ll)[0, :, 0]
        assert torch.allclose(out[:, 0], out[:, 1], atol=1e-4)

    def test_tokens_embed_patch_centres(self):
        emb = RayEmbedding()
        ll = lonlat_map(32, 64)[None]
        tok = emb.tokens(ll, 16)
        assert tok.shape == (1, 8, emb.out_channels)
        centre = torch.tensor([-math.pi + math.pi / 4, -math.pi / 4]).view(1, 2, 1, 1)  # first patch
        assert torch.allclose(tok[0, 0], emb(centre)[0, :, 0, 0], atol=1e-4)  # float32 atan2

    def test_token_centre_across_the_seam(self):
        """A patch straddling ±180° gets the centre 180°, not the arithmetic mean 0°."""
        emb = RayEmbedding()
        lon = torch.tensor([math.pi - 0.1, -math.pi + 0.1]).view(1, 1, 1, 2).expand(1, 1, 2, 2)
        ll = torch.cat([lon, torch.zeros_like(lon)], dim=1)
        expected = emb(torch.tensor([math.pi, 0.0]).view(1, 2, 1, 1))[0, :, 0, 0]
        assert torch.allclose(emb.tokens(ll, 2)[0, 0], expected, atol=1e-5)

    def test_bad_crop(self):
        with pytest.raises(ValueError, match="crop"):
            lonlat_map(8, 16, crop=(4, 0, 8, 4))


class TestRayCrossAttention:
    def test_shape_and_dependence_on_rays(self):
        ca = RayCrossAttention(32, 19, CrossAttentionConfig(heads=2))
        x, rays = torch.randn(2, 6, 32), torch.randn(2, 6, 19)
        rope = RotaryEmbedding2D(16, 100.0)(2, 3, torch.device("cpu"))
        out = ca(x, rays, rope)
        assert out.shape == x.shape
        assert not torch.allclose(out, ca(x, torch.randn(2, 6, 19), rope))

    def test_bad_heads(self):
        with pytest.raises(ValueError, match="heads"):
            RayCrossAttention(30, 8, CrossAttentionConfig(heads=4))


class TestDecoder:
    @pytest.mark.parametrize("out_stride", [1, 2, 4])
    def test_latent_resolution(self, out_stride):
        dec = FPNDecoder(32, 16, DecoderConfig((8, 16, 16), (4.0, 2.0, 0.5), 12, out_stride))
        feats = [torch.randn(1, 32, 2, 5) for _ in range(3)]
        y = dec(feats, (32, 80))
        assert y.shape[-2:] == (32 // out_stride, 80 // out_stride)
        assert y.shape[1] == dec.out_channels

    def test_invalid_configs(self):
        with pytest.raises(ValueError, match="power of two"):
            FPNDecoder(32, 16, DecoderConfig((8,), (3.0,), 8, 2))
        with pytest.raises(ValueError, match="out_stride"):
            FPNDecoder(32, 16, DecoderConfig((8, 8), (2.0, 1.0), 8, 16))
        with pytest.raises(ValueError, match="decrease"):
            FPNDecoder(32, 16, DecoderConfig((8, 8), (1.0, 2.0), 8, 2))


class TestDecoderDetail:
    def test_detail_maps_reach_the_latent_at_their_stride(self):
        dec = FPNDecoder(32, 16, DecoderConfig(level_channels=(8, 16), scales=(4.0, 2.0),
                                                fusion_channels=8, out_stride=2),
                         detail_channels={2: 4, 4: 6, 8: 6, 16: 5})
        assert set(dec.detail) == {"2", "4", "8"}  # no level or stage at stride 16
        feats = [torch.rand(1, 32, 2, 4) for _ in range(2)]
        dec.requires_grad_(False)
        detail = {s: torch.rand(1, c, 32 // s, 64 // s) for s, c in {2: 4, 4: 6, 8: 6}.items()}
        base = dec(feats, (32, 64), detail)
        assert base.shape == (1, dec.out_channels, 16, 32)
        for stride in detail:
            poked = {**detail, stride: torch.zeros_like(detail[stride])}
            assert not torch.allclose(dec(feats, (32, 64), poked), base), stride
        # the stride-2 map is added after the last stage: a change at one pixel stays at that pixel
        poked = {**detail, 2: detail[2].clone()}
        poked[2][..., 5, 7] += 1.0
        change = (dec(feats, (32, 64), poked) - base).abs().sum(1)[0]
        assert change[5, 7] > 0 and change.sum() == pytest.approx(float(change[5, 7]))


class TestHead:
    def test_unit_normals_at_image_size(self):
        head = NormalHead(12, HeadConfig(hidden_channels=8))
        n = head(torch.randn(2, 12, 8, 16), (16, 32))
        assert n.shape == (2, 3, 16, 32)
        assert torch.allclose(n.norm(dim=1), torch.ones(2, 16, 32), atol=1e-5)
