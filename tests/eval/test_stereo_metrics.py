"""Stereo metrics on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from omnivo.eval import stereo_metrics as sm


def _maps():
    """GT 2×3 with one invalid GT pixel; prediction with one missing estimate."""
    gt = np.array([[10.0, 20.0, 4.0], [0.0, 50.0, 8.0]])
    pred = np.array([[10.5, 18.0, 4.0], [7.0, 46.0, 99.0]])
    valid = np.array([[True, True, True], [True, True, False]])
    # errors on the 5 GT pixels: 0.5, 2, 0, 4, and 8 (missing → |gt|)
    return pred, valid, gt


class TestDisparityErrors:
    def test_missing_counts_as_zero_disparity_guess(self):
        pred, valid, gt = _maps()
        e = sm.disparity_errors(pred, valid, gt, sm.gt_valid_mask(gt))
        np.testing.assert_allclose(np.sort(e), [0.0, 0.5, 2.0, 4.0, 8.0])


class TestPairMetrics:
    def test_hand_computed(self):
        pred, valid, gt = _maps()
        m = sm.pair_metrics(pred, valid, gt)
        e = np.array([0.5, 2.0, 0.0, 4.0, 8.0])
        assert m["mae"] == pytest.approx(14.5 / 5)
        assert m["rmse"] == pytest.approx(np.sqrt(np.mean(e ** 2)))
        assert m["bp1"] == pytest.approx(3 / 5)  # 2, 4, 8 (≥ 1)
        assert m["bp2"] == pytest.approx(3 / 5)  # 2 is ≥ 2
        # D1: e > 3 and e > 5 % of gt: 4 (gt 50: 4 > 2.5 yes), 8 (gt 8: yes) → 2/5
        assert m["d1"] == pytest.approx(2 / 5)
        assert m["coverage"] == pytest.approx(4 / 5)
        assert m["pixels"] == 5

    def test_d1_needs_both_conditions(self):
        gt = np.array([[100.0, 10.0]])
        pred = np.array([[104.0, 13.5]])  # 4 px = 4 % of 100 (no); 3.5 px = 35 % (yes)
        assert sm.pair_metrics(pred, np.ones((1, 2), bool), gt)["d1"] == pytest.approx(0.5)

    def test_subset_and_depth(self):
        pred, valid, gt = _maps()
        depth = np.array([[2.0, 1.0, 5.0], [3.0, 0.5, 0.0]])
        gt_depth = np.array([[2.0, 1.25, 4.0], [0.0, 0.4, 3.0]])
        subset = np.array([[True, True, False], [True, True, True]])
        m = sm.pair_metrics(pred, valid, gt, depth=depth, gt_depth=gt_depth, subset=subset)
        # GT pixels in subset: (0,0) e .5, (0,1) e 2, (1,1) e 4, (1,2) e 8
        assert m["mae"] == pytest.approx(14.5 / 4)
        # depth on both-valid: (0,0) 0, (0,1) .25 (rel .2), (1,1) .1 (rel .25)
        assert m["depth_mae"] == pytest.approx(0.35 / 3)
        assert m["depth_rmse"] == pytest.approx(np.sqrt((0.25 ** 2 + 0.1 ** 2) / 3))
        assert m["depth_absrel"] == pytest.approx(0.45 / 3)

    def test_depth_cap(self):
        gt = np.array([[10.0, 10.0, 10.0]])
        gt_depth = np.array([[2.0, 80.0, 40.0]])
        depth = np.array([[3.0, 90.0, 1e6]])
        m = sm.pair_metrics(gt, np.ones((1, 3), bool), gt, depth=depth, gt_depth=gt_depth)
        # GT beyond the cap (80 m) is left out; the far estimate is clipped to the cap (50 m)
        assert m["depth_mae"] == pytest.approx((1.0 + (sm.DEPTH_CAP_M - 40.0)) / 2)

    def test_empty(self):
        assert sm.pair_metrics(np.ones((2, 2)), np.ones((2, 2), bool), np.zeros((2, 2))) == {}


class TestSparsification:
    def test_perfect_uncertainty_matches_oracle(self):
        e = np.array([0.1, 0.5, 2.0, 3.0])
        s, o = sm.sparsification_curves(e, uncertainty=e * 7)
        np.testing.assert_allclose(s, o)
        assert sm.ause(e, e * 7) == pytest.approx(0.0)

    def test_constructed_curve(self):
        # errors 1, 2, 3, 4; uncertainty ranks them reversed (worst possible), steps=4
        e = np.array([1.0, 2.0, 3.0, 4.0])
        s, o = sm.sparsification_curves(e, uncertainty=-e, steps=4)
        # kept after removing 0, 1, 2, 3 pixels: by uncertainty keeps the largest errors
        np.testing.assert_allclose(s * 2.5, [2.5, 3.0, 3.5, 4.0])
        np.testing.assert_allclose(o * 2.5, [2.5, 2.0, 1.5, 1.0])
        assert sm.ause(e, -e, steps=4) == pytest.approx(np.mean([0, 1, 2, 3]) / 2.5)

    def test_half_criterion_on_constructed_example(self):
        # half the pixels are exact and confident, the other half wrong and unsure → S(50 %) = 0
        e = np.r_[np.zeros(50), np.ones(50)]
        u = np.r_[np.full(50, 0.1), np.full(50, 1.0)]
        gt = np.full((1, 100), 5.0)
        m = sm.pair_metrics(gt + e[None], np.ones((1, 100), bool), gt, uncertainty=u[None])
        assert m["sparsification_half"] == pytest.approx(0.0)
        assert m["ause"] == pytest.approx(0.0)

    def test_random_uncertainty_is_far_from_oracle(self):
        rng = np.random.default_rng(0)
        e = rng.exponential(size=2000)
        assert sm.ause(e, rng.random(2000)) > 0.4
        assert sm.ause(e, e + 0.1 * rng.random(2000)) < 0.05


class TestLowTexture:
    def test_flat_and_textured(self):
        img = np.full((40, 40, 3), 100, np.uint8)
        img[:, 20:] = np.random.default_rng(1).integers(0, 255, (40, 20, 3))
        m = sm.low_texture_mask(img)
        assert m[:, :14].all() and not m[:, 26:].any()


class TestAggregate:
    def test_each_image_weighs_the_same_and_missing_subsets_are_skipped(self):
        out = sm.aggregate([{"mae": 1.0, "pixels": 10}, {"mae": 3.0, "pixels": 1000}, {}])
        assert out["mae"] == pytest.approx(2.0) and out["images"] == 2
