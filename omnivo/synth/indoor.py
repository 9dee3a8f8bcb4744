"""Indoor scenes: a floor plan of rooms and corridors, walls with doors and windows, furniture.

The floor plan is a rectangle split (binary space partition) into up to ``MAX_ROOMS`` rooms; a
``corridor`` plan splits a narrow strip off first.  Interior walls get doors, exterior walls may
get windows (then a ground plane and a sky lie outside).  Furniture-like objects rest on the
floor, the bigger ones against walls; doors are kept clear.  Walls and ceilings are mostly plain
(white or pastel, as in real rooms), with posters, skirting boards and accent walls.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .furniture import INDOOR_OBJECTS, rug
from .materials import make_material
from .scenes import Light, Region, Scene, SceneBuilder, warm_white
from .shapes import box, yaw_rotation
from .sky import make_sky

MAX_ROOMS = 3
DOOR_WIDTH = (0.8, 1.4)
DOOR_HEIGHT = (2.0, 2.2)
WINDOW_PROBABILITY = 0.4
"""Chance that an exterior wall segment gets a window."""
PLAIN_WALL_PROBABILITY = 0.65
"""Chance that the main wall material is a low-texture (plain) one."""
ACCENT_WALL_PROBABILITY = 0.25
WHITE_CEILING_PROBABILITY = 0.7
WALL_THICKNESS = (0.1, 0.2)
CEILING_HEIGHT = (2.5, 3.2)
CAMERA_MARGIN = 0.3
"""Free-space regions keep this distance (m) from walls, floor and ceiling."""
DOOR_CLEARANCE = 0.9
"""Depth (m) kept free of furniture on both sides of a door."""
MAX_FLOOR_COVER = 0.35
"""Furniture stops when it covers this share of a room's floor."""
SKIRTING = (0.08, 0.015)
"""Skirting board height and thickness (m)."""
PLAIN_FAMILIES = ("plain_white", "plain_paint", "plaster")
FLOOR_SKIN = 0.02
"""Thickness (m) of each room's own floor slab (its top face is the plane y = 0)."""


@dataclass(frozen=True)
class Rect:
    """Axis-aligned floor rectangle [x0, x1] × [z0, z1] (m)."""

    x0: float
    x1: float
    z0: float
    z1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.z1 - self.z0)

    def overlaps(self, o: "Rect") -> bool:
        return self.x0 < o.x1 and o.x0 < self.x1 and self.z0 < o.z1 and o.z0 < self.z1


@dataclass
class Wall:
    """A straight wall: along ``axis`` ("x": at z = c from a to b; "z": at x = c), with openings
    (centre, width, bottom height, top height)."""

    axis: str
    c: float
    a: float
    b: float
    exterior: bool
    openings: list[tuple[float, float, float, float]] = field(default_factory=list)


def _split(rng, rect: Rect, walls: list[Wall], narrow: bool) -> tuple[Rect, Rect]:
    along_x = (rect.x1 - rect.x0) >= (rect.z1 - rect.z0)
    lo, hi = (rect.x0, rect.x1) if along_x else (rect.z0, rect.z1)
    frac = rng.uniform(0.2, 0.3) if narrow else rng.uniform(0.35, 0.65)
    cut = lo + frac * (hi - lo)
    if along_x:
        wall = Wall("z", cut, rect.z0, rect.z1, False)
        parts = Rect(rect.x0, cut, rect.z0, rect.z1), Rect(cut, rect.x1, rect.z0, rect.z1)
    else:
        wall = Wall("x", cut, rect.x0, rect.x1, False)
        parts = Rect(rect.x0, rect.x1, rect.z0, cut), Rect(rect.x0, rect.x1, cut, rect.z1)
    walls.append(wall)
    return parts


