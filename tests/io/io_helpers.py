"""Small synthetic data for the io tests."""

from __future__ import annotations

import numpy as np

from omnivo.geometry.poses import exp_so3, make_pose

HEIGHT, WIDTH = 8, 16


def random_image(rng, height=HEIGHT, width=WIDTH) -> np.ndarray:
    return rng.integers(0, 256, (height, width, 3), dtype=np.uint8)


def random_poses(rng, n: int) -> np.ndarray:
    return make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3)) * 5.0)
