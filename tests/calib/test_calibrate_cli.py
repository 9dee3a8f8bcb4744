"""``omnivo calibrate`` and ``omnivo info``'s rig check end to end on sequence folders of the sphere world."""

import json
import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.geometry.poses import euler_rig_rotation, rotation_angle
from omnivo.io.calib import CALIB_FILE, Calib, load_calib
from omnivo.io.sequence import SequenceWriter

from sphere_world import sphere_image

H, W = 128, 256
R_TURNED = euler_rig_rotation(-1.0, 0.6, 2.0)
T_OFF = np.array([-0.008, -0.1997, 0.006])


@pytest.fixture(scope="module")
def turned_sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("calibrate") / "seq"
    with SequenceWriter(root, Calib(0.2, fps=10.0, name="turned")) as writer:
        for move in ([0.0, 0.0, 0.0], [0.2, 0.05, 0.3], [-0.3, 0.0, 0.1]):
            m = np.array(move)
            writer.add(sphere_image(H, W, R_TURNED, T_OFF + m), sphere_image(H, W, np.eye(3), m))
    return root


def test_prints_the_estimate_and_writes_it(turned_sequence, capsys):
    assert main(["calibrate", str(turned_sequence), "--frames", "3", "--write"]) == 0
    out = capsys.readouterr().out
    assert "frames: 3, matches:" in out and "with the estimate" in out and "written: the rig: block" in out
    angle = float(out.split("rotation R_bottom_top: ")[1].split("°")[0])
    assert angle == pytest.approx(np.degrees(rotation_angle(R_TURNED)), abs=0.03)
    calib = load_calib(turned_sequence)
    assert calib.name == "turned" and calib.fps == 10.0
    assert np.degrees(rotation_angle(calib.extrinsics()[0].T @ R_TURNED)) < 0.03
    assert (turned_sequence / f"{CALIB_FILE}.bak").is_file()


def test_without_write_leaves_calib_alone(turned_sequence, capsys, tmp_path):
    before = (turned_sequence / CALIB_FILE).read_text()
    assert main(["calibrate", str(turned_sequence), "--frames", "2"]) == 0
    assert "not written" in capsys.readouterr().out
    assert (turned_sequence / CALIB_FILE).read_text() == before


def test_blank_sequence_is_one_line_error(tmp_path, capsys):
    root = tmp_path / "blank"
    blank = np.full((H, W, 3), 90, dtype=np.uint8)
    with SequenceWriter(root, Calib(0.2)) as writer:
        writer.add(blank, blank)
    assert main(["calibrate", str(root)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"omnivo: error: {root}: cannot calibrate the rig from 1 frames: too few matches")
    assert "\n" not in err


def test_info_recommends_calibrate_for_a_turned_rig(tmp_path, capsys):
    root = tmp_path / "turned_ideal_calib"
    with SequenceWriter(root, Calib(0.2)) as writer:
        writer.add(sphere_image(H, W, R_TURNED, T_OFF), sphere_image(H, W))
    assert main(["info", str(root)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    pixels = float(line.split("misalignment ")[1].split(" px")[0])
    assert pixels > 1.0 and "run 'omnivo calibrate SEQ --write'" in line


def test_info_is_quiet_for_a_fitting_calib(tmp_path, capsys):
    root = tmp_path / "ideal"
    with SequenceWriter(root, Calib(0.2)) as writer:
        writer.add(sphere_image(H, W, np.eye(3), np.array([0.0, -0.2, 0.0])), sphere_image(H, W))
    assert main(["info", str(root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["column_misalignment_px"] < 0.1
