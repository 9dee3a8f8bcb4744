"""Shared fixtures: analytic rendered pairs (module ``stereo_scene``) and a minimal calibration."""

from __future__ import annotations

import pytest

from omnivo.io.calib import Calib
from stereo_scene import Scene, render_pair

BASELINE = 0.3
"""Baseline (m) of the test pairs."""

ENCLOSING_RADIUS = 2.5
"""Radius (m) of the sphere centred on the bottom camera in the constant-depth scene."""


@pytest.fixture(scope="session")
def room_pair():
    """(top, bottom, gt_depth, gt_disparity, calib) of the box room with two spheres, 128×256."""
    top, bottom, depth, disp = render_pair(Scene(), BASELINE, 128, 256)
    return top, bottom, depth, disp, Calib(baseline=BASELINE)


@pytest.fixture(scope="session")
def sphere_pair():
    """A textured sphere of radius ENCLOSING_RADIUS around the bottom camera: depth = R everywhere."""
    scene = Scene(lo=(-50.0, -50.0, -50.0), hi=(50.0, 50.0, 50.0),
                  spheres=(((0.0, 0.0, 0.0), ENCLOSING_RADIUS),), texture_seed=3, texture_max_freq=20.0)
    top, bottom, depth, disp = render_pair(scene, BASELINE, 128, 256)
    return top, bottom, depth, disp, Calib(baseline=BASELINE)
