"""Procedural solid patterns: scalar fields t ∈ [0, 1] of 3D texture coordinates.

Every pattern has the signature ``pattern(p, fw, prm) -> t`` with p: (3, N) texture coordinates
in feature units, fw: (N,) the pixel footprint in the same units (for anti-aliasing: detail
finer than a pixel fades to its mean), prm: the material's parameters (a mapping of floats).
Texture coordinates are view-independent (a function of the 3D hit point only), so the two
cameras of a rig see the same texture on the same surface point.

"Plane" patterns (bricks, tiles, planks) read two axes: ``plane = 0`` is a wall (along-wall
coordinate x + z, vertical y), ``plane = 1`` a floor (x, z).
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from . import noise

Pattern = Callable[[np.ndarray, np.ndarray, Mapping[str, float]], np.ndarray]
MIN_WIDTH = 1e-4
"""Smallest smoothing width (feature units) of an edge."""
PLANK_STAGGER = 0.37
"""Row-to-row offset of plank ends (fraction of a plank length)."""


def _edge(x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Box-filtered step: 0 for x ≪ 0, 1 for x ≫ 0, a linear ramp of ``width`` around 0."""
    return np.clip(0.5 + x / np.maximum(width, MIN_WIDTH), 0.0, 1.0)


def _fade(fw_cycles: np.ndarray) -> np.ndarray:
    """Contrast left of a periodic pattern whose period is 1 / fw_cycles pixels."""
    return np.clip(1.0 - 2.0 * fw_cycles, 0.0, 1.0)


def _wave(x: np.ndarray, fw_cycles: np.ndarray, sharpness: float) -> np.ndarray:
    """Periodic wave of period 1 in x, in [0, 1], squarer with ``sharpness`` > 1, band-limited."""
    s = np.sin(np.float32(2 * np.pi) * x)
    if sharpness > 1.0:
        s = np.tanh(np.float32(sharpness) * s) / np.float32(np.tanh(sharpness))
    return 0.5 + 0.5 * s * _fade(fw_cycles)


def _plane_coords(p: np.ndarray, plane: float) -> tuple[np.ndarray, np.ndarray]:
    if plane < 0.5:
        return p[0] + p[2], p[1]
    return p[0], p[2]


def plain(p, fw, prm):
    """Nearly uniform colour with a faint smooth variation (low-texture walls, ceilings)."""
    return np.clip(0.5 + prm["variation"] * noise.smooth(p), 0.0, 1.0)


def fbm(p, fw, prm):
    """Fractal noise mapped around the palette's middle."""
    return np.clip(0.5 + prm["contrast"] * noise.fbm(p, fw, prm.get("detail", 1.0)), 0.0, 1.0)


def turbulence(p, fw, prm):
    """|fractal noise|: billowy, cloud- or rust-like."""
    return np.clip(prm["contrast"] * np.abs(noise.fbm(p, fw, prm.get("detail", 1.0))), 0.0, 1.0)


def ridged(p, fw, prm):
    """1 − |noise|: sharp ridges (veins, cracks, labyrinths)."""
    n = np.abs(noise.fbm(p, fw, prm.get("detail", 1.0)))
    return _edge(prm["width"] - n, 0.3 + fw)


def speckle(p, fw, prm):
    """Smooth base with small spots (granite, gravel, terrazzo, cork)."""
    base = 0.35 + 0.15 * prm["contrast"] * noise.smooth(p)
    spots_p = p * np.float32(prm["spot_freq"])
    s = noise.lookup(noise.volumes().high, spots_p)
    spot = _edge(s - prm["threshold"], 0.2 + 3.0 * fw * prm["spot_freq"])
    spot *= noise.high_band_weight(fw * prm["spot_freq"])
    return np.clip(base + 0.55 * spot, 0.0, 1.0)


def _grid(u, v, fw, prm, stagger: float):
    """Rectangular cells of (cell_w, cell_h) with grout; returns (grout mask, cell value)."""
    cw, ch = prm["cell_w"], prm["cell_h"]
    row = np.floor(v / ch)
    uu = u / cw + stagger * (row % 2)
    col = np.floor(uu)
    fu, fv = uu - col, v / ch - row
    dist = np.minimum(np.minimum(fu, 1 - fu) * cw, np.minimum(fv, 1 - fv) * ch)
    grout = _edge(prm["grout"] - dist, fw)
    cells = np.stack([col, row, np.zeros_like(col)], axis=0).astype(np.int64)
    return grout, noise.cell_hash(cells, int(prm["salt"]))


def _cells_and_grout(p, fw, prm, stagger):
    u, v = _plane_coords(p, prm["plane"])
    grout, cell = _grid(u, v, fw, prm, stagger)
    body = 0.5 * (prm["cell_var"] * cell + (1 - prm["cell_var"]) * 0.5)
    body = body + 0.06 * prm["contrast"] * noise.fbm(p, fw)
    return np.clip(body * (1 - grout) + grout, 0.0, 1.0)


def bricks(p, fw, prm):
    """Running-bond bricks with mortar (palette: brick dark → brick light → mortar)."""
    return _cells_and_grout(p, fw, prm, 0.5)


