"""Material families: randomized solid textures evaluated at 3D hit points.

A *family* (``FAMILIES``) is a pattern (``patterns.PATTERNS``), a palette recipe, a range of
texture scales and pattern parameters, an orientation rule and the surfaces it suits
(``uses``: wall, floor, ceiling, object, ground, building, plant; every family suits chaotic
scenes).  ``make_material(rng, family)`` draws one instance; ``albedo(materials, ids, points,
footprint)`` textures many hit points at once, grouped by material (vectorised numpy).
Colours are linear-light albedo in [0, 1].
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Mapping, Sequence, Union

import numpy as np
from scipy.spatial.transform import Rotation

from .patterns import PATTERNS, feature_size

SRGB_GAMMA = 2.2
"""Display gamma used to turn palette colours (display space) into linear albedo."""
PLANE_PATTERNS = frozenset({"bricks", "tiles", "planks"})
"""Patterns that read two axes of a wall or floor plane (see ``patterns``)."""
HORIZONTAL_USES = frozenset({"floor", "ceiling", "ground"})
AVERAGE_OUT = (0.15, 0.8)
"""Pixel footprint / feature size over which a pattern fades to its mean (anti-aliasing)."""
MEAN_PROBE_POINTS = 512
MEAN_PROBE_SEED = 0x3EA9
SALT_RANGE = 1 << 16
"""Per-instance hash salt range (cell patterns: different cells colours per instance)."""

HSV = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
Derived = tuple[str, float, float]
"""("scale", lo, hi): the previous colour times U[lo, hi]; ("hue", lo, hi): its hue shifted."""
ColorSpec = Union[HSV, Derived]
ANY: HSV = ((0.0, 1.0), (0.35, 0.95), (0.35, 0.95))
"""Any saturated colour."""
WHITE: HSV = ((0.0, 1.0), (0.0, 0.06), (0.82, 0.95))
GREY: HSV = ((0.0, 1.0), (0.0, 0.08), (0.3, 0.7))
WOOD: HSV = ((0.05, 0.1), (0.45, 0.75), (0.3, 0.7))
GREEN: HSV = ((0.2, 0.36), (0.45, 0.85), (0.2, 0.6))
BROWN: HSV = ((0.04, 0.11), (0.35, 0.7), (0.2, 0.5))
SAND: HSV = ((0.09, 0.14), (0.2, 0.45), (0.6, 0.85))
PASTEL: HSV = ((0.0, 1.0), (0.08, 0.35), (0.65, 0.92))
DARK: HSV = ((0.0, 1.0), (0.0, 0.3), (0.05, 0.2))


def darker(lo: float = 0.5, hi: float = 0.8) -> Derived:
    return ("scale", lo, hi)


def lighter(lo: float = 1.2, hi: float = 1.6) -> Derived:
    return ("scale", lo, hi)


def hue_shift(lo: float = 0.05, hi: float = 0.2) -> Derived:
    return ("hue", lo, hi)


Range = Union[float, tuple[float, float]]


@dataclass(frozen=True)
class Family:
    """Recipe of a material family (see module doc)."""

    pattern: str
    palette: tuple[ColorSpec, ...]
    scale: tuple[float, float]
    """Metres per feature unit (drawn log-uniformly)."""
    uses: frozenset[str]
    params: Mapping[str, Range] = field(default_factory=dict)
    orient: str = "free"
    """"free": any rotation; "upright": yaw k·90°; "diagonal": yaw 45° + k·90° (walls of both axes)."""
    aniso: tuple[float, float] = (1.0, 1.0)
    """Stretch of the texture's first axis (brushed metal, bark)."""


def _uses(*names: str) -> frozenset[str]:
    return frozenset(names)


