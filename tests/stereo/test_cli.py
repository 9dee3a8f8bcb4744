"""``omnivo stereo`` and ``omnivo eval-stereo`` end to end on tiny analytic data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnivo.cli.main import main
from omnivo.cli.stereo import parse_frames
from omnivo.errors import InputError
from omnivo.io.calib import Calib
from omnivo.io.images import write_rgb
from omnivo.io.pairs import PairSample, prepare_pairs_folder, write_pair, write_pairs_index
from omnivo.io.sequence import SequenceWriter
from stereo_scene import Scene, render_pair

from conftest import BASELINE

H, W = 64, 128


@pytest.fixture(scope="module")
def small_pair():
    return render_pair(Scene(), BASELINE, H, W)


class TestParseFrames:
    @pytest.mark.parametrize("spec, expected", [(None, [0, 1, 2, 3, 4]), ("0:2", [0, 1]), ("3,1", [1, 3]),
                                                ("::2", [0, 2, 4]), ("-1", [4]), ("0:2,4", [0, 1, 4])])
    def test_specs(self, spec, expected):
        assert parse_frames(spec, 5) == expected

    @pytest.mark.parametrize("spec", ["7", "a:b", "1:2:0", "3:1", "1:2:3:4"])
    def test_bad(self, spec):
        with pytest.raises(InputError, match="--frames"):
            parse_frames(spec, 5)


class TestStereoCommand:
    def test_sequence(self, tmp_path, small_pair):
        top, bottom, depth, _ = small_pair
        seq = tmp_path / "seq"
        with SequenceWriter(seq, Calib(baseline=BASELINE)) as w:
            for _ in range(3):
                w.add(top, bottom)
        out = tmp_path / "out"
        assert main(["stereo", str(seq), "--out", str(out), "--frames", "1:3", "--quiet"]) == 0
        assert sorted(p.name for p in out.iterdir()) == ["000001", "000002"]
        frame = out / "000001"
        names = {"disparity.npy", "depth.npy", "uncertainty.npy", "disparity.png", "depth.png",
                 "uncertainty.png", "points.ply"}
        assert names <= {p.name for p in frame.iterdir()}
        d = np.load(frame / "depth.npy")
        assert d.shape == (H, W) and d.dtype == np.float32
        ok = d > 0
        assert np.median(np.abs(d[ok] - depth[ok]) / depth[ok]) < 0.05
        import open3d as o3d

        cloud = o3d.io.read_point_cloud(str(frame / "points.ply"))
        assert len(cloud.points) == ok.sum() and cloud.has_colors()

    def test_image_pair_needs_a_baseline(self, tmp_path, small_pair, capsys):
        top, bottom, _, _ = small_pair
        write_rgb(tmp_path / "t.png", top)
        write_rgb(tmp_path / "b.png", bottom)
        args = ["stereo", str(tmp_path / "t.png"), str(tmp_path / "b.png"), "--out", str(tmp_path / "o"), "--quiet"]
        assert main(args) == 2
        assert "--baseline" in capsys.readouterr().err
        assert main(args + ["--baseline", str(BASELINE), "--stereo", "cubemap"]) == 0
        assert (tmp_path / "o" / "b" / "disparity.npy").is_file()

    def test_unknown_config_key(self, tmp_path, small_pair, capsys):
        top, bottom, _, _ = small_pair
        write_rgb(tmp_path / "t.png", top)
        write_rgb(tmp_path / "b.png", bottom)
        assert main(["stereo", str(tmp_path / "t.png"), str(tmp_path / "b.png"), "--baseline", "0.3",
                     "--out", str(tmp_path / "o"), "--set", "blocksize=3", "--quiet"]) == 2
        assert "sgbm config: unknown key 'blocksize'" in capsys.readouterr().err


class TestEvalStereoCommand:
    def test_pairs_folder(self, tmp_path, small_pair, capsys):
        top, bottom, depth, disp = small_pair
        root = prepare_pairs_folder(tmp_path / "pairs")
        zeros = np.zeros((H, W, 3), np.float32)
        for i in range(2):
            write_pair(root, i, PairSample(top=top, bottom=bottom, depth=depth, disparity=disp,
                                           valid=depth > 0, visible=depth > 0, normals=zeros, normals_ha=zeros,
                                           meta={"baseline": BASELINE}))
        write_pairs_index(root, 2, W, H, None, {})
        out = tmp_path / "eval"
        assert main(["eval-stereo", str(root), "--stereo", "sgbm", "--out", str(out), "--quiet"]) == 0
        table = capsys.readouterr().out
        assert "| all |" in table and "| low_texture |" in table
        res = json.loads((out / "stereo_eval.json").read_text())
        assert res["summary"]["all"]["images"] == 2 and res["summary"]["all"]["mae"] < 0.5
        assert len(res["per_pair"]) == 2 and (out / "stereo_eval.md").is_file()
        assert "| textured |" in table
        for p in res["per_pair"]:  # low_texture and textured split the pixels: MAE(all) lies between
            maes = [p[s]["mae"] for s in ("low_texture", "textured") if "mae" in p[s]]  # (a subset may be empty)
            assert maes and min(maes) - 1e-9 <= p["all"]["mae"] <= max(maes) + 1e-9
