"""Outdoor scenes: a yard (ground, paths) ringed by building blocks, with trees, poles and props.

Camera free space is the yard above the ground; the sky (a realistic style) is seen where rays
miss, and its sun is the main (directional) light.
"""

from __future__ import annotations

import numpy as np

from .furniture import OUTDOOR_OBJECTS
from .scenes import Light, Region, Scene, SceneBuilder, warm_white
from .shapes import box, primitive, yaw_rotation
from .sky import make_sky

YARD_HALF = (6.0, 14.0)
"""Half size range (m) of the square yard where cameras go."""
GROUND_HALF = 150.0
BUILDING_COUNT = (4, 11)
PROP_COUNT = (8, 26)
CAMERA_HEIGHT = (0.3, 3.0)
"""Free-space heights (m above the ground) for cameras."""
PROP_WEIGHTS = {"tree": 4, "pole": 2, "bench": 1, "car": 1, "rock": 2, "bollard": 2, "crates": 1,
                "barrel": 1, "sculpture": 1}


def _buildings(sb: SceneBuilder, rng, half: float) -> None:
    n = int(rng.integers(*BUILDING_COUNT))
    for k in range(n):
        ang = 2 * np.pi * (k + rng.uniform(-0.3, 0.3)) / n
        w, d, h = rng.uniform(5.0, 16.0), rng.uniform(5.0, 12.0), rng.uniform(3.0, 20.0)
        dist = half + d / 2 + rng.uniform(1.0, 8.0)
        c = np.array([np.sin(ang) * dist, 0.0, np.cos(ang) * dist])
        R = yaw_rotation(ang)
        mat = sb.material("building")
        sb.add(box((w, h, d), (0.0, -h / 2, 0.0)).transformed(R=R, t=c), mat)
        if rng.random() < 0.4:
            roof = primitive("cone", 4).transformed(R=yaw_rotation(np.pi / 4),
                                                    scale=(w / np.sqrt(2), rng.uniform(1.0, 3.0) / 2, d / np.sqrt(2)))
            lo, hi = roof.bounds
            sb.add(roof.transformed(t=(0.0, -h - hi[1], 0.0)).transformed(R=R, t=c), sb.material("building"))


def _paths(sb: SceneBuilder, rng, half: float) -> None:
    for _ in range(int(rng.integers(0, 3))):
        length, width = rng.uniform(2 * half, 4 * half), rng.uniform(1.5, 5.0)
        c = np.array([rng.uniform(-half, half), -0.005, rng.uniform(-half, half)])
        sb.add(box((width, 0.01, length), (0.0, 0.0, 0.0)).transformed(R=yaw_rotation(rng.uniform(0, np.pi)), t=c),
               sb.material("ground"))


def _props(sb: SceneBuilder, rng, half: float) -> None:
    names = list(PROP_WEIGHTS)
    p = np.array([PROP_WEIGHTS[n] for n in names], dtype=np.float64)
    placed: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(*PROP_COUNT))):
        obj = OUTDOOR_OBJECTS[names[rng.choice(len(names), p=p / p.sum())]](rng)
        r = float(np.hypot(*obj.half_extent))
        for _try in range(6):
            x, z = rng.uniform(-half - 3, half + 3, 2)
            if all(np.hypot(x - px, z - pz) > r + pr + 0.3 for px, pz, pr in placed):
                sb.add_object(obj, yaw_rotation(rng.uniform(-np.pi, np.pi)), np.array([x, 0.0, z]))
                placed.append((x, z, r))
                break


def outdoor_scene(rng: np.random.Generator) -> Scene:
    """A random yard (see module doc)."""
    sb = SceneBuilder(rng)
    half = rng.uniform(*YARD_HALF)
    sb.add(box((2 * GROUND_HALF, 1.0, 2 * GROUND_HALF), (0.0, 0.5, 0.0)), sb.material("ground"))
    _paths(sb, rng, half)
    _buildings(sb, rng, half)
    _props(sb, rng, half)
    sky = make_sky(rng, realistic=True)
    sb.lights.append(Light(color=warm_white(rng, rng.uniform(1.8, 3.0)), direction=sky.sun_dir))
    if rng.random() < 0.5:
        fill = -sky.sun_dir * np.array([1.0, -1.0, 1.0])
        sb.lights.append(Light(color=warm_white(rng, rng.uniform(0.2, 0.5)),
                               direction=(fill / np.linalg.norm(fill)).astype(np.float32)))
    sb.regions.append(Region(np.array([-half, -CAMERA_HEIGHT[1], -half]), np.array([half, -CAMERA_HEIGHT[0], half])))
    return sb.build("outdoor", sky, ambient=(sky.zenith * 0.3 + sky.horizon * 0.3 + 0.05).astype(np.float32))
