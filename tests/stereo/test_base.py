"""The stereo interface: registry, typed configs, input checks, result contract of every backend."""

from __future__ import annotations

import numpy as np
import pytest

import omnivo.stereo as stereo
from omnivo.errors import ConfigError, InputError
from omnivo.io.calib import Calib
from omnivo.stereo.base import MAX_CACHED_GEOMETRIES, RigGeometry, StereoResult


class TestRegistry:
    def test_builtins_available(self):
        assert {"sgbm", "cubemap", "hos", "gt"} <= set(stereo.available())
        assert set(IMAGE_BACKENDS) == set(stereo.available()) - {"gt"}

    def test_unknown_backend_names_the_choices(self):
        with pytest.raises(ConfigError, match="unknown stereo backend 'nope'.*sgbm"):
            stereo.load("nope")

    def test_unknown_config_key_is_named(self):
        with pytest.raises(ConfigError, match="sgbm config: unknown key 'blocksize'"):
            stereo.load("sgbm", blocksize=5)

    def test_wrong_type_and_range_are_named(self):
        with pytest.raises(ConfigError, match="sgbm config.block_size: expected an integer, got 2.5"):
            stereo.load("sgbm", block_size=2.5)
        with pytest.raises(ConfigError, match="sgbm config.block_size: must be odd"):
            stereo.load("sgbm", block_size=4)
        with pytest.raises(ConfigError, match="sgbm config.min_depth: must be > 0"):
            stereo.load("sgbm", min_depth=-1.0)
        with pytest.raises(ConfigError, match="sgbm config.mode: expected one of"):
            stereo.load("sgbm", mode="fast")
        with pytest.raises(ConfigError, match="sgbm config.block_size: expected a number, got '5'"):
            stereo.load("sgbm", block_size="5")

    def test_config_values_are_applied_and_coerced(self):
        m = stereo.load("sgbm", min_depth=1, block_size=7.0)
        assert m.config.min_depth == 1.0 and isinstance(m.config.min_depth, float)
        assert m.config.block_size == 7 and isinstance(m.config.block_size, int)
        m = stereo.load("sgbm", min_depth=np.float32(0.5), block_size=np.int64(9), gain_normalise=np.bool_(False))
        assert (m.config.min_depth, m.config.block_size, m.config.gain_normalise) == (0.5, 9, False)
        assert type(m.config.block_size) is int and type(m.config.gain_normalise) is bool

    def test_register_refuses_a_second_class_under_a_taken_name(self):
        with pytest.raises(ValueError, match="already registered"):
            stereo.register("sgbm")(type("Other", (stereo.StereoMatcher,), {}))


def _pair(h=32, w=64, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


class TestInputChecks:
    calib = Calib(baseline=0.2)

    def test_different_sizes(self):
        top, _ = _pair(32, 64)
        _, bottom = _pair(32, 66)
        with pytest.raises(InputError, match="differ in size"):
            stereo.check_pair(top, bottom, self.calib)

    def test_grey(self):
        top, bottom = _pair()
        with pytest.raises(InputError, match="grey"):
            stereo.check_pair(top[..., 0], bottom, self.calib)

    def test_rgba(self):
        top, bottom = _pair()
        rgba = np.dstack([bottom, np.full(bottom.shape[:2], 255, np.uint8)])
        with pytest.raises(InputError, match="RGBA"):
            stereo.check_pair(top, rgba, self.calib)

    def test_not_uint8(self):
        top, bottom = _pair()
        with pytest.raises(InputError, match="uint8"):
            stereo.check_pair(top.astype(np.float32), bottom, self.calib)

    @pytest.mark.parametrize("baseline", [0.0, -0.2, float("nan"), float("inf")])
    def test_bad_baseline(self, baseline):
        top, bottom = _pair()
        calib = type("C", (), {"baseline": baseline, "fov_deg": None})()
        with pytest.raises(InputError, match="baseline"):
            stereo.check_pair(top, bottom, calib)

    def test_size_mismatch_with_calibration(self):
        top, bottom = _pair(32, 64)
        with pytest.raises(InputError, match="width 128"):
            stereo.check_pair(top, bottom, Calib(baseline=0.2, width=128, height=32))

    def test_every_backend_checks_inputs(self):
        top, bottom = _pair()
        for name in stereo.available():
            with pytest.raises(InputError):
                stereo.load(name)(top[..., :2], bottom[..., :2], self.calib)

    def test_geometry_key(self):
        top, bottom = _pair(32, 64)
        rig = stereo.check_pair(top, bottom, Calib(baseline=0.2, fov_deg=(-180, 180, -90, 90)))
        assert rig == RigGeometry(32, 64, (-180.0, 180.0, -90.0, 90.0), 0.2)


class TestStereoResult:
    def test_from_disparity_marks_invalid(self):
        disp = np.array([[1.0, 2.0], [0.0, np.nan]], np.float32)
        unc = np.full((2, 2), 0.3, np.float32)
        valid = np.array([[True, False], [True, True]])
        r = StereoResult.from_disparity(disp, unc, valid, baseline=0.2)
        np.testing.assert_array_equal(r.valid, [[True, False], [False, False]])
        assert r.depth[0, 0] > 0 and (r.depth[~r.valid] == 0).all()
        assert (r.disparity[~r.valid] == 0).all() and np.isinf(r.uncertainty[~r.valid]).all()


CONTRACT_MEDIAN_ERROR_PX = {"hos": 2.0}
"""Median |d − d_gt| (px) a backend must reach on the analytic room pair; default 0.5.  The bundled
`hos` checkpoint is the under-trained CPU `tiny` (README: 37 min of training): 1.26 px here."""


IMAGE_BACKENDS = [name for name in stereo.available() if not hasattr(stereo.backend_class(name), "from_frame")]
"""The backends that match image pairs: not the frame oracles (``from_frame``: ``gt``, test_gt_depth.py)."""
SLOW_BACKENDS = {"hos"}
"""Backends whose contract tests run a network at full size (about 35 s on 2 cores): marked slow."""


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_BACKENDS else n
                                  for n in IMAGE_BACKENDS])
