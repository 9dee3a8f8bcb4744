"""tools/alignment_scale_bias.py: exact depths give the exact motion; noisy depths weighted by their own
noise shorten it, and weights from the true depth do not (the bias the tool measures)."""

import pytest


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("alignment_scale_bias")


def test_exact_depths_give_the_exact_step(tool):
    r = tool.translation_ratio(0.0, trials=3, n=200, true_covariance=False)
    assert r["aligned"] == 3 and r["mean"] == pytest.approx(1.0, abs=1e-4)


def test_own_noisy_depth_in_the_covariance_shortens_the_step(tool):
    own = tool.translation_ratio(0.6, trials=12, n=300, true_covariance=False)
    true = tool.translation_ratio(0.6, trials=12, n=300, true_covariance=True)
    # measured with 40 trials: 0.952 against 1.008
    assert own["mean"] < 0.975 and abs(true["mean"] - 1.0) < 0.02 and own["mean"] < true["mean"] - 0.03


def test_disparity_residuals_remove_most_of_the_bias(tool):
    own = tool.translation_ratio(0.6, trials=12, n=300, true_covariance=False)
    disp = tool.translation_ratio(0.6, trials=12, n=300, true_covariance=False, disparity_residuals=True)
    # measured with 40 trials: 0.952 against 0.992
    assert abs(disp["mean"] - 1.0) < 0.02 and disp["mean"] > own["mean"] + 0.025
