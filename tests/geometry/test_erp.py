import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omnivo.geometry.erp import (
    FULL_FOV,
    fov_radians,
    is_full_sphere,
    lat_range,
    lonlat_grid,
    lonlat_to_pixel,
    lonlat_to_ray,
    pixel_to_lonlat,
    pixel_to_ray,
    point_to_pixel_jacobian,
    polar_angle,
    polar_angle_rows,
    ray_grid,
    ray_to_lonlat,
    ray_to_pixel,
)

from .synthetic import FEW_EXAMPLES

PARTIAL_FOV = [-100.0, 80.0, -60.0, 75.0]
fovs = st.sampled_from([None, PARTIAL_FOV, [-180.0, 180.0, -45.0, 45.0]])
sizes = st.tuples(st.integers(2, 300), st.integers(2, 600))


class TestFovRadians:
    def test_full_sphere_default(self):
        assert fov_radians(None) == pytest.approx((-math.pi, math.pi, -math.pi / 2, math.pi / 2))
        assert fov_radians(FULL_FOV) == fov_radians(None)

    def test_partial(self):
        assert fov_radians([-90, 90, -30, 60]) == pytest.approx(
            (-math.pi / 2, math.pi / 2, -math.pi / 6, math.pi / 3))

    @pytest.mark.parametrize("bad", [[-190, 180, -90, 90], [0, 0, -90, 90], [-10, 10, 30, -30],
                                     [-10, 10, -90, 91], [1, 2, 3]])
    def test_invalid_raises(self, bad):
        with pytest.raises(ValueError, match="fov_deg"):
            fov_radians(bad)


class TestIsFullSphere:
    def test_values(self):
        assert is_full_sphere(None) and is_full_sphere(FULL_FOV)
        assert is_full_sphere([-180, 180, -45, 45])      # columns wrap although latitudes are cut
        assert not is_full_sphere([-179, 180, -90, 90])


class TestLatRange:
    def test_values(self):
        assert lat_range() == pytest.approx(math.pi)
        assert lat_range([-180, 180, -45, 90]) == pytest.approx(math.radians(135))


class TestPixelToLonlat:
    def test_convention_known_values(self):
        h, w = 256, 512
        # continuous position (W/2, H/2), i.e. index (W/2 − 0.5, H/2 − 0.5), is the image centre
        lon, lat = pixel_to_lonlat(w / 2 - 0.5, h / 2 - 0.5, w, h)
        assert lon == pytest.approx(0, abs=1e-15) and lat == pytest.approx(0, abs=1e-15)
        # the top row's centre is at −π/2 + π/(2H); row index −0.5 is the top edge = straight up
        assert pixel_to_lonlat(0, 0, w, h)[1] == pytest.approx(-math.pi / 2 + math.pi / (2 * h), abs=1e-15)
        assert pixel_to_lonlat(0, -0.5, w, h)[1] == pytest.approx(-math.pi / 2, abs=1e-15)
        # left edge of the image is λ = −π, index u = W/4 − 0.5 is λ = −π/2
        assert pixel_to_lonlat(-0.5, 0, w, h)[0] == pytest.approx(-math.pi, abs=1e-15)
        assert pixel_to_lonlat(w / 4 - 0.5, 0, w, h)[0] == pytest.approx(-math.pi / 2, abs=1e-15)

    def test_formula_of_the_conventions(self):
        h, w = 37, 91
        u, v = np.arange(w)[None], np.arange(h)[:, None]
        lon, lat = pixel_to_lonlat(u, v, w, h)
        np.testing.assert_allclose(lon, (u + 0.5) / w * 2 * np.pi - np.pi, atol=1e-15)
        np.testing.assert_allclose(lat, (v + 0.5) / h * np.pi - np.pi / 2, atol=1e-15)

    def test_partial_fov_spans_the_range_with_the_centre_rule(self):
        h, w = 50, 120
        lon, lat = pixel_to_lonlat(np.array([-0.5, w - 0.5]), np.array([-0.5, h - 0.5]), w, h, PARTIAL_FOV)
        np.testing.assert_allclose(np.degrees(lon), [-100, 80], atol=1e-12)
        np.testing.assert_allclose(np.degrees(lat), [-60, 75], atol=1e-12)

    def test_integer_inputs(self):
        lon, _ = pixel_to_lonlat(np.array([0, 1]), np.array([0, 1]), 4, 2)
        assert lon.dtype == np.float64