WALLS = _uses("wall", "ceiling")
FLOORS = _uses("floor")
OBJ = _uses("object")
GROUND = _uses("ground")
_P = dict
FAMILIES: dict[str, Family] = {
    # low-texture surfaces (real rooms: white walls and ceilings)
    "plain_white": Family("plain", (WHITE,), (0.5, 2.0), WALLS, _P(variation=(0.005, 0.02))),
    "plain_paint": Family("plain", (PASTEL,), (0.5, 2.0), WALLS | OBJ, _P(variation=(0.01, 0.03))),
    "plaster": Family("fbm", (WHITE, darker(0.8, 0.92)), (0.1, 0.5), WALLS, _P(contrast=(0.1, 0.25))),
    "matte_color": Family("plain", (ANY,), (0.3, 1.0), OBJ, _P(variation=(0.02, 0.06))),
    # architecture
    "brick_red": Family("bricks", (((0.0, 0.05), (0.55, 0.75), (0.35, 0.55)), lighter(1.1, 1.4),
                                   ((0.08, 0.12), (0.05, 0.15), (0.6, 0.8))), (0.9, 1.1),
                        _uses("wall", "building"), _P(cell_w=(0.2, 0.26), cell_h=(0.06, 0.08),
                        grout=(0.006, 0.012), cell_var=(0.4, 0.9), contrast=(0.5, 1.0)), "upright"),
    "brick_painted": Family("bricks", (WHITE, darker(0.85, 0.95), darker(0.7, 0.85)), (0.9, 1.1),
                            _uses("wall"), _P(cell_w=(0.2, 0.26), cell_h=(0.06, 0.08), grout=(0.006, 0.01),
                            cell_var=(0.2, 0.5), contrast=(0.3, 0.6)), "upright"),
    "stone_blocks": Family("bricks", (GREY, lighter(1.1, 1.3), darker(0.5, 0.7)), (0.9, 1.1),
                           _uses("wall", "building"), _P(cell_w=(0.4, 0.8), cell_h=(0.2, 0.4),
                           grout=(0.01, 0.02), cell_var=(0.5, 1.0), contrast=(0.8, 1.5)), "upright"),
    "facade": Family("tiles", (((0.55, 0.65), (0.2, 0.5), (0.15, 0.35)), lighter(1.2, 1.6), PASTEL),
                     (0.9, 1.1), _uses("building"), _P(cell_w=(1.0, 1.6), cell_h=(2.6, 3.2),
                     grout=(0.25, 0.45), cell_var=(0.3, 0.8), contrast=(0.3, 0.6)), "upright"),
    "floor_tiles": Family("tiles", (PASTEL, darker(0.85, 0.95), GREY), (0.9, 1.1), FLOORS | _uses("wall"),
                          _P(cell_w=(0.2, 0.6), cell_h=(0.2, 0.6), grout=(0.002, 0.006),
                          cell_var=(0.2, 0.7), contrast=(0.2, 0.6)), "upright"),
    "checker_tiles": Family("checker", (DARK, WHITE), (0.25, 0.5), FLOORS, orient="upright"),
    "parquet": Family("planks", (WOOD, darker(0.7, 0.9), darker(0.4, 0.6)), (0.9, 1.1), FLOORS,
                      _P(cell_w=(0.4, 0.9), cell_h=(0.07, 0.12), grout=(0.001, 0.003), cell_var=(0.5, 1.0),
                      contrast=(0.5, 1.0)), "upright"),
    "floorboards": Family("planks", (WOOD, lighter(1.1, 1.3), darker(0.3, 0.5)), (0.9, 1.1), FLOORS,
                          _P(cell_w=(1.5, 3.0), cell_h=(0.12, 0.2), grout=(0.002, 0.004), cell_var=(0.4, 0.9),
                          contrast=(0.6, 1.0)), "upright"),
    "concrete": Family("fbm", (GREY, lighter(1.1, 1.3)), (0.15, 0.6), FLOORS | WALLS | GROUND | _uses("building"),
                       _P(contrast=(0.15, 0.3), detail=(1.0, 1.6))),
    "asphalt": Family("speckle", (((0.0, 1.0), (0.0, 0.1), (0.15, 0.3)), lighter(1.4, 2.0)), (0.1, 0.3), GROUND,
                      _P(contrast=(0.5, 1.0), spot_freq=(2.0, 4.0), threshold=(1.0, 1.6))),
    "cobblestone": Family("cells", (GREY, BROWN, darker(0.4, 0.6)), (0.08, 0.2), GROUND,
                          _P(irregularity=(0.15, 0.35), levels=0, grout=(0.04, 0.08))),
    "wallpaper_stripes": Family("waves", (PASTEL, hue_shift(0.02, 0.1)), (0.04, 0.15), _uses("wall"),
                                _P(freq=1.0, turbulence=0.0, sharpness=(2.0, 8.0)), "diagonal"),
    "wallpaper_dots": Family("dots", (PASTEL, darker(0.6, 0.8)), (0.04, 0.12), _uses("wall"),
                             _P(radius=(0.15, 0.3), stagger=1.0), "diagonal"),
    "mosaic": Family("cells", (ANY, ANY, WHITE), (0.02, 0.05), WALLS | FLOORS | OBJ,
                     _P(irregularity=0.0, levels=(3, 6), grout=(0.05, 0.1)), "upright"),
    "terrazzo": Family("speckle", (WHITE, ANY), (0.05, 0.15), FLOORS,
                       _P(contrast=(0.2, 0.5), spot_freq=(1.5, 3.0), threshold=(0.8, 1.3))),
    # natural materials
    "wood_grain": Family("rings", (WOOD, darker(0.55, 0.75)), (0.05, 0.2), OBJ | FLOORS,
                         _P(freq=(0.5, 1.5), turbulence=(0.5, 2.0), sharpness=(1.0, 3.0)), aniso=(1.0, 4.0)),
    "marble": Family("waves", (WHITE, darker(0.85, 0.95), GREY), (0.1, 0.4), FLOORS | OBJ | _uses("wall"),
                     _P(freq=(0.5, 1.0), turbulence=(0.6, 1.5), sharpness=(1.0, 2.0), detail=0.3)),
    "granite": Family("speckle", (GREY, ((0.0, 0.1), (0.1, 0.4), (0.5, 0.8))), (0.05, 0.15), OBJ | FLOORS,
                      _P(contrast=(0.5, 1.0), spot_freq=(1.5, 3.0), threshold=(0.5, 1.0))),
    "sandstone": Family("waves", (SAND, darker(0.7, 0.9)), (0.2, 0.8), _uses("building", "wall", "object"),
                        _P(freq=(0.5, 1.5), turbulence=(0.3, 0.8), sharpness=(1.0, 1.5))),
    "grass": Family("fbm", (GREEN, darker(0.5, 0.7)), (0.05, 0.25), GROUND, _P(contrast=(0.25, 0.45),
                    detail=(1.2, 2.0))),
    "dirt": Family("fbm", (BROWN, lighter(1.2, 1.6)), (0.1, 0.4), GROUND, _P(contrast=(0.25, 0.4))),
    "gravel": Family("cells", (GREY, BROWN, lighter(1.3, 1.6)), (0.04, 0.12), GROUND,
                     _P(irregularity=(0.3, 0.5), levels=0, grout=0.0)),
    "sand": Family("fbm", (SAND, lighter(1.05, 1.2)), (0.2, 0.8), GROUND, _P(contrast=(0.1, 0.25))),
    "moss": Family("turbulence", (((0.22, 0.3), (0.5, 0.8), (0.15, 0.4)), lighter(1.3, 1.8)), (0.1, 0.4),
                   GROUND | _uses("plant"), _P(contrast=(0.5, 0.9))),
    "bark": Family("ridged", (BROWN, darker(0.4, 0.6)), (0.04, 0.1), _uses("plant"), _P(width=(0.3, 0.6)),
                   aniso=(3.0, 8.0)),
    "foliage": Family("spots", (GREEN, darker(0.4, 0.6)), (0.08, 0.3), _uses("plant"),
                      _P(threshold=(-0.3, 0.3), ring=0.0)),
    "rock": Family("ridged", (GREY, darker(0.5, 0.7)), (0.2, 0.8), GROUND | OBJ | _uses("building"),
                   _P(width=(0.15, 0.4), detail=(1.0, 1.5))),
    "rust": Family("turbulence", (((0.03, 0.08), (0.6, 0.9), (0.3, 0.6)), darker(0.4, 0.6)), (0.05, 0.3), OBJ,
                   _P(contrast=(0.6, 1.0))),
    "ice": Family("ridged", (((0.5, 0.6), (0.05, 0.2), (0.8, 0.95)), darker(0.7, 0.85)), (0.2, 0.8), OBJ,
                  _P(width=(0.05, 0.15))),
    # fabrics and man-made finishes
    "carpet": Family("fbm", (ANY, darker(0.7, 0.85)), (0.04, 0.12), FLOORS, _P(contrast=(0.2, 0.4),
                     detail=(1.5, 2.0))),
    "fabric_weave": Family("weave", (ANY, darker(0.6, 0.8)), (0.01, 0.04), OBJ, _P(freq=1.0,
                           contrast=(0.3, 0.6))),
    "plaid": Family("plaid", (ANY, ANY, darker(0.3, 0.5)), (0.05, 0.2), OBJ, _P(freq=1.0, sharpness=(2.0, 5.0))),
    "leather": Family("ridged", (BROWN, darker(0.6, 0.8)), (0.03, 0.08), OBJ, _P(width=(0.05, 0.15))),
    "brushed_metal": Family("fbm", (GREY, lighter(1.1, 1.3)), (0.03, 0.1), OBJ, _P(contrast=(0.1, 0.25),
                            detail=(1.0, 2.0)), aniso=(8.0, 20.0)),
    "painted_metal": Family("ridged", (ANY, GREY), (0.2, 0.6), OBJ | _uses("building"), _P(width=(0.02, 0.06))),
    "cork": Family("speckle", (SAND, darker(0.5, 0.7)), (0.03, 0.08), OBJ | _uses("wall"),
                   _P(contrast=(0.5, 1.0), spot_freq=(1.0, 2.0), threshold=(0.3, 0.8))),
    "camouflage": Family("cells", (GREEN, BROWN, DARK), (0.3, 1.0), OBJ, _P(irregularity=(0.5, 0.8),
                         levels=(3, 4), grout=0.0)),
    "zebra": Family("waves", (DARK, WHITE), (0.1, 0.4), OBJ, _P(freq=1.0, turbulence=(1.0, 2.0),
                    sharpness=(5.0, 10.0))),
    "leopard": Family("spots", (SAND, BROWN, DARK), (0.05, 0.15), OBJ, _P(threshold=(0.4, 0.9),
                      ring=(0.2, 0.4))),
    # abstract / colourful (chaotic scenes, toys, posters)
    "checker3d": Family("checker", (ANY, ANY), (0.1, 0.6), OBJ),
    "stripes3d": Family("waves", (ANY, ANY), (0.05, 0.4), OBJ, _P(freq=1.0, turbulence=(0.0, 0.5),
                        sharpness=(2.0, 6.0))),
    "rainbow": Family("waves", (ANY, ANY, ANY, ANY), (0.1, 0.5), OBJ, _P(freq=0.25, turbulence=(0.0, 1.0),
                      sharpness=1.0)),
    "noise_color": Family("fbm", (ANY, ANY, ANY), (0.1, 0.8), OBJ | _uses("wall"), _P(contrast=(0.3, 0.5))),
    "polka": Family("dots", (ANY, ANY), (0.05, 0.3), OBJ, _P(radius=(0.15, 0.4), stagger=(0.0, 1.0))),
    "cellular": Family("cells", (ANY, ANY, DARK), (0.05, 0.4), OBJ, _P(irregularity=(0.3, 0.6),
                       levels=0, grout=(0.03, 0.08))),
    "labyrinth": Family("ridged", (ANY, ANY), (0.1, 0.4), OBJ | _uses("wall"), _P(width=(0.1, 0.25))),
    "graph_paper": Family("tiles", (WHITE, darker(0.95, 1.0), ((0.55, 0.65), (0.4, 0.7), (0.4, 0.7))),
                          (0.9, 1.1), _uses("wall", "object"), _P(cell_w=(0.03, 0.1), cell_h=(0.03, 0.1),
                          grout=(0.002, 0.004), cell_var=0.0, contrast=0.0), "upright"),
    "camo_blobs": Family("spots", (ANY, ANY), (0.2, 0.8), OBJ, _P(threshold=(-0.2, 0.2), ring=0.0)),
}
"""Material family name → recipe (50 families)."""


