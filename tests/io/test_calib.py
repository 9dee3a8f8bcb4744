import math

import pytest

from omnivo.errors import InputError, SequenceError
from omnivo.io.calib import CALIB_FILE, Calib, load_calib, save_calib


def write(tmp_path, text: str):
    path = tmp_path / CALIB_FILE
    path.write_text(text)
    return path


def assert_error(path, *fragments):
    with pytest.raises(SequenceError) as e:
        load_calib(path)
    message = str(e.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message
    return message


class TestLoadCalib:
    def test_all_keys(self, tmp_path):
        path = write(tmp_path, "baseline: 0.2\nfov_deg: [-180, 180, -60, 45]\nfps: 30\nname: hall\nnotes: real\n")
        calib = load_calib(path)
        assert calib == Calib(0.2, (-180.0, 180.0, -60.0, 45.0), 30.0, name="hall", notes="real")
        assert isinstance(calib.fov_deg, tuple) and isinstance(calib.fps, float)

    def test_folder_path_reads_its_calib(self, tmp_path):
        write(tmp_path, "baseline: 0.3\n")
        assert load_calib(tmp_path).baseline == 0.3

    def test_missing_file(self, tmp_path):
        assert_error(tmp_path / CALIB_FILE, "missing")

    def test_malformed_yaml(self, tmp_path):
        assert_error(write(tmp_path, "baseline: [0.2\nfps: 3\n"), "malformed YAML", "line")

    def test_not_a_mapping(self, tmp_path):
        assert_error(write(tmp_path, "- 0.2\n"), "mapping")

    def test_unknown_keys_are_named(self, tmp_path):
        message = assert_error(write(tmp_path, "baseline: 0.2\nfocal: 3\nwidth: 10\n"), "unknown key")
        assert "focal" in message and "width" in message

    def test_baseline_missing(self, tmp_path):
        assert_error(write(tmp_path, "fps: 10\n"), "'baseline'", "missing")

    @pytest.mark.parametrize("value", ["0", "-0.1", ".nan", ".inf", "abc", "true"])
    def test_bad_baseline(self, tmp_path, value):
        assert_error(write(tmp_path, f"baseline: {value}\n"), "baseline must be a finite number > 0")

    @pytest.mark.parametrize(
        "value",
        ["[-180, 180, -90]", "[-180, 180, -90, 91]", "[-190, 180, -90, 90]", "[10, -10, -90, 90]",
         "[-180, 180, 30, 30]", "[a, b, c, d]", "90"],
    )
    def test_bad_fov(self, tmp_path, value):
        assert_error(write(tmp_path, f"baseline: 0.2\nfov_deg: {value}\n"), "fov_deg")

    @pytest.mark.parametrize("value", ["0", "-5", ".inf"])
    def test_bad_fps(self, tmp_path, value):
        assert_error(write(tmp_path, f"baseline: 0.2\nfps: {value}\n"), "fps must be a finite number > 0")

    def test_name_must_be_text(self, tmp_path):
        assert_error(write(tmp_path, "baseline: 0.2\nname: [1, 2]\n"), "name must be text")


class TestSaveCalib:
    @pytest.mark.parametrize(
        "calib",
        [Calib(0.2), Calib(1 / 3, (-90.0, 90.0, -45.5, 60.25), 29.97, name="a: b", notes="two\nlines")],
    )
    def test_round_trip(self, tmp_path, calib):
        save_calib(tmp_path / CALIB_FILE, calib)
        assert load_calib(tmp_path / CALIB_FILE) == calib

    def test_size_is_not_stored(self, tmp_path):
        save_calib(tmp_path / CALIB_FILE, Calib(0.2, width=64, height=32))
        text = (tmp_path / CALIB_FILE).read_text()
        assert text == "baseline: 0.2\n"


class TestCalib:
    def test_bad_value_raises_input_error(self):
        with pytest.raises(InputError, match="baseline"):
            Calib(-1.0)
        with pytest.raises(InputError, match="width"):
            Calib(0.2, width=0)

    def test_values_are_normalised(self):
        calib = Calib(1, [-180, 180, -90, 90], 10)
        assert calib.fov_deg == (-180.0, 180.0, -90.0, 90.0) and isinstance(calib.baseline, float)
        assert math.isclose(calib.fps, 10.0)


TURNED = [[0.9998477, -0.0174524, 0.0], [0.0174524, 0.9998477, 0.0], [0.0, 0.0, 1.0]]
"""A top camera turned by 1° about z (rounded to 7 digits: orthonormal within 1e-6)."""


def rig_yaml(R, t, baseline=0.2) -> str:
    return f"baseline: {baseline}\nrig:\n  R_bottom_top: {R}\n  t_bottom_top: {t}\n"


class TestRigBlock:
    def test_read_and_round_trip(self, tmp_path):
        path = write(tmp_path, rig_yaml(TURNED, [0.01, -0.1997, 0.0]))
        calib = load_calib(path)
        R, t = calib.extrinsics()
        assert not calib.is_ideal
        assert R[0, 1] == pytest.approx(-0.0174524) and t[1] == pytest.approx(-0.1997)
        save_calib(tmp_path / "again.yaml", calib)
        assert load_calib(tmp_path / "again.yaml") == calib

    def test_absent_block_is_the_ideal_rig(self, tmp_path):
        calib = load_calib(write(tmp_path, "baseline: 0.25\n"))
        R, t = calib.extrinsics()
        assert calib.is_ideal
        assert R.tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]] and t.tolist() == [0.0, -0.25, 0.0]

    @pytest.mark.parametrize("R, fragment", [
        ([[1, 0, 0], [0, 1, 0], [0, 0, -1]], "det = -1.000000"),
        ([[1, 0.01, 0], [0, 1, 0], [0, 0, 1]], "not a proper rotation"),
        ([[1, 0, 0], [0, 1, 0]], "rig.R_bottom_top must be a 3x3 matrix"),
        ([[1, 0, 0], [0, 1, 0], [0, "a", 1]], "rig.R_bottom_top row 3 must be 3 finite numbers"),
    ])
    def test_bad_rotation(self, tmp_path, R, fragment):
        assert_error(write(tmp_path, rig_yaml(R, [0, -0.2, 0])), fragment)

    def test_length_must_agree_with_the_baseline(self, tmp_path):
        message = assert_error(write(tmp_path, rig_yaml(TURNED, [0.0, -0.2015, 0.0])), "rig.t_bottom_top",
                               "0.2015 m", "baseline is 0.2 m")
        assert "\n" not in message
        load_calib(write(tmp_path, rig_yaml(TURNED, [0.0, -0.2009, 0.0])))  # within 1 mm

    def test_side_by_side_rig_is_refused(self, tmp_path):
        assert_error(write(tmp_path, rig_yaml(TURNED, [0.2, 0.0, 0.0])), "90.0° away", "not a top-bottom rig")
        tilt_29 = [0.2 * math.sin(math.radians(29)), -0.2 * math.cos(math.radians(29)), 0.0]
        load_calib(write(tmp_path, rig_yaml(TURNED, tilt_29)))

    @pytest.mark.parametrize("block, fragment", [
        ("rig: 3\n", "rig must be a mapping"),
        ("rig:\n  R_bottom_top: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "rig.t_bottom_top is missing"),
        ("rig:\n  R_bottom_top: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n  t_bottom_top: [0, -0.2, 0]\n  R: 1\n",
         "unknown key(s) rig.R"),
    ])
    def test_bad_block(self, tmp_path, block, fragment):
        assert_error(write(tmp_path, "baseline: 0.2\n" + block), fragment)