def tiles(p, fw, prm):
    """Aligned tiles with grout lines (palette: tile → tile variant → grout)."""
    return _cells_and_grout(p, fw, prm, 0.0)


def planks(p, fw, prm):
    """Floor boards / parquet: staggered planks, per-plank tone, grain along the plank."""
    u, v = _plane_coords(p, prm["plane"])
    grout, cell = _grid(u, v, fw, prm, PLANK_STAGGER)
    grain_p = np.stack([u * np.float32(0.15), v * np.float32(3.0), cell * np.float32(7.0)], axis=0)
    grain = 0.5 + 0.5 * np.tanh(noise.fbm(grain_p, fw * 3.0))
    body = 0.55 * (prm["cell_var"] * cell + (1 - prm["cell_var"]) * 0.5) + 0.25 * grain * prm["contrast"]
    return np.clip(body * (1 - grout) + grout, 0.0, 1.0)


def waves(p, fw, prm):
    """Sine bands along x (marble, sandstone, zebra, stripes), warped by noise."""
    x = p[0] * np.float32(prm["freq"])
    if prm["turbulence"] > 0:
        x = x + np.float32(prm["turbulence"]) * noise.fbm(p, fw, prm.get("detail", 1.0))
    return _wave(x, fw * prm["freq"], prm["sharpness"])


def rings(p, fw, prm):
    """Concentric rings around the y axis (wood grain, tree bark)."""
    r = np.sqrt(p[0] ** 2 + p[2] ** 2) * np.float32(prm["freq"])
    r = r + np.float32(prm["turbulence"]) * noise.smooth(p * np.float32(0.5))
    return _wave(r, fw * prm["freq"], prm["sharpness"])


def plaid(p, fw, prm):
    """Crossing stripes along all three axes (tartan-like)."""
    f = prm["freq"]
    s = sum(_wave(p[i] * np.float32(f), fw * f, prm["sharpness"]) for i in range(3))
    return s / 3.0


def weave(p, fw, prm):
    """Fine woven fabric: products of perpendicular waves."""
    f = prm["freq"]
    a = _wave(p[0] * np.float32(f), fw * f, 1.0)
    b = _wave((p[1] + p[2]) * np.float32(f), fw * f, 1.0)
    return np.clip(0.25 + 0.5 * a * b + 0.25 * prm["contrast"] * noise.smooth(p), 0.0, 1.0)


def checker(p, fw, prm):
    """3D checkerboard of unit cells, fading to grey when cells get smaller than pixels."""
    parity = (np.floor(p).astype(np.int64).sum(axis=0) & 1).astype(np.float32)
    return 0.5 + (parity - 0.5) * _fade(fw)


def cells(p, fw, prm):
    """Irregular cells (domain-warped lattice), one random tone per cell (mosaic, cobbles, camo)."""
    q = noise.warp(p, prm["irregularity"])
    value = noise.cell_hash(np.floor(q).astype(np.int64), int(prm["salt"]))
    if prm["levels"] > 0:
        value = np.floor(value * prm["levels"]) / max(prm["levels"] - 1, 1)
    frac = q - np.floor(q)
    dist = np.min(np.minimum(frac, 1 - frac), axis=0)
    grout = _edge(prm["grout"] - dist, fw) if prm["grout"] > 0 else 0.0
    return np.clip(0.85 * value * (1 - grout) + grout, 0.0, 1.0)


def dots(p, fw, prm):
    """Polka dots: a lattice of spheres cut by the surface."""
    q = p + np.float32(0.5) * np.floor(p[1:2] + 0.5) * np.float32(prm["stagger"])
    d = np.sqrt(np.sum((q - np.round(q)) ** 2, axis=0))
    return _edge(prm["radius"] - d, fw) * _fade(fw * 0.5) + (1 - _fade(fw * 0.5)) * prm["radius"]


def spots(p, fw, prm):
    """Thresholded noise: blobs (camouflage, leopard-like rings when ``ring`` > 0)."""
    n = noise.smooth(p)
    if prm["ring"] > 0:
        inner = _edge(n - prm["threshold"], 0.15 + fw)
        outer = _edge(n - prm["threshold"] + prm["ring"], 0.15 + fw)
        return np.clip(0.5 * outer + 0.5 * (outer - inner) + 0.25 * inner, 0.0, 1.0)
    return _edge(n - prm["threshold"], 0.15 + fw)


def feature_size(pattern: str, prm: Mapping[str, float]) -> float:
    """Characteristic feature size (feature units) of a pattern: below a pixel it averages out."""
    if pattern in ("bricks", "tiles"):
        return min(prm["cell_w"], prm["cell_h"])
    if pattern == "planks":
        return prm["cell_h"]
    if pattern in ("waves", "rings", "plaid", "weave"):
        return 1.0 / prm["freq"]
    return 1.0


PATTERNS: dict[str, Pattern] = {
    "plain": plain, "fbm": fbm, "turbulence": turbulence, "ridged": ridged, "speckle": speckle,
    "bricks": bricks, "tiles": tiles, "planks": planks, "waves": waves, "rings": rings,
    "plaid": plaid, "weave": weave, "checker": checker, "cells": cells, "dots": dots, "spots": spots,
}
"""Pattern name → function (the building blocks of the material families)."""