@dataclass(frozen=True)
class Material:
    """One material instance: texture space, palette and pattern parameters."""

    family: str
    colors: np.ndarray
    """(K, 3) float32 linear albedo, mapped to t = 0 … 1."""
    A: np.ndarray
    """(3, 3) float32: world metres → feature units (rotation and scale)."""
    offset: np.ndarray
    """(3,) float32 texture-space origin (world)."""
    params: Mapping[str, float]
    units_per_metre: float
    """Largest stretch of ``A`` (converts pixel footprints to feature units)."""
    feature: float
    """Feature size (units) of the pattern (``patterns.feature_size``)."""
    t_mean: float
    """Mean of the pattern value: what sub-pixel detail averages to (anti-aliasing)."""


def _hsv_color(rng: np.random.Generator, spec: HSV) -> np.ndarray:
    h, s, v = (rng.uniform(lo, hi) for lo, hi in spec)
    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v))


def _palette(rng: np.random.Generator, specs: Sequence[ColorSpec]) -> np.ndarray:
    colors: list[np.ndarray] = []
    for spec in specs:
        if isinstance(spec[0], str):
            kind, lo, hi = spec
            prev = colors[-1]
            if kind == "scale":
                colors.append(np.clip(prev * rng.uniform(lo, hi), 0.0, 1.0))
            else:
                h, s, v = colorsys.rgb_to_hsv(*prev)
                colors.append(np.array(colorsys.hsv_to_rgb((h + rng.choice([-1, 1]) * rng.uniform(lo, hi)) % 1.0,
                                                           s, v)))
        else:
            colors.append(_hsv_color(rng, spec))
    return (np.stack(colors) ** SRGB_GAMMA).astype(np.float32)


