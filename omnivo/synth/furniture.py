"""Composite objects built from primitives: furniture for rooms, props for yards.

Every builder takes a Generator and returns an ``Object``: parts (mesh, material slot) in a
local frame whose floor is y = 0 (objects extend upwards, to −y) and whose footprint is
centred on the origin, plus the footprint's half extents (x, z) for placement.  The scene
draws one material per slot (e.g. a table's top and its legs differ).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .shapes import Mesh, box, displace, primitive, random_shape, standing, subdivide, taper

Part = tuple[Mesh, int]


@dataclass(frozen=True)
class Object:
    """A composite object: parts (mesh, material slot) and footprint half extents (x, z) in metres."""

    parts: list[Part]
    half_extent: tuple[float, float]
    slots: tuple[str, ...]
    """Surface use of each slot for material choice (see ``materials.families_for``)."""


def _legs(rng, half_w: float, half_d: float, height: float, inset: float, round_legs: bool) -> list[Mesh]:
    r = rng.uniform(0.02, 0.035)
    out = []
    for sx in (-1, 1):
        for sz in (-1, 1):
            base = (sx * (half_w - inset), 0.0, sz * (half_d - inset))
            out.append(standing("cylinder", r, height, base, 8) if round_legs
                       else box((2 * r, height, 2 * r), (base[0], -height / 2, base[2])))
    return out


def table(rng) -> Object:
    w, d, h = rng.uniform(0.8, 1.8), rng.uniform(0.6, 1.0), rng.uniform(0.7, 0.78)
    t = rng.uniform(0.025, 0.05)
    parts = [(box((w, t, d), (0, -h + t / 2, 0)), 0)]
    parts += [(m, 1) for m in _legs(rng, w / 2, d / 2, h - t, 0.06, bool(rng.integers(2)))]
    if rng.random() < 0.6:
        parts += [(random_shape(rng, rng.uniform(0.1, 0.3)).transformed(
            t=(rng.uniform(-w / 3, w / 3), -h - 0.15, rng.uniform(-d / 3, d / 3))), 2)]
    return Object(parts, (w / 2, d / 2), ("object", "object", "object"))


def chair(rng) -> Object:
    s, h = rng.uniform(0.4, 0.5), rng.uniform(0.42, 0.48)
    back = rng.uniform(0.35, 0.5)
    parts = [(box((s, 0.04, s), (0, -h, 0)), 0), (box((s, back, 0.03), (0, -h - back / 2, -s / 2 + 0.015)), 0)]
    parts += [(m, 1) for m in _legs(rng, s / 2, s / 2, h - 0.02, 0.03, bool(rng.integers(2)))]
    return Object(parts, (s / 2, s / 2), ("object", "object"))


def shelf(rng) -> Object:
    w, d, h = rng.uniform(0.6, 1.4), rng.uniform(0.28, 0.4), rng.uniform(1.0, 2.0)
    t = 0.025
    parts = [(box((t, h, d), (sx * (w / 2 - t / 2), -h / 2, 0)), 0) for sx in (-1, 1)]
    parts.append((box((w, h, 0.01), (0, -h / 2, -d / 2 + 0.005)), 0))
    n = int(rng.integers(3, 6))
    for k in range(n + 1):
        y = -0.03 - k * (h - 0.06) / n
        parts.append((box((w - 2 * t, t, d), (0, y, 0)), 0))
        if k < n:
            for _ in range(int(rng.integers(0, 4))):
                bw, bh = rng.uniform(0.05, 0.25), rng.uniform(0.1, min(0.3, (h - 0.06) / n - 0.03))
                x = rng.uniform(-w / 2 + t + bw / 2, w / 2 - t - bw / 2)
                parts.append((box((bw, bh, d * rng.uniform(0.5, 0.9)), (x, y - t / 2 - bh / 2, 0.01)), 1 + k % 2))
    return Object(parts, (w / 2, d / 2), ("object", "object", "object"))


def cabinet(rng) -> Object:
    w, d, h = rng.uniform(0.5, 1.6), rng.uniform(0.4, 0.6), rng.uniform(0.5, 1.2)
    parts = [(box((w, h - 0.08, d), (0, -(h + 0.08) / 2, 0)), 0), (box((w - 0.04, 0.08, d - 0.04), (0, -0.04, 0)), 1)]
    doors = int(rng.integers(1, 4))
    for k in range(doors):
        x = -w / 2 + (k + 0.5) * w / doors
        parts.append((box((w / doors - 0.02, h - 0.12, 0.015), (x, -(h + 0.08) / 2, d / 2 + 0.007)), 1))
    return Object(parts, (w / 2, d / 2 + 0.02), ("object", "object"))


def bed(rng) -> Object:
    w, length = rng.uniform(0.9, 1.8), rng.uniform(1.9, 2.1)
    parts = [(box((w, 0.3, length), (0, -0.15, 0)), 0), (box((w - 0.04, 0.2, length - 0.05), (0, -0.4, 0.01)), 1),
             (box((w, 0.9, 0.05), (0, -0.45, -length / 2)), 0)]
    pillow = primitive("ellipsoid", 12).transformed(scale=(w * 0.35, 0.07, 0.2))
    parts.append((pillow.transformed(t=(0, -0.56, -length / 2 + 0.3)), 2))
    return Object(parts, (w / 2, length / 2), ("object", "object", "object"))


def sofa(rng) -> Object:
    w, d = rng.uniform(1.4, 2.4), rng.uniform(0.8, 1.0)
    parts = [(box((w, 0.42, d), (0, -0.21, 0)), 0), (box((w, 0.45, 0.2), (0, -0.64, -d / 2 + 0.1)), 0)]
    parts += [(box((0.18, 0.25, d), (sx * (w / 2 - 0.09), -0.54, 0)), 0) for sx in (-1, 1)]
    parts += [(box((w / 2 - 0.2, 0.12, d - 0.25), (sx * (w / 4 - 0.05), -0.48, 0.1)), 1) for sx in (-1, 1)]
    return Object(parts, (w / 2, d / 2), ("object", "object"))


def lamp(rng) -> Object:
    h = rng.uniform(1.2, 1.8)
    shade = taper(primitive("cylinder", 16).transformed(scale=(0.2, 0.13, 0.2)), -0.5)
    parts = [(standing("cylinder", 0.15, 0.03, (0, 0, 0)), 0), (standing("cylinder", 0.015, h, (0, 0, 0), 8), 0),
             (shade.transformed(t=(0, -h, 0)), 1)]
    return Object(parts, (0.2, 0.2), ("object", "object"))


def plant(rng) -> Object:
    pot_h, r = rng.uniform(0.25, 0.5), rng.uniform(0.12, 0.25)
    pot = taper(standing("cylinder", r, pot_h, (0, 0, 0)), 0.3)
    size = rng.uniform(0.4, 0.9)
    leaves = displace(subdivide(primitive("icosahedron"), 2), 0.25, 1.5, rng).transformed(scale=size / 2)
    parts = [(pot, 0), (leaves.transformed(t=(0, -pot_h - size * 0.4, 0)), 1)]
    return Object(parts, (max(r, size / 2), max(r, size / 2)), ("object", "plant"))


def crates(rng) -> Object:
    parts, y, s0 = [], 0.0, rng.uniform(0.3, 0.7)
    for k in range(int(rng.integers(1, 4))):
        s = s0 * rng.uniform(0.6, 1.0) ** k
        parts.append((box((s, s * rng.uniform(0.6, 1.0), s), (0, y - s / 2, 0), rng.uniform(-0.4, 0.4)), k % 2))
        y -= s * 0.95
    return Object(parts, (s0 * 0.75, s0 * 0.75), ("object", "object"))


def barrel(rng) -> Object:
    r, h = rng.uniform(0.15, 0.35), rng.uniform(0.4, 1.0)
    return Object([(standing("cylinder", r, h, (0, 0, 0), 20), 0)], (r, r), ("object",))


def sculpture(rng) -> Object:
    ped = rng.uniform(0.6, 1.0)
    s = rng.uniform(0.3, 0.7)
    parts = [(box((0.4, ped, 0.4), (0, -ped / 2, 0)), 0), (random_shape(rng, s).transformed(t=(0, -ped - s / 2, 0)), 1)]
    return Object(parts, (max(0.2, s / 2), max(0.2, s / 2)), ("object", "object"))


def rug(rng) -> Object:
    w, d = rng.uniform(1.0, 2.5), rng.uniform(0.8, 2.0)
    return Object([(box((w, 0.01, d), (0, -0.005, 0)), 0)], (0.0, 0.0), ("floor",))


INDOOR_OBJECTS: dict[str, Callable[[np.random.Generator], Object]] = {
    "table": table, "chair": chair, "shelf": shelf, "cabinet": cabinet, "bed": bed, "sofa": sofa,
    "lamp": lamp, "plant": plant, "crates": crates, "barrel": barrel, "sculpture": sculpture,
}
"""Furniture-like objects that rest on a room's floor."""


