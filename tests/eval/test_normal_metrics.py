import math

import numpy as np
import pytest

from omnivo.eval.normal_metrics import (MAX_ERROR_DEG, NormalMetricsAccumulator, angular_error_deg,
                                        normal_metrics)


def _at_angles(deg):
    """Unit vectors at the given angles (deg) from +z, in the x-z plane, and +z as ground truth."""
    a = np.radians(np.asarray(deg, dtype=np.float64))
    return np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], -1), np.tile([0.0, 0.0, 1.0], (len(a), 1))


class TestAngularErrorDeg:
    def test_known_values_and_scale_invariance(self):
        pred, gt = _at_angles([0, 45, 90, 180])
        assert np.allclose(angular_error_deg(pred * 3, gt), [0, 45, 90, 180], atol=1e-9)

    def test_zero_prediction_counts_as_maximal_error(self):
        assert angular_error_deg(np.zeros(3), np.array([0, 0, 1.0])) == MAX_ERROR_DEG


class TestNormalMetrics:
    def test_hand_computed(self):
        pred, gt = _at_angles([1, 6, 10, 20, 40])
        m = normal_metrics(pred, gt)
        assert m.count == 5
        assert m.mean_deg == pytest.approx(77 / 5)
        assert m.rmse_deg == pytest.approx(math.sqrt((1 + 36 + 100 + 400 + 1600) / 5))
        assert m.within_pct == pytest.approx({5.0: 20, 7.5: 40, 11.5: 60, 22.5: 80, 30.0: 80})

    def test_threshold_is_strict(self):
        pred, gt = _at_angles([5.0])
        assert normal_metrics(pred, gt).within_pct[5.0] == 0.0

    def test_valid_mask_and_zero_ground_truth(self):
        pred, gt = _at_angles([2, 50, 3])
        gt[2] = 0  # invalid ground truth
        m = normal_metrics(pred, gt, valid=np.array([True, False, True]))
        assert m.count == 1 and m.mean_deg == pytest.approx(2)

    def test_accumulation_pools_pixels(self):
        acc = NormalMetricsAccumulator()
        acc.add(*_at_angles([10]))
        acc.add(*_at_angles([20, 30]))
        assert acc.result().mean_deg == pytest.approx(20) and acc.result().count == 3

    def test_merge_equals_adding_both(self):
        one, two = NormalMetricsAccumulator(), NormalMetricsAccumulator()
        one.add(*_at_angles([1, 6]))
        two.add(*_at_angles([10, 20, 40]))
        one.merge(two)
        assert one.result() == normal_metrics(*_at_angles([1, 6, 10, 20, 40]))
        with pytest.raises(ValueError, match="thresholds differ"):
            one.merge(NormalMetricsAccumulator(thresholds=(5.0,)))

    def test_empty_and_dict(self):
        m = NormalMetricsAccumulator().result()
        assert m.count == 0 and math.isnan(m.mean_deg)
        d = normal_metrics(*_at_angles([3])).to_dict()
        assert d["within_7.5_pct"] == 100 and d["count"] == 1
