"""Shared small scenes and settings for the synth tests."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from omnivo.synth.render import CameraEffects, RenderConfig
from omnivo.synth.layouts import make_scene
from omnivo.synth.scenes import Region, Scene, SceneBuilder
from omnivo.synth.shapes import Mesh, primitive
from omnivo.synth.sky import make_sky

NO_EFFECTS = CameraEffects(gain_spread=0.0, white_balance_spread=0.0, read_noise=(0.0, 0.0),
                           shot_noise=(0.0, 0.0), blur_probability=0.0)
"""Camera model off: top and bottom differ only by geometry."""


@lru_cache(maxsize=None)
def scene(kind: str, seed: int = 0) -> Scene:
    """A cached random scene of ``kind`` (do not mutate)."""
    return make_scene(kind, np.random.default_rng(seed))


def box_room(half=(2.0, 1.5, 3.0), seed: int = 0) -> Scene:
    """A closed box room [−half, half] seen from inside (inward normals), one textured material."""
    sb = SceneBuilder(np.random.default_rng(seed))
    box = primitive("box").transformed(scale=2 * np.asarray(half, dtype=np.float64))
    sb.add(Mesh(box.vertices, box.triangles[:, ::-1].copy()), sb.material("chaotic"))
    sb.regions.append(Region(-np.asarray(half) * 0.8, np.asarray(half) * 0.8))
    return sb.build("indoor", make_sky(sb.rng), ambient=np.full(3, 0.5, np.float32))


def small(width: int = 128, **kw) -> RenderConfig:
    return RenderConfig(width=width, height=width // 2, **kw)