def tree(rng) -> Object:
    h, r = rng.uniform(2.0, 6.0), rng.uniform(0.08, 0.25)
    trunk = taper(standing("cylinder", r, h * 0.6, (0, 0, 0), 12), -0.4)
    parts: list[Part] = [(trunk, 0)]
    if rng.random() < 0.35:  # conifer: stacked cones
        for k in range(3):
            cr = h * (0.3 - 0.07 * k)
            parts.append((standing("cone", cr, h * 0.35, (0, -h * (0.3 + 0.18 * k), 0), 14), 1))
        spread = h * 0.3
    else:
        spread = 0.0
        for _ in range(int(rng.integers(1, 4))):
            c = rng.uniform(0.8, 1.6) * h * 0.2
            blob = displace(subdivide(primitive("icosahedron"), 2), 0.2, 1.2, rng).transformed(scale=c)
            off = rng.uniform(-0.4, 0.4, 3) * c
            parts.append((blob.transformed(t=(off[0], -h * 0.7 + off[1], off[2])), 1))
            spread = max(spread, c + abs(off[0]), c + abs(off[2]))
    return Object(parts, (spread, spread), ("plant", "plant"))


def pole(rng) -> Object:
    h = rng.uniform(2.5, 5.0)
    parts = [(standing("cylinder", rng.uniform(0.04, 0.1), h, (0, 0, 0), 10), 0)]
    if rng.random() < 0.6:
        parts.append((box((0.5, 0.15, 0.25), (0.2, -h, 0)), 1))
    return Object(parts, (0.3, 0.3), ("object", "object"))