class TestContract:
    """Shapes, dtypes, units and invalid marking of every registered backend."""

    @pytest.fixture(autouse=True)
    def _skip_without_weights(self, name):
        """A learned backend without bundled weights (``hos`` before its checkpoint ships) cannot run
        with its default config; it is tested with a checkpoint made in its own tests."""
        missing = getattr(stereo.backend_class(name), "weights_missing", None)
        reason = missing() if missing is not None else None
        if reason:
            pytest.skip(f"'{name}': {reason}")

    def test_result_contract(self, name, room_pair):
        from omnivo.geometry.spherical_stereo import disparity_px_to_depth

        top, bottom, _, gt, calib = room_pair
        r = stereo.load(name)(top, bottom, calib)
        h, w = bottom.shape[:2]
        for field, dtype in (("disparity", np.float32), ("depth", np.float32),
                             ("uncertainty", np.float32), ("valid", np.bool_)):
            arr = getattr(r, field)
            assert arr.shape == (h, w) and arr.dtype == dtype, field
        assert r.valid.mean() > 0.3
        assert (r.depth[~r.valid] == 0).all() and (r.depth[r.valid] > 0).all()
        assert (r.disparity[~r.valid] == 0).all()
        assert np.isfinite(r.uncertainty[r.valid]).all() and (r.uncertainty[r.valid] > 0).all()
        # units: disparity in ERP px consistent with depth in metres for the calibration's baseline
        np.testing.assert_allclose(r.depth[r.valid],
                                   disparity_px_to_depth(r.disparity, calib.baseline)[r.valid], rtol=1e-4)
        # and close to the truth in px on most pixels
        assert np.median(np.abs(r.disparity - gt)[r.valid]) < CONTRACT_MEDIAN_ERROR_PX.get(name, 0.5)

    def test_a_clone_matches_bit_for_bit_in_another_thread_with_its_own_tables(self, name, room_pair):
        from concurrent.futures import ThreadPoolExecutor

        top, bottom, _, _, calib = room_pair
        m = stereo.load(name)
        twin = m.clone()
        assert type(twin) is type(m) and twin.config == m.config and twin is not m
        with ThreadPoolExecutor(2) as pool:  # both at once: no shared cache between them
            a, b = pool.map(lambda matcher: matcher(top, bottom, calib), (m, twin))
        assert m._tables and twin._tables and twin._tables.keys() == m._tables.keys()
        assert all(m._tables[k] is not twin._tables[k] for k in m._tables)
        for field in ("disparity", "depth", "uncertainty", "valid"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)

    def test_tables_cached_per_geometry(self, name, room_pair):
        top, bottom, _, _, calib = room_pair
        m = stereo.load(name)
        m(top, bottom, calib)
        tables = m.tables(stereo.check_pair(top, bottom, calib))
        m(top, bottom, calib)
        assert m.tables(stereo.check_pair(top, bottom, calib)) is tables
        for i in range(MAX_CACHED_GEOMETRIES + 1):
            m.tables(RigGeometry(16, 32, None, 0.1 + i))
        assert len(m._tables) == MAX_CACHED_GEOMETRIES
