"""tools/loop_figures.py: each loop's error in its own σ, the loop edges' residuals after optimisation,
and the scale figures (a trajectory shrunk uniformly: Sim(3) removes what SE(3) cannot)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from omnivo.geometry.poses import euler_rig_rotation, make_pose, retract
from omnivo.vo.loops import LoopResult

SIGMA = 0.01
"""The loops' translation σ (m); their rotation σ is 0.1 mrad."""
COV = np.diag([1e-4 ** 2] * 3 + [SIGMA ** 2] * 3)


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("loop_figures")


def circle(n=60, radius=2.0):
    """n ground-truth poses once round a circle, facing along it (T_world_cam, (n, 4, 4))."""
    a = 2 * np.pi * np.arange(n) / n
    return np.stack([make_pose(euler_rig_rotation(0.0, 0.0, math.degrees(t)),
                               np.array([radius * np.sin(t), 0.0, radius * np.cos(t)])) for t in a])


def loop(gt, query, match, delta=np.zeros(6)):
    """A loop between two ground-truth poses, its measurement perturbed by ``delta`` (ω, v)."""
    T = retract(np.linalg.inv(gt[match]) @ gt[query], delta)
    return LoopResult(query=query, match=match, similarity=1.0, yaw_deg=0.0, T_match_query=T, covariance=COV)


def summary(poses):
    n = len(poses)
    run = SimpleNamespace(indices=np.arange(n), poses=poses)
    return SimpleNamespace(run=run, poses=poses, timestamps=0.1 * np.arange(n),
                           evaluation=SimpleNamespace(est_xyz=poses[:, :3, 3]))


class TestLoopErrors:
    def test_an_error_of_three_sigma_in_one_axis(self, tool):
        gt = circle()
        e = tool.loop_errors([loop(gt, 50, 10, np.array([0, 0, 0, 3 * SIGMA, 0, 0]))], gt)[0]
        assert e["error_m"] == pytest.approx(3 * SIGMA, rel=1e-3)
        assert e["sigma_trans_m"] == pytest.approx(SIGMA)
        assert e["error_in_sigmas"] == pytest.approx(3 / math.sqrt(6), abs=0.01)


class TestLoopResiduals:
    def test_a_loop_the_graph_follows_has_no_residual_and_one_it_ignores_has_its_offset(self, tool):
        gt = circle()
        loops = [loop(gt, 50, 10), loop(gt, 55, 15, np.array([0, 0, 0, 0, 5 * SIGMA, 0]))]
        r = tool.loop_residuals(summary(gt), loops, robust_scale=3.0)
        assert r["loop_residual_whitened_median"] == pytest.approx(2.5, abs=0.01)   # median of 0 and 5
        assert r["loop_residual_beyond_kernel_share"] == 0.5


class TestScaleFigures:
    def test_a_uniformly_shrunk_trajectory_and_its_loops(self, tool):
        gt = circle()
        shrunk = gt.copy()
        shrunk[:, :3, 3] *= 0.8
        loops = [loop(shrunk, 50, 10), loop(shrunk, 40, 5)]
        f = tool.scale_figures(summary(shrunk), gt, loops)
        assert f["sim3_scale"] == pytest.approx(1.25, rel=1e-3)
        assert f["ate_sim3_m"] == pytest.approx(0.0, abs=1e-6)
        assert f["path_ratio_gt_over_estimate"] == pytest.approx(1.25, rel=1e-3)
        assert f["loop_translation_ratio_measured_over_gt"] == pytest.approx(0.8, rel=1e-3)

    def test_no_loops_no_loop_ratio(self, tool):
        gt = circle()
        assert tool.scale_figures(summary(gt), gt, [])["loop_translation_ratio_measured_over_gt"] is None


def test_each_set_of_settings_names_its_own_files(tool):
    assert tool.settings_tag(["alignment.residuals=auto"]) == "_set_alignment-residuals-auto"
    assert tool.settings_tag(["alignment.residuals=disparity"]) != tool.settings_tag(["alignment.residuals=auto"])
    assert tool.settings_tag(["a.b=1", "c=[1, 2]"]) == "_set_a-b-1_c-1-2"


def test_set_overrides_nested_config_keys(tool):
    cfg = tool.config(True, overrides={"alignment": {"residuals": "disparity"}})
    assert cfg.alignment.residuals == "disparity" and cfg.loops.enabled
    assert tool.config(False).alignment.residuals == "points" and not tool.config(False).loops.enabled
