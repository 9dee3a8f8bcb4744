import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.synth.materials import FAMILIES
from omnivo.synth.layouts import LAYOUTS, make_scene, resolve_layout
from omnivo.synth.shapes import PRIMITIVES, Mesh, merge, primitive, random_shape, standing

from synth_helpers import scene


def signed_volume(m: Mesh) -> float:
    v, t = m.vertices, m.triangles
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6)


class TestShapes:
    @pytest.mark.parametrize("kind", PRIMITIVES)
    def test_primitive_closed_outward_unit_size(self, kind):
        m = primitive(kind, 12)
        assert signed_volume(m) > 0
        lo, hi = m.bounds
        assert 0.4 < np.max(hi - lo) < 4.0

    def test_merge_offsets_triangles(self):
        a, b = primitive("box"), primitive("tetrahedron").transformed(t=(5, 0, 0))
        m = merge([a, b])
        assert m.triangles.max() == m.vertices.shape[0] - 1
        assert signed_volume(m) == pytest.approx(signed_volume(a) + signed_volume(b))

    @pytest.mark.parametrize("seed", range(12))
    def test_random_shape_size_and_orientation(self, seed):
        """Random scale, rotation, subdivision and deformation keep the mesh outward and sized."""
        m = random_shape(np.random.default_rng(seed), 1.5)
        lo, hi = m.bounds
        assert signed_volume(m) > 0
        assert 0.5 < np.max(hi - lo) < 2.7

    @pytest.mark.parametrize("kind", ["cylinder", "cone", "box", "capsule"])
    def test_standing_rests_on_base(self, kind):
        m = standing(kind, 0.3, 1.2, base=(1.0, 0.0, 2.0))
        lo, hi = m.bounds
        assert hi[1] == pytest.approx(0.0) and lo[1] == pytest.approx(-1.2)
        np.testing.assert_allclose((lo + hi)[[0, 2]] / 2, [1.0, 2.0], atol=0.05)


class TestScenes:
    @pytest.mark.parametrize("layout", ["indoor", "outdoor", "chaotic"])
    def test_layout_builds_valid_scene(self, layout):
        s = scene(layout)
        assert s.kind == layout
        assert s.tri_material.shape == (s.mesh.triangles.shape[0],)
        assert 0 <= s.tri_material.min() and s.tri_material.max() < len(s.materials)
        assert 1 <= len(s.lights) <= 3 and s.regions
        assert {m.family for m in s.materials} <= set(FAMILIES)

    @pytest.mark.parametrize("layout", LAYOUTS)
    def test_seeded_and_reproducible(self, layout):
        a = make_scene(layout, np.random.default_rng(7))
        b = make_scene(layout, np.random.default_rng(7))
        c = make_scene(layout, np.random.default_rng(8))
        np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
        np.testing.assert_array_equal(a.tri_material, b.tri_material)
        assert [m.family for m in a.materials] == [m.family for m in b.materials]
        assert a.mesh.vertices.shape != c.mesh.vertices.shape or not np.allclose(a.mesh.vertices, c.mesh.vertices)

    def test_mixed_and_realistic_cover_their_kinds(self):
        kinds = {resolve_layout("mixed", np.random.default_rng(s)) for s in range(40)}
        assert kinds == {"indoor", "outdoor", "chaotic"}
        assert {resolve_layout("realistic", np.random.default_rng(s)) for s in range(40)} == {"indoor", "outdoor"}

    def test_unknown_layout_is_input_error(self):
        with pytest.raises(InputError, match="layout"):
            make_scene("cave", np.random.default_rng(0))

    def test_indoor_rooms_have_plain_walls_or_ceilings(self):
        plain = {"plain_white", "plain_paint", "plaster"}
        found = [bool(plain & {m.family for m in scene("indoor", s).materials}) for s in range(4)]
        assert all(found)

    def test_indoor_free_space_inside_the_rooms(self):
        s = scene("indoor", 1)
        lo = np.min([r.lo for r in s.regions], axis=0)
        hi = np.max([r.hi for r in s.regions], axis=0)
        assert np.all(hi[1] < 0) and lo[1] > s.mesh.vertices[:, 1].min()  # above the floor, below the ceiling
