"""tools/normal_breakdown.py: the rig tilt from a pose and the pooling of per-image errors by group."""

import numpy as np
import pytest

from omnivo.eval.normal_metrics import NormalMetricsAccumulator
from omnivo.geometry.poses import exp_so3, make_pose


def _image(pixels: int, error_deg: float) -> NormalMetricsAccumulator:
    """The accumulator of an image whose ``pixels`` predictions are all ``error_deg`` off."""
    a = np.radians(error_deg)
    acc = NormalMetricsAccumulator()
    acc.add(np.tile([np.sin(a), 0.0, np.cos(a)], (pixels, 1)), np.tile([0.0, 0.0, 1.0], (pixels, 1)))
    return acc


@pytest.fixture(scope="module")
def tool(load_tool):
    return load_tool("normal_breakdown")


class TestTilt:
    def test_known_angles(self, tool):
        assert tool.tilt_deg(np.eye(4)) == pytest.approx(0.0)
        yaw_only = make_pose(exp_so3(np.array([0.0, 1.2, 0.0])), np.zeros(3))
        assert tool.tilt_deg(yaw_only) == pytest.approx(0.0, abs=1e-6)
        rolled = make_pose(exp_so3(np.array([0.0, 0.0, np.radians(30.0)])), np.ones(3))
        assert tool.tilt_deg(rolled) == pytest.approx(30.0)
        upside_down = make_pose(exp_so3(np.array([np.pi, 0.0, 0.0])), np.zeros(3))
        assert tool.tilt_deg(upside_down) == pytest.approx(0.0, abs=1e-6)  # the sign of the axis is ignored


class TestGroups:
    def test_pooled_over_pixels(self, tool):
        rows = [{"tilt_deg": 5.0, "kind": "indoor", "metrics": _image(100, 10.0)},
                {"tilt_deg": 10.0, "kind": "chaotic", "metrics": _image(300, 20.0)},
                {"tilt_deg": 40.0, "kind": "indoor", "metrics": _image(100, 30.0)},
                {"tilt_deg": 20.0, "kind": "outdoor", "metrics": NormalMetricsAccumulator()}]  # no GT pixel
        g = tool.group_rows(rows)
        assert set(g) == {"tilt 0-15 deg", "tilt 30-45 deg", "kind chaotic", "kind indoor"}
        assert g["tilt 0-15 deg"]["images"] == 2
        assert g["tilt 0-15 deg"]["mean_deg"] == pytest.approx(7000.0 / 400)  # pixel-weighted, not 15.0
        assert g["tilt 0-15 deg"]["within_11.5_pct"] == pytest.approx(25.0)
        assert g["kind indoor"]["mean_deg"] == pytest.approx(20.0)
