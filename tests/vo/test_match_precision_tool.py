"""tools/match_precision.py: match errors and pair pose errors against ray-cast truth (box room)."""

import json

import numpy as np
import pytest

from omnivo.geometry.poses import exp_so3, make_pose
from vo_scene import BoxRoom, smooth_trajectory, write_sequence

WIDTH = 256


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("match_precision")


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    room = BoxRoom(half_size=(4.0, 1.5, 5.0))
    return write_sequence(tmp_path_factory.mktemp("mp") / "box", room, smooth_trajectory(6), WIDTH // 2, WIDTH)


class TestAnglePx:
    def test_known_angle(self, tool):
        a = np.array([[0.0, 0.0, 1.0]])
        b = exp_so3(np.array([0.0, 3 * 2 * np.pi / WIDTH, 0.0])) @ a[0]
        assert tool.angle_px(a, b[None], WIDTH)[0] == pytest.approx(3.0, rel=1e-6)


class TestPerturb:
    def test_per_axis_sigma(self, tool):
        rays = np.tile([0.0, 0.0, 1.0], (20000, 1))
        noisy = tool.perturb(rays, 0.5, WIDTH, np.random.default_rng(1))
        np.testing.assert_allclose(np.linalg.norm(noisy, axis=1), 1.0, atol=1e-12)
        # the angle of a 2D isotropic Gaussian offset is Rayleigh distributed: mean σ·√(π/2)
        assert tool.angle_px(rays, noisy, WIDTH).mean() == pytest.approx(0.5 * np.sqrt(np.pi / 2), rel=0.02)


class TestPoseError:
    def test_known_error(self, tool):
        T_true = make_pose(exp_so3(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
        delta = make_pose(exp_so3(np.array([0.0, 0.0, np.radians(0.5)])), np.array([0.003, 0.0, 0.004]))
        t, r = tool.pose_error(T_true @ delta, T_true)
        assert t == pytest.approx(0.005, rel=1e-9) and r == pytest.approx(0.5, rel=1e-6)


class TestOverrides:
    def test_nested_values(self, tool):
        assert tool.parse_overrides(["matching.grid_cells=20", "lifting.filter=false"]) == \
            {"matching": {"grid_cells": 20}, "lifting": {"filter": False}}

    def test_bad_item(self, tool):
        with pytest.raises(SystemExit):
            tool.parse_overrides(["matching.grid_cells"])


class TestNearDepthEdge:
    def test_step(self, tool):
        from omnivo.geometry.erp import pixel_to_ray

        depth = np.full((64, 128), 1.0, np.float32)
        depth[:, 64:] = 3.0
        rays = pixel_to_ray(np.array([63.0, 20.0, 100.0]), np.array([32.0, 32.0, 32.0]), 128, 64)
        assert tool.near_depth_edge(rays, depth).tolist() == [True, False, False]


class TestOnABoxRoom:
    def test_figures(self, tool, seq, tmp_path):
        out = tmp_path / "mp"
        assert tool.main([str(seq), "--pairs", "3", "--noise", "0.1", "1.0", "--out", str(out)]) == 0
        r = json.loads(out.with_suffix(".json").read_text())["results"][0]
        assert r["pairs"] == 3 and r["erp_width"] == WIDTH
        m = r["match_error_px"]["all"]
        assert m["matches"] > 100 and m["median"] < 0.3
        p = {k: v["translation_rmse_mm"] for k, v in r["pair_pose_error"].items()}
        assert set(p) == {"actual", "exact", "exact+0.1px", "exact+1px"}
        assert p["exact"] < 0.1 < p["exact+1px"]  # exact end rays: only the bilinear depth's error is left
        assert p["exact"] < p["exact+0.1px"] < p["exact+1px"]
        assert p["actual"] > p["exact"]
        assert "translation mm" in out.with_suffix(".md").read_text()
