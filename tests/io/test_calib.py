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
