import numpy as np
import pytest

from omnivo.synth import noise
from omnivo.synth.materials import FAMILIES, PLANE_PATTERNS, evaluate, families_for, make_material
from omnivo.synth.sky import REALISTIC_STYLES, SKY_STYLES, make_sky, radiance

USES = ("wall", "floor", "ceiling", "object", "ground", "building", "plant")
PLAIN = ("plain_white", "plain_paint")


def _points(n=2000, seed=0):
    return np.random.default_rng(seed).uniform(-3, 3, (3, n)).astype(np.float32)


class TestFamilies:
    def test_at_least_40_families(self):
        assert len(FAMILIES) >= 40

    @pytest.mark.parametrize("use", USES)
    def test_every_use_has_families(self, use):
        assert len(families_for(use)) >= 2

    def test_plain_low_texture_walls_and_ceilings(self):
        for use in ("wall", "ceiling"):
            assert set(PLAIN) <= set(families_for(use))

    @pytest.mark.parametrize("family", sorted(FAMILIES))
    def test_albedo_finite_in_range_and_deterministic(self, family):
        m1 = make_material(np.random.default_rng(3), family)
        m2 = make_material(np.random.default_rng(3), family)
        p = _points()
        fw = np.full(p.shape[1], 0.01, np.float32)
        a = evaluate(m1, p, fw)
        assert a.shape == (p.shape[1], 3) and a.dtype == np.float32
        assert np.all(np.isfinite(a)) and a.min() >= 0 and a.max() <= 1
        np.testing.assert_array_equal(a, evaluate(m2, p, fw))

    @pytest.mark.parametrize("family", sorted(set(FAMILIES) - set(PLAIN) - {"matte_color"}))
    def test_textured_families_vary_in_space(self, family):
        m = make_material(np.random.default_rng(5), family, "floor" if FAMILIES[family].pattern in
                          PLANE_PATTERNS else "object")
        p = _points(4000) * np.float32(3.0)
        a = evaluate(m, p, np.zeros(p.shape[1], np.float32))
        assert a.std(axis=0).max() > 1e-3

    @pytest.mark.parametrize("family", PLAIN)
    def test_plain_families_are_nearly_uniform(self, family):
        a = evaluate(make_material(np.random.default_rng(1), family, "wall"), _points(), np.zeros(2000, np.float32))
        assert a.std(axis=0).max() < 0.03

    @pytest.mark.parametrize("family", ["checker3d", "bricks" if "bricks" in FAMILIES else "brick_red", "mosaic",
                                        "grass", "marble"])
    def test_subpixel_detail_averages_out(self, family):
        """A footprint much larger than the features gives the pattern's mean colour everywhere."""
        m = make_material(np.random.default_rng(2), family, "wall")
        p = _points()
        a = evaluate(m, p, np.full(p.shape[1], 100.0, np.float32))
        assert np.ptp(a, axis=0).max() < 1e-6


class TestNoise:
    def test_lookup_is_periodic(self):
        p = _points(500)
        v = noise.volumes().low
        np.testing.assert_allclose(noise.lookup(v, p), noise.lookup(v, p + np.float32(noise.UNITS_PER_PERIOD)),
                                   atol=1e-4)

    def test_fbm_is_normalised(self):
        n = noise.fbm(_points(20000) * 4, np.zeros(20000, np.float32))
        assert abs(float(n.mean())) < 0.15 and 0.6 < float(n.std()) < 1.6

    def test_cell_hash_uniform_and_salted(self):
        cells = np.random.default_rng(0).integers(-1000, 1000, (3, 20000))
        h = noise.cell_hash(cells)
        assert 0 <= h.min() and h.max() < 1 and abs(h.mean() - 0.5) < 0.02
        assert not np.array_equal(h, noise.cell_hash(cells, salt=1))


class TestSky:
    def test_at_least_10_styles(self):
        assert len(SKY_STYLES) >= 10 and set(REALISTIC_STYLES) <= set(SKY_STYLES)

    @pytest.mark.parametrize("style", SKY_STYLES)
    def test_radiance_finite_and_direction_only(self, style):
        sky = make_sky(np.random.default_rng(0), style)
        d = np.random.default_rng(1).normal(size=(3000, 3)).astype(np.float32)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        r = radiance(sky, d, 0.01)
        assert r.shape == (3000, 3) and np.all(np.isfinite(r)) and r.min() >= 0
        np.testing.assert_array_equal(r, radiance(sky, d.copy(), 0.01))

    @pytest.mark.parametrize("style", ["clear", "sunset", "dusk", "hazy"])
    def test_realistic_sky_is_upright(self, style):
        """World y points down: the sky above the horizon (−y) differs from the ground colour below."""
        sky = make_sky(np.random.default_rng(0), style)
        up = radiance(sky, np.array([[0.3, -0.9, 0.3]], np.float32), 0.01)
        down = radiance(sky, np.array([[0.3, 0.9, 0.3]], np.float32), 0.01)
        np.testing.assert_allclose(down[0], sky.ground * sky.brightness, rtol=1e-5)
        assert not np.allclose(up, down)