class TestLonlatToPixel:
    @FEW_EXAMPLES
    @given(size=sizes, fov=fovs, fu=st.floats(0, 1), fv=st.floats(0, 1))
    def test_round_trip(self, size, fov, fu, fv):
        h, w = size
        u, v = fu * w - 0.5, fv * h - 0.5
        u2, v2 = lonlat_to_pixel(*pixel_to_lonlat(u, v, w, h, fov), w, h, fov)
        assert abs(u2 - u) < 1e-9 and abs(v2 - v) < 1e-9


class TestLonlatToRay:
    def test_axes(self):
        rays = lonlat_to_ray(np.array([0.0, math.pi / 2, math.pi, 0.0, 0.0]),
                             np.array([0.0, 0.0, 0.0, -math.pi / 2, math.pi / 2]))
        expected = [[0, 0, 1], [1, 0, 0], [0, 0, -1], [0, -1, 0], [0, 1, 0]]   # fwd, right, back, up, down
        np.testing.assert_allclose(rays, expected, atol=1e-15)

    def test_formula_and_unit_length(self):
        lon, lat = np.random.default_rng(0).uniform(-3, 3, (2, 50))
        rays = lonlat_to_ray(lon, lat)
        np.testing.assert_allclose(rays, np.stack([np.cos(lat) * np.sin(lon), np.sin(lat),
                                                   np.cos(lat) * np.cos(lon)], -1), atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1, atol=1e-15)


class TestRayToLonlat:
    @FEW_EXAMPLES
    @given(lon=st.floats(-math.pi + 1e-6, math.pi), lat=st.floats(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6),
           scale=st.floats(1e-3, 1e3))
    def test_round_trip_any_length(self, lon, lat, scale):
        lon2, lat2 = ray_to_lonlat(lonlat_to_ray(lon, lat) * scale)
        assert abs(lon2 - lon) < 1e-9 and abs(lat2 - lat) < 1e-9

    def test_torch_matches_numpy(self):
        import torch
        rays = np.random.default_rng(1).normal(size=(20, 3))
        out = ray_to_lonlat(torch.as_tensor(rays))
        for a, b in zip(out, ray_to_lonlat(rays)):
            np.testing.assert_allclose(a.numpy(), b, atol=1e-15)


class TestPixelToRay:
    def test_centre_looks_forward_and_up_is_minus_y(self):
        h, w = 64, 128
        np.testing.assert_allclose(pixel_to_ray(w / 2 - 0.5, h / 2 - 0.5, w, h), [0, 0, 1], atol=1e-15)
        np.testing.assert_allclose(pixel_to_ray(w / 2 - 0.5, -0.5, w, h), [0, -1, 0], atol=1e-15)
        np.testing.assert_allclose(pixel_to_ray(3 * w / 4 - 0.5, h / 2 - 0.5, w, h), [1, 0, 0], atol=1e-15)

    @FEW_EXAMPLES
    @given(size=sizes, fov=fovs, fu=st.floats(0.01, 0.99), fv=st.floats(0.01, 0.99))
    def test_round_trip(self, size, fov, fu, fv):
        h, w = size
        u, v = fu * w - 0.5, fv * h - 0.5
        u2, v2 = ray_to_pixel(pixel_to_ray(u, v, w, h, fov), w, h, fov)
        assert abs(u2 - u) < 1e-9 and abs(v2 - v) < 1e-9

    def test_torch_matches_numpy(self):
        import torch
        u, v = np.array([0.0, 10.5, 99.0]), np.array([3.0, 0.0, 49.0])
        out = pixel_to_ray(torch.as_tensor(u), torch.as_tensor(v), 100, 50, PARTIAL_FOV)
        np.testing.assert_allclose(out.numpy(), pixel_to_ray(u, v, 100, 50, PARTIAL_FOV), atol=1e-15)


class TestRayToPixel:
    def test_outside_partial_fov_is_outside_the_image(self):
        u, v = ray_to_pixel(np.array([0.0, 0.0, -1.0]), 100, 50, PARTIAL_FOV)   # λ = π, not seen
        assert u > 99.5