def bench(rng) -> Object:
    w = rng.uniform(1.2, 2.0)
    parts = [(box((w, 0.05, 0.4), (0, -0.45, 0)), 0), (box((w, 0.3, 0.04), (0, -0.75, -0.2)), 0)]
    parts += [(box((0.06, 0.43, 0.35), (sx * (w / 2 - 0.1), -0.215, 0)), 1) for sx in (-1, 1)]
    return Object(parts, (w / 2, 0.25), ("object", "object"))


def car(rng) -> Object:
    length, w = rng.uniform(3.5, 4.8), rng.uniform(1.6, 1.9)
    parts = [(box((w, 0.7, length), (0, -0.65, 0)), 0),
             (taper(box((w * 0.9, 0.55, length * 0.55), (0, 0, 0)), -0.3).transformed(t=(0, -1.27, -0.1)), 1)]
    wheel = primitive("cylinder", 16).transformed(scale=(0.32, 0.12, 0.32))
    rot = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for sx in (-1, 1):
        for sz in (-1, 1):
            parts.append((wheel.transformed(R=rot, t=(sx * w / 2, -0.32, sz * length * 0.32)), 2))
    return Object(parts, (w / 2 + 0.1, length / 2), ("object", "object", "object"))


def rock(rng) -> Object:
    s = rng.uniform(0.3, 1.5)
    m = displace(subdivide(primitive("icosahedron"), 2), 0.3, 1.0, rng).transformed(scale=(s, s * 0.6, s * 0.8))
    return Object([(m.transformed(t=(0, -s * 0.4, 0)), 0)], (s, s), ("ground",))


def bollard(rng) -> Object:
    r, h = rng.uniform(0.08, 0.25), rng.uniform(0.5, 1.1)
    return Object([(standing("capsule" if rng.random() < 0.5 else "cylinder", r, h, (0, 0, 0), 14), 0)],
                  (r, r), ("object",))


OUTDOOR_OBJECTS: dict[str, Callable[[np.random.Generator], Object]] = {
    "tree": tree, "pole": pole, "bench": bench, "car": car, "rock": rock, "bollard": bollard,
    "crates": crates, "barrel": barrel, "sculpture": sculpture,
}
"""Props that stand on the ground of a yard."""
