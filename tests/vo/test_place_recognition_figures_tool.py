"""tools/place_recognition_figures.py: the precision-recall figures from top-1 scores."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("place_recognition_figures")


class TestPrCurve:
    def test_known_values(self, tool):
        # ranked by score: right, right, wrong, right, wrong; 4 queries revisit (one never ranked right)
        c = tool.pr_curve(score=[0.9, 0.8, 0.7, 0.6, 0.5], right=[True, True, False, True, False],
                          revisit=[True, True, True, True, True])
        np.testing.assert_allclose(c["precision"], [1, 1, 2 / 3, 0.75, 0.6], atol=1e-4)
        np.testing.assert_allclose(c["recall"], [0.2, 0.4, 0.4, 0.6, 0.6], atol=1e-4)
        assert c["recall_at_100_precision"] == pytest.approx(0.4)
        assert c["threshold_at_100_precision"] == pytest.approx(0.8)
        assert c["average_precision"] == pytest.approx((1 + 1 + 0.75) / 5, abs=1e-4)
        assert c["top1_precision"] == pytest.approx(0.6)

    def test_a_wrong_best_score_gives_no_recall_at_full_precision(self, tool):
        c = tool.pr_curve(score=[0.9, 0.8], right=[False, True], revisit=[False, True])
        assert c["recall_at_100_precision"] == 0.0 and c["threshold_at_100_precision"] is None


class TestPooled:
    def test_near_misses_are_left_out_on_request(self, tool):
        q = {"score": [0.9, 0.8, 0.7], "right": [False, False, True], "revisit": [True, False, True],
             "distance_m": [0.7, 5.0, 0.2]}
        runs = {"a": {"queries": {"as_rendered": {"fourier": q}}}}
        assert tool.pooled(runs, "as_rendered", "fourier", ["a"])["score"] == [0.9, 0.8, 0.7]
        kept = tool.pooled(runs, "as_rendered", "fourier", ["a"], near_misses=False)
        assert kept == {"score": [0.8, 0.7], "right": [False, True], "revisit": [False, True]}


class TestRandomYaw:
    def test_never_a_multiple_of_a_quarter_turn(self, tool):
        rng = np.random.default_rng(0)
        cols = [tool.random_yaw_columns(16, rng) for _ in range(200)]
        assert all(0 < c < 16 and c % 4 for c in cols) and len(set(cols)) == 12
