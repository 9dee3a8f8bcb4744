"""Tiny analytic training data for the normal tests: an ERP camera inside a textured box room.

Every ray hits one of the six walls; its normal is the wall's inward axis (facing the camera),
its colour a per-wall base colour times a checkerboard on the wall, so the normal is learnable
from the image.  ``write_box_pairs`` writes such images as an ``omnivo.io.pairs`` folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from box_caster import cast_box
from omnivo.geometry.erp import ray_grid
from omnivo.geometry.normals import cam_to_heading_aligned_map
from omnivo.geometry.spherical_stereo import depth_to_disparity_px
from omnivo.io.pairs import PairSample, prepare_pairs_folder, write_pair, write_pairs_index

WALL_COLOURS = np.array([[200, 60, 60], [60, 200, 60], [60, 60, 200],
                         [200, 200, 60], [60, 200, 200], [200, 60, 200]], dtype=np.float64)
CHECKER_M = 0.5
BASELINE = 0.2


def box_room(height: int, width: int, rng: np.random.Generator, fov_deg=None):
    """→ (image (H, W, 3) uint8, normals_cam (H, W, 3) float32, depth (H, W) float32)."""
    rays = ray_grid(height, width, fov_deg)
    half = rng.uniform(1.5, 3.0, size=3)
    centre = rng.uniform(-0.5, 0.5, size=3) * half
    t, axis, normals = cast_box(centre, rays, -half, half)
    sign = -np.take_along_axis(normals, axis[..., None], -1)[..., 0]   # the ray's direction on that axis
    points = centre + rays * t[..., None]
    checker = (np.floor(points / CHECKER_M).sum(-1) % 2) * 0.5 + 0.5
    wall = axis * 2 + (sign > 0)
    image = (WALL_COLOURS[wall] * checker[..., None]).clip(0, 255).astype(np.uint8)
    return image, normals.astype(np.float32), t.astype(np.float32)


def write_box_pairs(root: Path, count: int, height: int, width: int, seed: int) -> Path:
    """A pairs folder of ``count`` box rooms (bottom = top image; only bottom + normals matter here)."""
    rng = np.random.default_rng(seed)
    prepare_pairs_folder(root)
    for i in range(count):
        image, normals, depth = box_room(height, width, rng)
        valid = np.ones(depth.shape, bool)
        write_pair(root, i, PairSample(
            top=image, bottom=image, depth=depth, disparity=depth_to_disparity_px(depth, BASELINE, None),
            valid=valid, visible=valid, normals=normals, normals_ha=cam_to_heading_aligned_map(normals),
            meta={"seed": seed, "index": i}))
    write_pairs_index(root, count, width, height, None, {"generator": "tests box_room", "seed": seed})
    return root
