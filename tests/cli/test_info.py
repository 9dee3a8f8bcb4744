import json
from pathlib import Path

import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.io.calib import Calib
from omnivo.io.sequence import SequenceWriter

REAL_DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "360sdnet_realworld"
H, W = 4, 8


@pytest.fixture
def tiny(tmp_path):
    rng = np.random.default_rng(0)
    root = tmp_path / "tiny"
    with SequenceWriter(root, Calib(0.25, fov_deg=(-180, 180, -60, 60), fps=20.0, name="tiny")) as w:
        for i in range(5):
            img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
            w.add(img, img, pose=np.eye(4), depth=np.ones((H, W)))
    (root / "scene.ply").write_text("ply\n")
    return root


def test_text(tiny, capsys):
    assert main(["info", str(tiny)]) == 0
    out = capsys.readouterr().out
    for line in ["frames:             5", f"image size:         {W} x {H} px", "baseline:           0.25 m",
                 "lon [-180, 180] deg, lat [-60, 60] deg (partial)", "duration:           0.200 s",
                 "fps:                20", "ground-truth poses: yes", "ground-truth depth: yes",
                 "scene mesh:         yes"]:
        assert line in out


def test_json(tiny, capsys):
    assert main(["info", "--json", str(tiny)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 5 and (info["width"], info["height"]) == (W, H)
    assert info["fov_deg"] == [-180.0, 180.0, -60.0, 60.0] and not info["full_sphere"]
    assert info["duration_s"] == pytest.approx(0.2) and info["fps"] == 20.0
    assert info["has_gt_poses"] and info["has_depth"] and info["has_scene_mesh"]


def test_without_ground_truth(tmp_path, capsys):
    rng = np.random.default_rng(1)
    with SequenceWriter(tmp_path / "s", Calib(0.1)) as w:
        w.add(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    assert main(["info", "--json", str(tmp_path / "s")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["full_sphere"] and info["fps"] == 10.0 and info["duration_s"] == 0.0
    assert not (info["has_gt_poses"] or info["has_depth"] or info["has_scene_mesh"])


@pytest.mark.parametrize("name", ["hall", "room", "stairs"])
def test_real_data(name, capsys):
    if not (REAL_DATA / name / "calib.yaml").is_file():
        pytest.skip(f"shared test data absent: {REAL_DATA / name}")
    assert main(["info", "--json", str(REAL_DATA / name)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["frames"], info["width"], info["height"], info["baseline"]) == (1, 1024, 512, 0.2)
    assert info["name"] == f"360sdnet-realworld-{name}"


def test_error_is_one_line_without_traceback(tiny, capsys):
    (tiny / "calib.yaml").write_text("baseline: -1\n")
    assert main(["info", str(tiny)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err
    assert lines[0].startswith("omnivo: error: ") and str(tiny / "calib.yaml") in lines[0] and "baseline" in lines[0]


def test_missing_folder(tmp_path, capsys):
    assert main(["info", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.strip() == f"omnivo: error: {tmp_path / 'none'}: sequence folder does not exist"
