"""The ``sgbm`` backend on analytic rendered pairs, and its geometry helpers."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import omnivo.stereo as stereo
from omnivo.geometry.erp import pixel_to_ray, polar_angle_rows
from omnivo.io.calib import Calib
from omnivo.stereo.base import RigGeometry
from omnivo.stereo.matching import grey_pair, num_disparities
from omnivo.stereo.sgbm import FUSION_SCALE, max_disparity_rows, pad_rotation, polar_valid_rows
from stereo_scene import Scene, render_pair

from conftest import BASELINE, ENCLOSING_RADIUS

SEAM_COLUMNS = 3
"""Columns on each side of the longitude seam checked for artefacts."""


def _errors(result, gt):
    """Per-pixel |error| with the zero-disparity rule for missing estimates."""
    return np.where(result.valid, np.abs(result.disparity - gt), gt)


class TestRecoversRenderedDisparity:
    def test_room(self, room_pair):
        top, bottom, _, gt, calib = room_pair
        r = stereo.load("sgbm")(top, bottom, calib)
        e = _errors(r, gt)
        assert r.valid.mean() > 0.97
        assert e.mean() < 0.2
        assert (e >= 1).mean() < 0.02
        assert ((e > 3) & (e > 0.05 * gt)).mean() < 0.01

    def test_refinement_improves_on_sgbm_alone(self, room_pair):
        top, bottom, _, gt, calib = room_pair
        refined = _errors(stereo.load("sgbm")(top, bottom, calib), gt).mean()
        plain = _errors(stereo.load("sgbm", refine_iterations=0, median_size=0)(top, bottom, calib), gt).mean()
        assert refined < 0.8 * plain

    def test_uncertainty_ranks_errors(self, room_pair):
        top, bottom, _, gt, calib = room_pair
        r = stereo.load("sgbm")(top, bottom, calib)
        e, u = np.abs(r.disparity - gt)[r.valid], r.uncertainty[r.valid]
        confident = u <= np.median(u)
        assert e[confident].mean() <= 0.6 * e.mean()


class TestPasses:
    def test_range_pass_is_3way_fusion_pass_8path(self):
        m = stereo.load("sgbm")
        assert m._scale_config(0) is m.config
        assert m._scale_config(FUSION_SCALE).mode == "hh"
        assert m._scale_config(m.config.coarse_levels).mode == "3way"
        assert stereo.load("sgbm", coarse_levels=FUSION_SCALE)._scale_config(FUSION_SCALE).mode == "hh"
        assert stereo.load("sgbm", coarse_levels=1, fusion_texture=0)._scale_config(1).mode == "3way"

    def test_fusion_searches_the_frame_range_in_half_the_disparities(self, room_pair):
        top, bottom, _, _, calib = room_pair
        m = stereo.load("sgbm")
        m(top, bottom, calib)
        tables = next(iter(m._tables.values()))
        pyramid = [grey_pair(top, bottom, m.config)]
        for _ in range(max(tables.scales)):
            pyramid.append(tuple(cv2.pyrDown(g) for g in pyramid[-1]))
        limit = m._search_range(pyramid, tables)
        levels = set(next(iter(m._levels.values())))
        assert (0, num_disparities(limit)) in levels
        assert (FUSION_SCALE, num_disparities(limit / 2)) in levels
        assert num_disparities(limit / 2) * 2 ** FUSION_SCALE >= limit


class TestConstantDepth:
    """A textured sphere of radius R centred on the bottom camera: the depth is R everywhere."""

    BAND_DEG = 45.0
    """Rows within this polar distance of the horizon (the depth of small disparities near the
    poles is ill-conditioned: ∂r/∂d grows like 1/sin θ)."""

    def test_depth(self, sphere_pair):
        top, bottom, _, _, calib = sphere_pair
        r = stereo.load("sgbm")(top, bottom, calib)
        theta = np.degrees(polar_angle_rows(bottom.shape[0]))
        band = (np.abs(theta - 90) < self.BAND_DEG)[:, None] & r.valid
        assert band.sum() > 0.45 * r.valid.size
        rel = r.depth[band] / ENCLOSING_RADIUS - 1
        assert abs(np.median(rel)) < 0.005
        assert np.percentile(np.abs(rel), 95) < 0.03

    def test_disparity_everywhere(self, sphere_pair):
        top, bottom, _, gt, calib = sphere_pair
        r = stereo.load("sgbm")(top, bottom, calib)
        assert np.abs(r.disparity - gt)[r.valid].mean() < 0.08


class TestSeam:
    def test_no_artefact_at_the_longitude_seam(self):
        """A sphere straddling the seam (straight behind the rig): the error on the seam columns is
        that on the same content rolled to the image centre (half a turn of longitude)."""
        scene = Scene(spheres=(((0.0, 0.2, -1.6), 0.5), ((1.2, 0.2, 1.5), 0.5)))
        top, bottom, _, gt = render_pair(scene, BASELINE, 128, 256)
        w = gt.shape[1]
        m = stereo.load("sgbm")
        seam = np.r_[0:SEAM_COLUMNS, w - SEAM_COLUMNS:w]
        e_seam = _errors(m(top, bottom, Calib(baseline=BASELINE)), gt)[:, seam]
        roll = lambda a: np.roll(a, w // 2, axis=1)  # noqa: E731
        e_centre = _errors(m(roll(top), roll(bottom), Calib(baseline=BASELINE)), roll(gt))[:, (seam + w // 2) % w]
        assert e_seam.mean() < 1.25 * e_centre.mean() + 0.02
        assert (e_seam >= 1).mean() <= (e_centre >= 1).mean() + 0.01

    def test_rolling_the_longitude_rolls_the_result(self, room_pair):
        top, bottom, _, gt, calib = room_pair
        w = gt.shape[1]
        m = stereo.load("sgbm")
        a = m(top, bottom, calib)
        b = m(np.roll(top, w // 2, axis=1), np.roll(bottom, w // 2, axis=1), calib)
        # the seam now runs through the old image centre: the two estimates agree there
        centre = slice(w // 2 - SEAM_COLUMNS, w // 2 + SEAM_COLUMNS)
        diff = np.abs(np.roll(b.disparity, -(w // 2), axis=1) - a.disparity)[:, centre]
        both = a.valid[:, centre]
        assert np.median(diff[both]) < 0.02 and np.percentile(diff[both], 95) < 0.2


class TestValidity:
    def test_polar_rows_invalid(self, room_pair):
        top, bottom, _, _, calib = room_pair
        r = stereo.load("sgbm", polar_margin_deg=10.0)(top, bottom, calib)
        theta = np.degrees(polar_angle_rows(bottom.shape[0]))
        near_pole = (theta < 10) | (theta > 170)
        assert not r.valid[near_pole].any() and r.valid[~near_pole].mean() > 0.95

    def test_disparity_within_the_range_of_min_depth(self, room_pair):
        top, bottom, _, _, calib = room_pair
        r = stereo.load("sgbm", min_depth=2.0)(top, bottom, calib)
        rig = stereo.check_pair(top, bottom, calib)
        limit = max_disparity_rows(rig, 2.0)[:, None] + 1.0
        assert (r.disparity <= limit + 1e-4).all()


class TestGeometryTables:
    def test_max_disparity_peaks_where_expected(self):
        rig = RigGeometry(256, 512, None, 0.5)
        d = max_disparity_rows(rig, 1.0)
        # sin d_max = B / r at cos θ = −B / r
        assert d.max() == pytest.approx(math.asin(0.5) * 256 / math.pi, rel=1e-3)
        theta = polar_angle_rows(256)[np.argmax(d)]
        assert math.cos(theta) == pytest.approx(-0.5, abs=0.02)

    def test_polar_rows(self):
        ok = polar_valid_rows(RigGeometry(180, 360, None, 0.2), 5.0)
        assert ok.sum() == 170 and not ok[:5].any() and not ok[-5:].any()

    def test_pad_rotation_inverse_and_rotation_direction(self):
        rig = RigGeometry(8, 16, None, 0.2)
        pad = pad_rotation(rig, 3, 2, 4)
        img = np.arange(8 * 16, dtype=np.int32).reshape(8, 16)
        rot = pad.apply(img)
        assert rot.shape == (16 + 6, 2 + 8 + 4)
        np.testing.assert_array_equal(pad.crop(rot, 8, 16), img)
        # bottom row of the ERP (nadir side) is the leftmost unpadded rotated column
        np.testing.assert_array_equal(rot[3:3 + 16, 4], img[7])

    def test_pad_is_the_true_spherical_neighbourhood(self):
        h, w = 8, 16
        rig = RigGeometry(h, w, None, 0.2)
        pad = pad_rotation(rig, 3, 2, 4)
        # rotated (row 3 + u, column 4 + h − 1 − v) holds ERP (u, v); test the padded cells
        rows, cols = np.meshgrid(np.arange(w + 6), np.arange(h + 6), indexing="ij")
        u_ext, v_ext = rows - 3, h - 1 + 4 - cols
        src = pad.apply(np.arange(h * w, dtype=np.int32).reshape(h, w))  # each cell: its source pixel
        su, sv = src % w, src // w
        ext_ray = pixel_to_ray(np.mod(u_ext, w), np.clip(v_ext, 0, h - 1), w, h)
        # an extended row beyond a pole is the mirrored row half a turn away: same polar distance
        over = (v_ext < 0) | (v_ext >= h)
        mirrored = np.where(v_ext < 0, -1 - v_ext, 2 * h - 1 - v_ext)
        np.testing.assert_array_equal(sv[over], mirrored[over])
        np.testing.assert_array_equal(su[over], np.mod(u_ext + w // 2, w)[over])
        np.testing.assert_array_equal(su[~over], np.mod(u_ext, w)[~over])
        assert ext_ray.shape == (w + 6, h + 6, 3)

    def test_partial_fov_replicates_instead_of_wrapping(self):
        rig = RigGeometry(8, 16, (-90.0, 90.0, -45.0, 45.0), 0.2)
        pad = pad_rotation(rig, 2, 2, 2)
        su = pad.apply(np.arange(8 * 16, dtype=np.int32).reshape(8, 16)) % 16
        assert su[0].max() == 0 and su[-1].min() == 15


class TestPartialFieldOfView:
    def test_cropped_erp(self):
        """A 240° × 120° ERP: no seam to wrap, no pole to cross (edges are replicated instead)."""
        fov = (-120.0, 120.0, -60.0, 60.0)
        top, bottom, _, gt = render_pair(Scene(), BASELINE, 96, 192, fov)
        r = stereo.load("sgbm")(top, bottom, Calib(baseline=BASELINE, fov_deg=fov))
        assert r.valid.mean() > 0.95
        assert np.median(np.abs(r.disparity - gt)[r.valid]) < 0.15
