"""Tiny synthetic sequences for the io tests (made with SequenceWriter, then edited per test)."""

from __future__ import annotations

import numpy as np
import pytest

from io_helpers import HEIGHT, WIDTH, random_image, random_poses
from omnivo.io.calib import Calib
from omnivo.io.sequence import SequenceWriter


@pytest.fixture
def make_sequence(tmp_path):
    """Factory: make_sequence(name, n=3, calib=None, times=False, poses=False, depth=False) → root."""

    def make(name="seq", n=3, calib=None, times=False, poses=False, depth=False, seed=0):
        rng = np.random.default_rng(seed)
        gt = random_poses(rng, n)
        root = tmp_path / name
        with SequenceWriter(root, calib or Calib(baseline=0.25)) as w:
            for i in range(n):
                w.add(
                    random_image(rng),
                    random_image(rng),
                    timestamp=1.5 + 0.1 * i if times else None,
                    pose=gt[i] if poses else None,
                    depth=rng.uniform(0.5, 9.0, (HEIGHT, WIDTH)) if depth else None,
                )
        return root

    return make