def floor_plan(rng) -> tuple[Rect, list[Rect], list[Wall]]:
    """Footprint, rooms and interior walls (doors not yet cut)."""
    kind = ("room", "split", "corridor")[rng.integers(3)]
    if kind == "room":
        foot = Rect(0.0, rng.uniform(4.0, 8.0), 0.0, rng.uniform(4.0, 8.0))
        return foot, [foot], []
    foot = Rect(0.0, rng.uniform(7.0, 12.0), 0.0, rng.uniform(4.5, 8.0))
    walls: list[Wall] = []
    rooms = list(_split(rng, foot, walls, narrow=kind == "corridor"))
    if len(rooms) < MAX_ROOMS and rng.random() < 0.6:
        big = max(rooms, key=lambda r: r.area)
        rooms.remove(big)
        rooms += list(_split(rng, big, walls, narrow=False))
    return foot, rooms, walls


def _cut_openings(rng, walls: list[Wall], height: float) -> None:
    for w in walls:
        length = w.b - w.a
        if w.exterior:
            n = int(length // 2.5)
            for k in range(n):
                if rng.random() < WINDOW_PROBABILITY:
                    centre = w.a + (k + 0.5) * length / n
                    w.openings.append((centre, rng.uniform(0.8, min(1.8, length / n - 0.3)),
                                       rng.uniform(0.8, 1.0), min(rng.uniform(1.8, 2.2), height - 0.2)))
        else:
            n = int(rng.integers(1, 3)) if length > 4.0 else 1
            for k in range(n):
                width = rng.uniform(*DOOR_WIDTH) * (2.0 if rng.random() < 0.2 else 1.0)
                centre = w.a + (k + 0.5) * length / n + rng.uniform(-0.2, 0.2) * length / n
                centre = float(np.clip(centre, w.a + width / 2 + 0.2, w.b - width / 2 - 0.2))
                w.openings.append((centre, width, 0.0, min(rng.uniform(*DOOR_HEIGHT), height - 0.1)))


def _wall_box(w: Wall, a: float, b: float, y0: float, y1: float, thick: float, normal_offset: float = 0.0):
    """Box of a wall piece from a to b along the wall, heights y0 < y1 (m above the floor)."""
    length, h = b - a, y1 - y0
    mid, cy = (a + b) / 2, -(y0 + y1) / 2
    if w.axis == "x":
        return box((length, h, thick), (mid, cy, w.c + normal_offset))
    return box((thick, h, length), (w.c + normal_offset, cy, mid))


def _build_wall(sb: SceneBuilder, rng, w: Wall, height: float, thick: float, mat: int, trim: int,
                poster_uses: list[int]) -> None:
    edges = [w.a]
    for centre, width, y0, y1 in sorted(w.openings):
        lo, hi = centre - width / 2, centre + width / 2
        edges += [lo, hi]
        if y0 > 0:
            sb.add(_wall_box(w, lo, hi, 0.0, y0, thick), mat)
        sb.add(_wall_box(w, lo, hi, y1, height, thick), mat)
    edges.append(w.b)
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a < 1e-3:
            continue
        sb.add(_wall_box(w, a, b, 0.0, height, thick), mat)
        for side in (-1, 1):
            sb.add(_wall_box(w, a, b, 0.0, SKIRTING[0], SKIRTING[1], side * (thick / 2 + SKIRTING[1] / 2)), trim)
            if b - a > 1.0 and rng.random() < 0.45:
                pw = min(rng.uniform(0.4, 1.4), b - a - 0.3)
                pc = rng.uniform(a + pw / 2 + 0.1, b - pw / 2 - 0.1)
                y0 = rng.uniform(0.9, 1.4)
                piece = _wall_box(w, pc - pw / 2, pc + pw / 2, y0, y0 + pw * rng.uniform(0.5, 1.2), 0.02,
                                  side * (thick / 2 + 0.01))
                sb.add(piece, poster_uses[rng.integers(len(poster_uses))])


def _shrink(room: Rect, foot: Rect, d: float) -> Rect:
    """Pull the room's sides that are interior walls (not on the footprint) in by ``d``."""
    def inner(v, edge, sign):
        return v if abs(v - edge) < 1e-9 else v + sign * d

    return Rect(inner(room.x0, foot.x0, 1), inner(room.x1, foot.x1, -1), inner(room.z0, foot.z0, 1),
                inner(room.z1, foot.z1, -1))


def _wall_material(sb: SceneBuilder, rng, plain: bool) -> int:
    if plain:
        family = PLAIN_FAMILIES[rng.integers(len(PLAIN_FAMILIES))]
        sb.materials.append(make_material(rng, family, "wall"))
        return len(sb.materials) - 1
    return sb.material("wall")


def _ceiling_material(sb: SceneBuilder, rng) -> int:
    """Mostly white, sometimes another plain or any wall material."""
    r = rng.random()
    if r < WHITE_CEILING_PROBABILITY:
        sb.materials.append(make_material(rng, "plain_white", "ceiling"))
        return len(sb.materials) - 1
    return _wall_material(sb, rng, r < 0.9)


def _exterior_walls(foot: Rect, thick: float) -> list[Wall]:
    h = thick / 2
    return [Wall("x", foot.z0 - h, foot.x0 - thick, foot.x1 + thick, True),
            Wall("x", foot.z1 + h, foot.x0 - thick, foot.x1 + thick, True),
            Wall("z", foot.x0 - h, foot.z0, foot.z1, True), Wall("z", foot.x1 + h, foot.z0, foot.z1, True)]


def _door_keepouts(walls: list[Wall]) -> list[Rect]:
    out = []
    for w in walls:
        for centre, width, y0, _ in w.openings:
            if y0 > 0:
                continue
            lo, hi = centre - width / 2, centre + width / 2
            d = DOOR_CLEARANCE
            out.append(Rect(lo, hi, w.c - d, w.c + d) if w.axis == "x" else Rect(w.c - d, w.c + d, lo, hi))
    return out


def _furnish(sb: SceneBuilder, rng, room: Rect, keepout: list[Rect]) -> None:
    names = list(INDOOR_OBJECTS)
    taken = list(keepout)
    covered = 0.0
    for _ in range(int(rng.integers(4, 8 + room.area / 3))):
        obj = INDOOR_OBJECTS[names[rng.integers(len(names))]](rng)
        hx, hz = obj.half_extent
        against_wall = hx * hz > 0.15 and rng.random() < 0.7
        for _try in range(8):
            if against_wall:
                side = int(rng.integers(4))
                yaw = (0.0, np.pi, np.pi / 2, -np.pi / 2)[side]
                ex, ez = (hx, hz) if side < 2 else (hz, hx)
                if side < 2:
                    x = rng.uniform(room.x0 + ex, max(room.x0 + ex, room.x1 - ex))
                    z = room.z0 + ez + 0.02 if side == 0 else room.z1 - ez - 0.02
                else:
                    z = rng.uniform(room.z0 + ez, max(room.z0 + ez, room.z1 - ez))
                    x = room.x0 + ex + 0.02 if side == 2 else room.x1 - ex - 0.02
            else:
                yaw = rng.uniform(-np.pi, np.pi)
                c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
                ex, ez = c * hx + s * hz, s * hx + c * hz
                x = rng.uniform(room.x0 + ex + 0.1, max(room.x0 + ex + 0.1, room.x1 - ex - 0.1))
                z = rng.uniform(room.z0 + ez + 0.1, max(room.z0 + ez + 0.1, room.z1 - ez - 0.1))
            fp = Rect(x - ex, x + ex, z - ez, z + ez)
            inside = fp.x0 >= room.x0 - 1e-6 and fp.x1 <= room.x1 + 1e-6 and fp.z0 >= room.z0 - 1e-6 \
                and fp.z1 <= room.z1 + 1e-6
            if inside and not any(fp.overlaps(t) for t in taken):
                sb.add_object(obj, yaw_rotation(yaw), np.array([x, 0.0, z]))
                taken.append(fp)
                covered += fp.area
                break
        if covered > MAX_FLOOR_COVER * room.area:
            break
    if rng.random() < 0.5:
        r = rug(rng)
        sb.add_object(r, yaw_rotation(rng.uniform(-0.3, 0.3)),
                      np.array([(room.x0 + room.x1) / 2, 0.0, (room.z0 + room.z1) / 2]))


def _lights(sb: SceneBuilder, rng, rooms: list[Rect], height: float) -> None:
    for room in sorted(rooms, key=lambda r: -r.area)[:MAX_ROOMS]:
        pos = np.array([rng.uniform(room.x0 + 0.3 * (room.x1 - room.x0), room.x1 - 0.3 * (room.x1 - room.x0)),
                        -height + 0.3,
                        rng.uniform(room.z0 + 0.3 * (room.z1 - room.z0), room.z1 - 0.3 * (room.z1 - room.z0))])
        sb.lights.append(Light(color=warm_white(rng, rng.uniform(3.0, 7.0) * max(room.area / 20.0, 1.0)),
                               position=pos.astype(np.float32)))


def indoor_scene(rng: np.random.Generator) -> Scene:
    """A random indoor scene (see module doc)."""
    sb = SceneBuilder(rng)
    foot, rooms, walls = floor_plan(rng)
    height, thick = rng.uniform(*CEILING_HEIGHT), rng.uniform(*WALL_THICKNESS)
    walls += _exterior_walls(foot, thick)
    _cut_openings(rng, walls, height)
    main_wall = _wall_material(sb, rng, rng.random() < PLAIN_WALL_PROBABILITY)
    trim = sb.material("object")
    posters = [sb.material("object") for _ in range(4)]
    for w in walls:
        mat = _wall_material(sb, rng, False) if rng.random() < ACCENT_WALL_PROBABILITY else main_wall
        _build_wall(sb, rng, w, height, thick, mat, trim, posters)
    pad = thick + 0.05
    floor_rect = (foot.x1 - foot.x0 + 2 * pad, foot.z1 - foot.z0 + 2 * pad)
    centre = ((foot.x0 + foot.x1) / 2, (foot.z0 + foot.z1) / 2)
    rooms = [_shrink(room, foot, thick / 2) for room in rooms]
    for room in rooms:
        sb.add(box((room.x1 - room.x0, FLOOR_SKIN, room.z1 - room.z0),
                   ((room.x0 + room.x1) / 2, FLOOR_SKIN / 2, (room.z0 + room.z1) / 2)), sb.material("floor"))
    sb.add(box((floor_rect[0], 0.2, floor_rect[1]), (centre[0], FLOOR_SKIN + 0.1, centre[1])), sb.material("floor"))
    ceiling = _ceiling_material(sb, rng)
    sb.add(box((floor_rect[0], 0.2, floor_rect[1]), (centre[0], -height - 0.1, centre[1])), ceiling)
    has_windows = any(w.exterior and w.openings for w in walls)
    if has_windows:
        sb.add(box((80.0, 0.5, 80.0), (centre[0], 0.6, centre[1])), sb.material("ground"))
    keepout = _door_keepouts(walls)
    for room in rooms:
        _furnish(sb, rng, room, keepout)
        sb.regions.append(Region(np.array([room.x0 + CAMERA_MARGIN, -height + CAMERA_MARGIN, room.z0 + CAMERA_MARGIN]),
                                 np.array([room.x1 - CAMERA_MARGIN, -CAMERA_MARGIN, room.z1 - CAMERA_MARGIN])))
    _lights(sb, rng, rooms, height)
    sky = make_sky(rng, realistic=True)
    if has_windows and len(sb.lights) < MAX_ROOMS:
        sb.lights.append(Light(color=warm_white(rng, rng.uniform(1.5, 3.0)), direction=sky.sun_dir))
    return sb.build("indoor", sky, ambient=warm_white(rng, rng.uniform(0.08, 0.2)))