def _rotation(rng: np.random.Generator, orient: str) -> np.ndarray:
    if orient == "free":
        return Rotation.random(random_state=rng).as_matrix()
    yaw = np.pi / 2 * rng.integers(4) + (np.pi / 4 if orient == "diagonal" else 0.0)
    return Rotation.from_euler("y", yaw).as_matrix()


def _draw(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1])) if isinstance(r, tuple) else float(r)


def make_material(rng: np.random.Generator, family: str, use: str = "object") -> Material:
    """Draw an instance of ``family`` for a surface of kind ``use`` (floor-like uses get floor planes)."""
    fam = FAMILIES[family]
    scale = float(np.exp(rng.uniform(np.log(fam.scale[0]), np.log(fam.scale[1]))))
    stretch = np.ones(3)
    stretch[0] = rng.uniform(*fam.aniso)
    A = np.diag(1.0 / (scale * stretch)) @ _rotation(rng, fam.orient)
    params = {k: _draw(rng, v) for k, v in fam.params.items()}
    params["salt"] = float(rng.integers(SALT_RANGE))
    if fam.pattern in PLANE_PATTERNS:
        params["plane"] = 1.0 if use in HORIZONTAL_USES else (float(rng.integers(2)) if use == "object" else 0.0)
    return Material(family=family, colors=_palette(rng, fam.palette), A=A.astype(np.float32),
                    offset=rng.uniform(-50, 50, 3).astype(np.float32), params=params,
                    units_per_metre=float(np.abs(A).sum(axis=1).max()),
                    feature=feature_size(fam.pattern, params), t_mean=_pattern_mean(fam.pattern, params))


