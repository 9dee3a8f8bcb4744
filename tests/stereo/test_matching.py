"""The matching core shared by the SGBM backends: hole filling, filters, refinement, evidence."""

from __future__ import annotations

import numpy as np
import pytest

from omnivo.errors import ConfigError
from omnivo.geometry.spherical_stereo import disparity_px_to_depth
from omnivo.stereo.base import radial_depth
from omnivo.stereo.matching import (EVIDENCE_FEATURES, ColumnPadding, Evidence, StereoMatchingConfig, box,
                                    evidence_features, fill_holes_along_columns, guided_filter, iter_evidence_features,
                                    photometric_residual, refine_subpixel, uncertainty_from_evidence,
                                    uncertainty_from_features)


class TestFillHoles:
    def test_occlusion_takes_the_background(self):
        # column: foreground 10 px, a 3-px hole, background 2 px (jump 8 > 1 + 0.25·4)
        d = np.array([10, 10, 0, 0, 0, 2, 2], np.float32)[:, None]
        valid = d[:, 0] > 0
        out, filled, spread = fill_holes_along_columns(d, valid[:, None])
        np.testing.assert_array_equal(out[2:5, 0], [2, 2, 2])
        assert filled[2:5, 0].all() and not filled[[0, 1, 5, 6], 0].any()
        np.testing.assert_array_equal(spread[2:5, 0], [8, 8, 8])

    def test_smooth_hole_is_interpolated(self):
        d = np.array([4.0, 0, 0, 0, 5.0], np.float32)[:, None]
        out, _, _ = fill_holes_along_columns(d, (d > 0))
        np.testing.assert_allclose(out[:, 0], [4, 4.25, 4.5, 4.75, 5])

    def test_open_end_and_rows(self):
        d = np.array([0, 0, 3.0, 0], np.float32)[:, None]
        rows = np.array([False, True, True, True])
        out, filled, _ = fill_holes_along_columns(d, d > 0, rows)
        np.testing.assert_array_equal(out[:, 0], [0, 3, 3, 3])
        np.testing.assert_array_equal(filled[:, 0], [False, True, False, True])

    def test_empty_column_stays_empty(self):
        d = np.zeros((4, 2), np.float32)
        d[1, 1] = 2
        out, filled, _ = fill_holes_along_columns(d, d > 0)
        assert not filled[:, 0].any() and (out[:, 1] == 2).all()


class TestGuidedFilter:
    def test_the_disparity_edge_moves_onto_the_image_edge(self):
        guide = np.zeros((20, 40), np.float32)
        guide[:, 20:] = 1.0
        disp = np.where(np.arange(40) >= 17, 10.0, 2.0).astype(np.float32)[None].repeat(20, 0)  # fattened by 3
        out = guided_filter(guide, disp, 4, 1e-4)[10]
        assert np.argmax(np.diff(out)) == 19  # the largest step is now between columns 19 and 20
        np.testing.assert_allclose(out[20:], 10.0, atol=1e-3)  # the foreground side is exact
        assert out[:10].max() < 3.0

    def test_constant_stays_constant(self):
        rng = np.random.default_rng(0)
        out = guided_filter(rng.random((16, 16), np.float32), np.full((16, 16), 3.0, np.float32), 3, 1e-3)
        np.testing.assert_allclose(out, 3.0, atol=1e-4)


class TestColumnPadding:
    def test_wrap_round_trip_and_bool(self):
        x = np.arange(12, dtype=np.float32).reshape(3, 4)
        p = ColumnPadding(2, wrap=True)
        y = p.apply(x)
        np.testing.assert_array_equal(y[:, :2], x[:, 2:])
        np.testing.assert_array_equal(p.crop(y), x)
        b = p.apply(x > 5)
        assert b.dtype == np.bool_ and (p.crop(b) == (x > 5)).all()

    def test_replicate(self):
        x = np.arange(4, dtype=np.float32)[None]
        np.testing.assert_array_equal(ColumnPadding(1, wrap=False).apply(x), [[0, 0, 1, 2, 3, 3]])


def _textured(h=48, w=32, seed=0):
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    return (gaussian_filter(rng.random((h, w)), 1.5) * 2000).astype(np.float32)


