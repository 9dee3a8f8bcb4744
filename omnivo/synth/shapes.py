"""Triangle meshes from Open3D primitives: random scale, rotation, subdivision and deformation.

``Mesh`` is a plain numpy pair (vertices (V, 3) float64, triangles (T, 3) int64) with outward
normals (counter-clockwise seen from outside); transforms never mirror it.  Canonical shapes are
centred on the origin with a unit-ish size; ``standing`` shapes have their base at y = 0 and
extend upwards (−y: the world frame's y axis points down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import noise

PRIMITIVES = ("box", "sphere", "cylinder", "cone", "torus", "icosahedron", "octahedron",
              "tetrahedron", "ellipsoid", "capsule")
"""Names accepted by ``primitive``."""
MAX_SUBDIVISIONS = 2
"""Most midpoint subdivisions applied before deforming (coarse primitives; others get at most 1)."""
COARSE_PRIMITIVES = frozenset({"box", "icosahedron", "octahedron", "tetrahedron"})


@dataclass(frozen=True)
class Mesh:
    """Triangle mesh: vertices (V, 3) float64, triangles (T, 3) int64 (outward, CCW)."""

    vertices: np.ndarray
    triangles: np.ndarray

    def transformed(self, R: np.ndarray | None = None, t=(0.0, 0.0, 0.0), scale=1.0) -> "Mesh":
        """x ↦ R · (scale ⊙ x) + t (scale: scalar or (3,) positive)."""
        v = self.vertices * np.asarray(scale, dtype=np.float64)
        if R is not None:
            v = v @ np.asarray(R).T
        return Mesh(v + np.asarray(t, dtype=np.float64), self.triangles)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes into one."""
    offsets = np.cumsum([0] + [m.vertices.shape[0] for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.triangles + o for m, o in zip(meshes, offsets)]))


def _from_o3d(m) -> Mesh:
    return Mesh(np.asarray(m.vertices, dtype=np.float64).copy(), np.asarray(m.triangles, dtype=np.int64).copy())


_Z_TO_Y = Rotation.from_euler("x", 90, degrees=True).as_matrix()
"""Rotates Open3D's z-axis primitives (cylinder, cone, torus) to the y axis."""