@lru_cache(maxsize=1)
def _mean_probe() -> np.ndarray:
    """Fixed probe points (feature units) for pattern means (independent of any scene seed)."""
    return np.random.default_rng(MEAN_PROBE_SEED).uniform(0, 64, (3, MEAN_PROBE_POINTS)).astype(np.float32)


def _pattern_mean(pattern: str, params: Mapping[str, float]) -> float:
    p = _mean_probe()
    return float(np.mean(PATTERNS[pattern](p, np.zeros(p.shape[1], np.float32), params)))


def families_for(use: str) -> list[str]:
    """Names of the families suited to a surface kind (``"chaotic"``: all of them)."""
    if use == "chaotic":
        return list(FAMILIES)
    return [name for name, fam in FAMILIES.items() if use in fam.uses]


def random_material(rng: np.random.Generator, use: str) -> Material:
    """A material of a random family suited to ``use``."""
    names = families_for(use)
    return make_material(rng, names[rng.integers(len(names))], use)


def map_palette(t: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """t (N,) in [0, 1] → float32 colours (N, 3) by piecewise-linear interpolation of the K entries.

    A one-colour palette is modulated by ±20 % around t = 0.5.
    """
    k = colors.shape[0]
    t = np.clip(np.asarray(t, dtype=np.float32), 0.0, 1.0)
    if k == 1:
        return colors[0][None, :] * (np.float32(0.8) + np.float32(0.4) * t[:, None])
    x = t * np.float32(k - 1)
    i = np.minimum(x.astype(np.int32), k - 2)
    w = (x - i.astype(np.float32))[:, None]
    return colors[i] * (1 - w) + colors[i + 1] * w


def evaluate(material: Material, points: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Albedo (N, 3) of one material at world points (3, N) with pixel footprints (N,) in metres."""
    A, o = material.A, material.offset
    x, y, z = points[0] - o[0], points[1] - o[1], points[2] - o[2]
    p = np.stack([A[i, 0] * x + A[i, 1] * y + A[i, 2] * z for i in range(3)], axis=0)
    fw = np.asarray(footprint, dtype=np.float32) * np.float32(material.units_per_metre)
    t = np.asarray(PATTERNS[FAMILIES[material.family].pattern](p, fw, material.params), dtype=np.float32)
    lo, hi = AVERAGE_OUT
    fade = np.clip((fw / np.float32(material.feature) - lo) / (hi - lo), 0.0, 1.0)
    t = t * (1 - fade) + np.float32(material.t_mean) * fade
    return map_palette(t, material.colors)


def albedo(materials: Sequence[Material], material_ids: np.ndarray, points: np.ndarray,
           footprint: np.ndarray) -> np.ndarray:
    """Albedo (N, 3) float32 of hit points (N, 3) with material indices (N,) and footprints (N,)."""
    out = np.empty((material_ids.shape[0], 3), dtype=np.float32)
    if out.shape[0] == 0:
        return out
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float32).T)
    order = np.argsort(material_ids, kind="stable")
    ids_sorted = material_ids[order]
    starts = np.flatnonzero(np.r_[True, ids_sorted[1:] != ids_sorted[:-1]])
    ends = np.r_[starts[1:], ids_sorted.shape[0]]
    for s, e in zip(starts, ends):
        idx = order[s:e]
        out[idx] = evaluate(materials[int(ids_sorted[s])], np.take(pts, idx, axis=1), np.take(footprint, idx))
    return out