class TestPointToPixelJacobian:
    @pytest.mark.parametrize("fov", [None, PARTIAL_FOV])
    def test_pixel_is_ray_to_pixel_at_any_distance(self, fov):
        rng = np.random.default_rng(0)
        p = rng.normal(size=(50, 3)) * rng.uniform(0.1, 30.0, size=(50, 1))
        u, v, _ = point_to_pixel_jacobian(p, 64, 32, fov)
        ur, vr = ray_to_pixel(p / np.linalg.norm(p, axis=1, keepdims=True), 64, 32, fov)
        np.testing.assert_allclose(u, ur, atol=1e-12)
        np.testing.assert_allclose(v, vr, atol=1e-12)

    @pytest.mark.parametrize("fov", [None, PARTIAL_FOV])
    def test_matches_central_differences(self, fov):
        rng = np.random.default_rng(1)
        p = rng.normal(size=(40, 3)) * 3.0
        p = p[np.hypot(p[:, 0], p[:, 2]) > 0.3]   # away from the vertical axis
        _, _, J = point_to_pixel_jacobian(p, 512, 256, fov)
        h = 1e-6
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = h
            up, vp, _ = point_to_pixel_jacobian(p + dp, 512, 256, fov)
            um, vm, _ = point_to_pixel_jacobian(p - dp, 512, 256, fov)
            np.testing.assert_allclose(J[:, 0, k], (up - um) / (2 * h), rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(J[:, 1, k], (vp - vm) / (2 * h), rtol=1e-5, atol=1e-6)

    def test_moving_along_the_ray_does_not_move_the_pixel(self):
        p = np.array([[1.0, -0.5, 2.0], [-3.0, 2.0, -1.0]])
        _, _, J = point_to_pixel_jacobian(p, 512, 256)
        np.testing.assert_allclose(np.einsum("nij,nj->ni", J, p), 0.0, atol=1e-12)

    def test_known_value_at_the_centre_column(self):
        # a point 2 m ahead: one pixel is 2π/512 rad, so a 1 cm step right moves u by 0.005·512/(2π)
        _, _, J = point_to_pixel_jacobian(np.array([[0.0, 0.0, 2.0]]), 512, 256)
        assert J[0, 0, 0] == pytest.approx(512 / (2 * math.pi) / 2.0)
        assert J[0, 1, 1] == pytest.approx(256 / math.pi / 2.0)     # y down = v grows


class TestGrids:
    def test_lonlat_grid_matches_pixel_to_lonlat(self):
        lon, lat = lonlat_grid(5, 8, PARTIAL_FOV)
        assert lon.shape == lat.shape == (5, 8)
        ref = pixel_to_lonlat(np.arange(8)[None], np.arange(5)[:, None], 8, 5, PARTIAL_FOV)
        np.testing.assert_allclose(lon, np.broadcast_to(ref[0], (5, 8)))
        np.testing.assert_allclose(lat, np.broadcast_to(ref[1], (5, 8)))

    def test_ray_grid(self):
        rays = ray_grid(6, 12, dtype=np.float32)
        assert rays.shape == (6, 12, 3) and rays.dtype == np.float32
        np.testing.assert_allclose(rays[4, 7], pixel_to_ray(7, 4, 12, 6), atol=1e-7)


class TestPolarAngle:
    def test_known_values(self):
        np.testing.assert_allclose(polar_angle(np.array([-math.pi / 2, 0.0, math.pi / 2])),
                                   [math.pi, math.pi / 2, 0.0], atol=1e-15)   # up, horizon, down

    def test_rows(self):
        h = 10
        theta = polar_angle_rows(h)
        np.testing.assert_allclose(theta, math.pi / 2 - pixel_to_lonlat(0, np.arange(h), 1, h)[1], atol=1e-15)
        assert theta[0] == pytest.approx(math.pi - math.pi / (2 * h))
        theta_p = polar_angle_rows(4, [-180, 180, -90, 0])
        np.testing.assert_allclose(theta_p, math.pi - (np.arange(4) + 0.5) / 4 * math.pi / 2, atol=1e-15)
