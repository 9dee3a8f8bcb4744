"""Chaotic scenes: many random shapes of random scale and orientation floating in space.

Behind them a background: a textured sphere seen from inside (finite depth everywhere), a
background plane, or only the sky.  A bubble around the origin is kept clear so that rigs fit.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .scenes import Light, Region, Scene, SceneBuilder, warm_white
from .shapes import Mesh, box, primitive, random_shape, subdivide
from .sky import make_sky

REGION_RADIUS = (3.0, 9.0)
"""Half size (m) of the cube that holds the objects."""
DENSITY = (0.03, 0.12)
"""Objects per cubic metre of the cube."""
OBJECT_COUNT = (40, 250)
"""Clamp of the object count."""
OBJECT_SIZE = (0.15, 3.0)
"""Object sizes (m), drawn log-uniformly."""
CLEAR_RADIUS = 1.0
"""Objects stay out of this ball around the origin."""
BACKGROUNDS = ("sphere", "plane", "sky")
BACKGROUND_P = (0.55, 0.25, 0.2)


def _inward(mesh: Mesh) -> Mesh:
    """Flip the triangles so the normals point inwards (a sphere seen from inside)."""
    return Mesh(mesh.vertices, mesh.triangles[:, ::-1].copy())


def _background(sb: SceneBuilder, rng, half: float) -> None:
    kind = BACKGROUNDS[rng.choice(len(BACKGROUNDS), p=BACKGROUND_P)]
    if kind == "sphere":
        sphere = subdivide(primitive("icosahedron"), 3)
        v = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
        radius = rng.uniform(1.5, 2.5) * half
        sb.add(_inward(Mesh(v * radius, sphere.triangles)), sb.material("chaotic"))
    elif kind == "plane":
        size = 8 * half
        dist = rng.uniform(1.2, 2.0) * half
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        slab = box((size, 0.5, size), (0.0, 0.0, 0.0))
        R = Rotation.align_vectors(normal[None], np.array([[0.0, 1.0, 0.0]]))[0].as_matrix()
        sb.add(slab.transformed(R=R, t=normal * (dist + 0.25)), sb.material("chaotic"))


def chaotic_scene(rng: np.random.Generator) -> Scene:
    """A random chaotic scene (see module doc)."""
    sb = SceneBuilder(rng)
    half = rng.uniform(*REGION_RADIUS)
    count = int(np.clip(rng.uniform(*DENSITY) * (2 * half) ** 3, *OBJECT_COUNT))
    for _ in range(count):
        size = float(np.exp(rng.uniform(*np.log(OBJECT_SIZE))))
        centre = rng.uniform(-half, half, 3)
        if np.linalg.norm(centre) < CLEAR_RADIUS + size / 2:
            continue
        sb.add(random_shape(rng, size).transformed(t=centre), sb.material("chaotic"))
    _background(sb, rng, half)
    sky = make_sky(rng)
    for _ in range(int(rng.integers(1, 4))):
        d = rng.normal(size=3)
        d[1] = -abs(d[1])
        sb.lights.append(Light(color=warm_white(rng, rng.uniform(0.6, 2.0)),
                               direction=(d / np.linalg.norm(d)).astype(np.float32)))
    sb.regions.append(Region(np.full(3, -0.8 * half), np.full(3, 0.8 * half)))
    return sb.build("chaotic", sky, ambient=warm_white(rng, rng.uniform(0.15, 0.35)))
