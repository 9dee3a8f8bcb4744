import math

import numpy as np
import pytest

from omnivo.geometry.poses import rotation_angle
from omnivo.vo.place_recognition import (DescriptorConfig, KeyframeDatabase, describe, longitude_shift, similarity,
                                         yaw_rotation)
from sphere_world import sphere_image

H, W = 128, 256


def R_y(a):
    """CONVENTIONS.md's R_y: R_y(a) · (0, 0, 1) is the heading (sin a, 0, cos a)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def grey(img):
    return img[..., 0]


class TestDescribe:
    def test_a_column_roll_leaves_the_magnitudes_unchanged(self):
        img = grey(sphere_image(H, W))
        a = describe(img)
        # a roll by whole columns of the small image (256 → 128 columns: 2 pixels) is exact,
        np.testing.assert_allclose(a.magnitude, describe(np.roll(img, 38, axis=1)).magnitude, atol=1e-5)
        # one by half a small column is not, but nearly (area averaging)
        np.testing.assert_allclose(a.magnitude, describe(np.roll(img, 37, axis=1)).magnitude, atol=2e-3)
        assert np.linalg.norm(a.magnitude) == pytest.approx(1.0)

    @pytest.mark.parametrize("psi_deg", [-150.0, -33.3, 12.7, 91.0])
    def test_heading_invariant_and_the_phase_gives_the_yaw(self, psi_deg):
        psi = math.radians(psi_deg)
        a = describe(grey(sphere_image(H, W)))
        b = describe(grey(sphere_image(H, W, R_y(psi))))       # camera b = a turned by R_y(ψ)
        assert similarity(a, b) > 0.99
        shift = longitude_shift(a, b)
        assert math.degrees(abs(math.remainder(shift + psi, 2 * math.pi))) < 0.05   # b(λ) = a(λ + ψ); measured ≤ 0.002°
        error = np.degrees(rotation_angle(yaw_rotation(shift).T @ R_y(psi)))
        assert error < 0.05

    def test_another_place_is_less_similar(self):
        here = describe(grey(sphere_image(H, W)))
        turned = describe(grey(sphere_image(H, W, R_y(1.0))))
        elsewhere = describe(grey(sphere_image(H, W, np.eye(3), np.array([1.2, 0.3, -1.0]))))
        assert similarity(here, elsewhere) < similarity(here, turned) - 0.05


class TestKeyframeDatabase:
    def test_query_skips_recent_keyframes_and_ranks_by_similarity(self):
        db = KeyframeDatabase()
        places = [np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.5]), np.array([-1.0, 0.2, -0.8])]
        for i, p in enumerate(places):
            db.add(i, describe(grey(sphere_image(H, W, np.eye(3), p))))
        query = describe(grey(sphere_image(H, W, R_y(2.0), places[0])))    # place 0, facing elsewhere
        best = db.query(query, before=10, top=3)
        assert best[0][0] == 0 and best[0][1] > 0.99 and best[1][1] < best[0][1]
        assert [i for i, _ in db.query(query, before=3, skip_recent=2)] == [0]
        assert db.query(query, before=2, skip_recent=2) == []

    def test_memory_is_bounded(self):
        cfg = DescriptorConfig()
        db = KeyframeDatabase(capacity=5)
        d = describe(grey(sphere_image(H, W)), cfg)
        for i in range(12):
            db.add(i, d)
        assert len(db) == 5 and db.indices == list(range(7, 12))
        per_keyframe = cfg.rows * cfg.harmonics * (4 + 8)   # float32 magnitude + complex64 spectrum
        assert db.nbytes() == 5 * per_keyframe
