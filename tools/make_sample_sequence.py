"""Write sequences/sample: a tiny committed sequence so that `make demo` works without ../shared.

A textured spherical room seen by the top-bottom rig while it moves forward; both images are ray
cast from their own camera centre (top = bottom + (0, -B, 0), CONVENTIONS.md), so they form a
consistent stereo pair.  Ground-truth poses are written; the output is deterministic.
Run: .venv/bin/python tools/make_sample_sequence.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from omnivo.geometry.erp import pixel_to_ray
from omnivo.geometry.poses import make_pose
from omnivo.io.calib import Calib
from omnivo.io.sequence import SequenceWriter

OUT = Path(__file__).resolve().parents[1] / "sequences" / "sample"
HEIGHT, WIDTH = 64, 128
FRAMES = 3
BASELINE_M = 0.2
FPS = 10.0
ROOM_RADIUS_M = 3.0
STEP_M = 0.1
CHECKER_DEG = 15.0


def texture(rays_world: np.ndarray) -> np.ndarray:
    """Colour of the room wall in the direction of rays_world (*, 3) from the room centre → (*, 3) uint8."""
    lon = np.degrees(np.arctan2(rays_world[..., 0], rays_world[..., 2]))
    lat = np.degrees(np.arcsin(np.clip(rays_world[..., 1], -1, 1)))
    checker = (np.floor(lon / CHECKER_DEG) + np.floor(lat / CHECKER_DEG)) % 2
    red = 60 + 150 * checker
    green = 128 + 100 * np.sin(np.radians(lon) * 3)
    blue = 128 + 100 * np.cos(np.radians(lat) * 2)
    return np.stack([red, green, blue], axis=-1).astype(np.uint8)


def render(centre_world: np.ndarray) -> np.ndarray:
    """ERP image of the room from a camera at centre_world (world axes = camera axes)."""
    u, v = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    d = pixel_to_ray(u, v, WIDTH, HEIGHT)
    # Hit point on the sphere |c + t d| = R, t > 0.
    b = np.sum(d * centre_world, axis=-1)
    t = -b + np.sqrt(b**2 - (centre_world @ centre_world - ROOM_RADIUS_M**2))
    hit = centre_world + t[..., None] * d
    return texture(hit / ROOM_RADIUS_M)


def main() -> None:
    with SequenceWriter(OUT, Calib(BASELINE_M, fps=FPS, name="sample", notes="made by tools/make_sample_sequence.py"),
                        overwrite=True) as w:
        for i in range(FRAMES):
            bottom_centre = np.array([0.0, 0.0, i * STEP_M])
            top_centre = bottom_centre + np.array([0.0, -BASELINE_M, 0.0])
            w.add(render(top_centre), render(bottom_centre), pose=make_pose(np.eye(3), bottom_centre))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