class TestRefineSubpixel:
    def test_recovers_a_sub_pixel_shift(self):
        import cv2

        top = _textured()
        true = 2.3
        x, y = np.meshgrid(np.arange(32, dtype=np.float32), np.arange(48, dtype=np.float32))
        bottom = cv2.remap(top, x, y + true, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        start = np.full((48, 32), 2.0, np.float32)
        cfg = StereoMatchingConfig(refine_iterations=3, refine_min_texture=1.0)
        d = refine_subpixel(bottom, top, start, x, y, cfg)
        assert np.median(np.abs(d[8:-8, 8:-8] - true)) < 0.06  # from 0.3
        assert photometric_residual(bottom, top, d, x, y, 5)[8:-8].mean() < \
            photometric_residual(bottom, top, start, x, y, 5)[8:-8].mean()

    def test_no_step_on_a_flat_image(self):
        flat = np.full((16, 16), 100.0, np.float32)
        x, y = np.meshgrid(np.arange(16, dtype=np.float32), np.arange(16, dtype=np.float32))
        d = refine_subpixel(flat, flat, np.full((16, 16), 1.5, np.float32), x, y, StereoMatchingConfig())
        np.testing.assert_array_equal(d, 1.5)


class TestUncertaintyModel:
    def _evidence(self, unmatched):
        h, w = 32, 32
        return Evidence(disparity=np.full((h, w), 5.0, np.float32), unmatched=unmatched,
                        texture=np.full((h, w), 50.0, np.float32), residual=np.ones((h, w), np.float32),
                        fill_spread=np.zeros((h, w), np.float32), scale_disagreement=np.zeros((h, w), np.float32))

    def test_features_and_monotone_in_unmatched_share(self):
        none = self._evidence(np.zeros((32, 32), bool))
        some = self._evidence(np.arange(32 * 32).reshape(32, 32) % 2 == 0)
        assert len(evidence_features(none)) == len(EVIDENCE_FEATURES)
        cfg = StereoMatchingConfig()
        assert uncertainty_from_evidence(some, cfg).mean() > uncertainty_from_evidence(none, cfg).mean()

    def test_weights_length_checked(self):
        with pytest.raises(ConfigError, match="uncertainty_weights"):
            StereoMatchingConfig(uncertainty_weights=(1.0, 2.0))

    def test_streamed_features_equal_the_list(self):
        rng = np.random.default_rng(3)
        ev = self._evidence(rng.random((32, 32)) > 0.7)
        ev.disparity = (rng.random((32, 32)) * 9).astype(np.float32)
        padding = ColumnPadding(4, True)
        padded = Evidence(*(padding.apply(getattr(ev, k)) for k in ("disparity", "unmatched", "texture", "residual",
                                                                    "fill_spread", "scale_disagreement")))
        listed = evidence_features(padded, padding)
        streamed = list(iter_evidence_features(padded, padding))
        assert len(streamed) == len(EVIDENCE_FEATURES)
        for a, b in zip(listed, streamed):
            assert a.shape == (32, 32)
            np.testing.assert_array_equal(a, b)
        cfg = StereoMatchingConfig()
        np.testing.assert_array_equal(uncertainty_from_features(iter(streamed), cfg),
                                      uncertainty_from_features(listed, cfg))


class TestBox:
    def test_known_means(self):
        img = np.zeros((9, 9), np.float32)
        img[4, 4] = 25.0
        out = box(img, 5)
        assert out[4, 4] == pytest.approx(1.0, rel=1e-6)
        assert out[2:7, 2:7] == pytest.approx(np.ones((5, 5)), rel=1e-6)
        assert out[0, 0] == 0.0

    @pytest.mark.parametrize("size", [5, 7, 9, 31])
    def test_float_and_mask_paths_agree_with_the_float64_mean(self, size):
        rng = np.random.default_rng(size)
        img = (rng.random((40, 50)) * 100).astype(np.float32)
        mask = rng.random((40, 50)) > 0.5
        ref = box(img.astype(np.float64), size)  # float64 maps: OpenCV's blur
        np.testing.assert_allclose(box(img, size), ref, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(box(mask, size), box(mask.astype(np.float64), size), rtol=1e-6, atol=1e-7)
        assert box(mask, size).dtype == np.float32


class TestRadialDepth:
    def test_matches_the_geometry_reference(self):
        d = np.random.default_rng(0).uniform(0.5, 40, (64, 128)).astype(np.float32)
        ref = disparity_px_to_depth(d, 0.3)
        fast = radial_depth(d, 0.3)
        ok = ref > 0.05
        np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-4)
        assert ((fast > 0) == (ref > 0)).all()