def primitive(kind: str, resolution: int = 16) -> Mesh:
    """Canonical primitive of about unit radius centred at the origin (axis along y).

    box: [−0.5, 0.5]³; sphere/ellipsoid/capsule radius 1; cylinder radius 1, height 2; cone
    radius 1, height 2 with the base at y = +1 (tip up at −1); torus radii 1 and 0.3.
    """
    import open3d as o3d

    G = o3d.geometry.TriangleMesh
    res = max(int(resolution), 4)
    if kind == "box":
        return _from_o3d(G.create_box()).transformed(t=(-0.5, -0.5, -0.5))
    if kind in ("sphere", "ellipsoid"):
        return _from_o3d(G.create_sphere(1.0, max(res // 2, 4)))
    if kind == "cylinder":
        return _from_o3d(G.create_cylinder(1.0, 2.0, res, 2)).transformed(R=_Z_TO_Y)
    if kind == "cone":
        return _from_o3d(G.create_cone(1.0, 2.0, res, 2)).transformed(R=_Z_TO_Y, t=(0.0, 1.0, 0.0))
    if kind == "torus":
        return _from_o3d(G.create_torus(1.0, 0.3, res, max(res // 2, 4))).transformed(R=_Z_TO_Y)
    if kind == "icosahedron":
        return _from_o3d(G.create_icosahedron(1.0))
    if kind == "octahedron":
        return _from_o3d(G.create_octahedron(1.0))
    if kind == "tetrahedron":
        return _from_o3d(G.create_tetrahedron(1.0))
    if kind == "capsule":
        s = _from_o3d(G.create_sphere(1.0, max(res // 2, 4)))
        v = s.vertices.copy()
        v[:, 1] += np.sign(v[:, 1]) * 0.8
        return Mesh(v, s.triangles)
    raise ValueError(f"unknown primitive {kind!r}; expected one of {PRIMITIVES}")


def subdivide(mesh: Mesh, times: int) -> Mesh:
    """Midpoint subdivision (each pass splits every triangle into 4)."""
    if times <= 0:
        return mesh
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                  o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32)))
    return _from_o3d(m.subdivide_midpoint(int(times)))


def vertex_normals(mesh: Mesh) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3)."""
    v, t = mesh.vertices, mesh.triangles
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, t[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def displace(mesh: Mesh, amplitude: float, frequency: float, rng: np.random.Generator) -> Mesh:
    """Smooth noise displacement along vertex normals (lumpy rocks, blobs)."""
    offset = rng.uniform(-100, 100, 3)
    n = noise.smooth((mesh.vertices * frequency + offset).T.astype(np.float32)).astype(np.float64)
    return Mesh(mesh.vertices + vertex_normals(mesh) * (amplitude * n)[:, None], mesh.triangles)


def twist(mesh: Mesh, radians_per_unit: float) -> Mesh:
    """Rotate each vertex about the y axis by an angle proportional to its height."""
    v = mesh.vertices
    a = v[:, 1] * radians_per_unit
    c, s = np.cos(a), np.sin(a)
    return Mesh(np.stack([c * v[:, 0] + s * v[:, 2], v[:, 1], -s * v[:, 0] + c * v[:, 2]], axis=1), mesh.triangles)


def taper(mesh: Mesh, factor: float) -> Mesh:
    """Scale x and z linearly with height: 1 + factor · y / extent (factor in (−1, 1))."""
    v = mesh.vertices.copy()
    lo, hi = v[:, 1].min(), v[:, 1].max()
    k = 1.0 + factor * (v[:, 1] - 0.5 * (lo + hi)) / max(hi - lo, 1e-9)
    v[:, 0] *= k
    v[:, 2] *= k
    return Mesh(v, mesh.triangles)


def bend(mesh: Mesh, curvature: float) -> Mesh:
    """Shift x quadratically with height (a gentle banana bend)."""
    v = mesh.vertices.copy()
    v[:, 0] += curvature * v[:, 1] ** 2
    return Mesh(v, mesh.triangles)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return Rotation.random(random_state=rng).as_matrix()


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation about the (vertical) y axis."""
    return Rotation.from_euler("y", yaw).as_matrix()


def random_shape(rng: np.random.Generator, size: float, kinds=PRIMITIVES) -> Mesh:
    """A random primitive of about ``size`` metres, randomly stretched, subdivided and deformed,
    centred at the origin, randomly rotated."""
    kind = kinds[rng.integers(len(kinds))]
    mesh = primitive(kind, resolution=int(rng.integers(8, 24)))
    coarse = kind in COARSE_PRIMITIVES
    mesh = subdivide(mesh, int(rng.integers(0, (MAX_SUBDIVISIONS if coarse else 1) + 1)))
    mesh = mesh.transformed(scale=rng.uniform(0.3 if kind == "ellipsoid" else 0.4, 1.0, 3))
    deformation = rng.integers(5)
    if deformation == 1:
        mesh = displace(mesh, rng.uniform(0.05, 0.2), rng.uniform(0.5, 2.0), rng)
    elif deformation == 2:
        mesh = twist(subdivide(mesh, 1) if kind == "box" else mesh, rng.uniform(-1.5, 1.5))
    elif deformation == 3:
        mesh = taper(mesh, rng.uniform(-0.7, 0.7))
    elif deformation == 4:
        mesh = bend(mesh, rng.uniform(-0.4, 0.4))
    lo, hi = mesh.bounds
    mesh = mesh.transformed(t=-(lo + hi) / 2)
    extent = float(np.max(hi - lo))
    return mesh.transformed(R=random_rotation(rng), scale=size / max(extent, 1e-9))


def box(size, center=(0.0, 0.0, 0.0), yaw: float = 0.0) -> Mesh:
    """Axis-aligned (then yawed about its centre) box of ``size`` (3,) at ``center``."""
    return primitive("box").transformed(scale=np.asarray(size, dtype=np.float64)).transformed(
        R=yaw_rotation(yaw), t=center)


def standing(kind: str, radius: float, height: float, base=(0.0, 0.0, 0.0), resolution: int = 16) -> Mesh:
    """Vertical cylinder / cone / capsule / sphere / box standing on ``base`` (its bottom at base's y)."""
    mesh = primitive(kind, resolution)
    lo, hi = mesh.bounds
    scale = np.array([radius / hi[0], height / (hi[1] - lo[1]), radius / hi[2]])
    mesh = mesh.transformed(scale=scale)
    lo, hi = mesh.bounds
    return mesh.transformed(t=np.asarray(base, dtype=np.float64) - np.array([0.0, hi[1], 0.0]))
