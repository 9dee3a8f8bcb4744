"""omnivo.viz.plots: PNG figures of the right size without a display, and the view conventions."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from omnivo.errors import InputError
from omnivo.viz import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N = 50


def check_png(path):
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = imread(path)
    width, height = plots.FIGURE_SIZE_PX
    assert img.shape[:2] == (height, width)
    assert img[..., :3].std() > 0.01  # something was drawn


@pytest.fixture
def path_xyz():
    s = np.linspace(0, 2 * np.pi, N)
    ref = np.stack([np.cos(s), 0.1 * np.sin(2 * s), np.sin(s)], axis=-1)
    return ref, ref + 0.02 * np.stack([np.sin(5 * s)] * 3, axis=-1)


class TestViewAxes:
    def test_y_down_world(self):
        # The conventions' camera/world frame: ground plane x–z; up = −y, so the side view flips y.
        assert plots.view_axes("y-down") == ((0, 2, False), (0, 1, True))

    def test_z_up_world(self):
        assert plots.view_axes("z-up") == ((0, 1, False), (0, 2, False))

    @pytest.mark.parametrize("vertical", plots.VERTICALS)
    def test_top_view_is_not_mirrored(self, vertical):
        # Screen right × screen up must point at the viewer, who looks down from `up`.
        (h, v, flip), (side_h, side_v, side_flip) = plots.view_axes(vertical)
        e = np.eye(3)
        axis, points_up = "xyz".index(vertical[0]), vertical.endswith("-up")
        up_vec = e[axis] * (1 if points_up else -1)
        np.testing.assert_array_equal(np.cross(e[h], e[v] * (-1 if flip else 1)), up_vec)
        assert (side_h, side_v) == (h, axis) and side_flip == (not points_up)

    def test_bad_vertical(self):
        with pytest.raises(InputError, match="vertical must be one of"):
            plots.view_axes("-y")


class TestPlots:
    @pytest.mark.parametrize("view", ["top", "side"])
    def test_trajectory_view(self, tmp_path, path_xyz, view):
        path = plots.plot_trajectory_view(*path_xyz, tmp_path / "sub" / f"{view}.png", view=view)
        check_png(path)

    def test_relative_errors(self, tmp_path):
        t = np.arange(N - 1) * 0.1
        check_png(plots.plot_relative_errors(t, np.abs(np.sin(t)), t, np.abs(np.cos(t)), tmp_path / "rel.png"))

    def test_error_over_time(self, tmp_path):
        t = np.arange(N) * 0.1
        check_png(plots.plot_error_over_time(t, 0.01 + t**2, tmp_path / "ate.png"))

    def test_segment_errors(self, tmp_path):
        lengths = np.arange(1.0, 9.0)
        check_png(plots.plot_segment_errors(lengths, 2.0 / lengths, 50.0 / lengths, tmp_path / "seg.png",
                                            t_overall=0.6, r_overall=15.0))

    def test_bad_view(self, tmp_path, path_xyz):
        with pytest.raises(InputError, match="view"):
            plots.plot_trajectory_view(*path_xyz, tmp_path / "x.png", view="front")
