"""The one ray caster of the tests' box rooms (a test helper, not a test module).

``tests/`` is on ``sys.path`` (its conftest.py), so every test package imports it as
``from box_caster import cast_box``.  The vo, stereo, geometry and training test scenes are all
axis-aligned box rooms seen from inside; they differ only in how they shade the walls.
"""

from __future__ import annotations

import numpy as np


def cast_box(origins, dirs, lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays from inside the box [lo, hi] (3,): origins (3,) or (*, 3), directions dirs (*, 3).

    Returns ``(t (*), axis (*), normal (*, 3))``: the distance along dirs to the first wall (per unit
    of dirs), the axis (0, 1, 2) of that wall and its unit normal pointing into the room.
    """
    origins, dirs = np.asarray(origins, np.float64), np.asarray(dirs, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(dirs > 0, np.asarray(hi, np.float64), np.asarray(lo, np.float64))
        t_axis = np.where(dirs != 0, (bound - origins) / dirs, np.inf)
    axis = np.argmin(t_axis, axis=-1)
    t = np.take_along_axis(t_axis, axis[..., None], axis=-1)[..., 0]
    d_axis = np.take_along_axis(dirs, axis[..., None], axis=-1)[..., 0]
    normal = -np.sign(d_axis)[..., None] * np.eye(3)[axis]
    return t, axis, normal
