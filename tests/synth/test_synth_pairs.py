import json

import cv2
import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.io.images import read_rgb
from omnivo.io.pairs import MASK_VALID, MASK_VISIBLE, PairSample, open_pairs, prepare_pairs_folder, write_pair
from omnivo.synth.pairs import PairsConfig, generate_pairs
from omnivo.synth.render import RenderConfig

from synth_helpers import small

CFG = PairsConfig(count=3, layout="mixed", seed=11, pairs_per_scene=2, render=small(32))


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("pairs") / "a"
    generate_pairs(root, CFG)
    return root


class TestGeneratePairs:
    @pytest.mark.slow  # renders the folder again with several worker processes
    def test_same_seed_identical_files_any_worker_count(self, folder, tmp_path):
        generate_pairs(tmp_path / "b", CFG, workers=2)
        assert _files(folder) == _files(tmp_path / "b")

    def test_other_seed_differs(self, folder, tmp_path):
        generate_pairs(tmp_path / "c", PairsConfig(**{**CFG.__dict__, "seed": 12}))
        assert _files(folder)["bottom/000000.png"] != _files(tmp_path / "c")["bottom/000000.png"]

    def test_folder_contents(self, folder):
        pairs = open_pairs(folder)
        assert len(pairs) == 3 and pairs.names == ["000000", "000001", "000002"]
        assert pairs.info["width"] == 32 and pairs.info["height"] == 16 and pairs.fov_deg is None
        s = pairs.read(1)
        assert s.top.shape == s.bottom.shape == (16, 32, 3) and s.top.dtype == np.uint8
        assert s.depth.dtype == s.disparity.dtype == np.float32
        assert s.normals.shape == s.normals_ha.shape == (16, 32, 3)
        assert np.array_equal(s.valid, s.depth > 0) and np.all(s.visible <= s.valid)
        n = np.linalg.norm(s.normals[s.valid], axis=-1)
        np.testing.assert_allclose(n, 1.0, atol=2e-3)  # stored as float16
        assert 0.05 <= s.meta["baseline"] <= 0.5 and np.asarray(s.meta["T_world_cam"]).shape == (4, 4)
        assert s.meta["seed"] == 11 and s.meta["scene_kind"] in ("indoor", "outdoor", "chaotic")

    def test_read_selected_fields(self, folder):
        s = open_pairs(folder).read(0, ("bottom", "depth"))
        assert s.bottom is not None and s.depth is not None and s.top is None and s.normals is None
        with pytest.raises(InputError, match="unknown pair field"):
            open_pairs(folder).read(0, ("colour",))

    def test_refuses_non_empty_folder(self, folder, tmp_path):
        with pytest.raises(InputError, match="not empty"):
            generate_pairs(folder, CFG)
        other = tmp_path / "other"
        other.mkdir()
        (other / "x.txt").write_text("keep")
        with pytest.raises(InputError, match="not a pairs folder"):
            prepare_pairs_folder(other, overwrite=True)

    @pytest.mark.parametrize("change, message", [({"count": 0}, "--count"), ({"layout": "moon"}, "--layout"),
                                                 ({"render": RenderConfig(width=30, height=20)}, "--size")])
    def test_bad_settings(self, tmp_path, change, message):
        with pytest.raises(InputError, match=message):
            generate_pairs(tmp_path / "x", PairsConfig(**{**CFG.__dict__, **change}))


def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    h, w = 8, 16
    depth = rng.uniform(0.5, 5, (h, w)).astype(np.float32)
    depth[0] = 0
    n = rng.normal(size=(h, w, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    s = PairSample(top=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                   bottom=rng.integers(0, 256, (h, w, 3), dtype=np.uint8), depth=depth,
                   disparity=rng.uniform(0, 3, (h, w)).astype(np.float32), valid=depth > 0,
                   visible=(depth > 0) & (rng.random((h, w)) > 0.3), normals=n.astype(np.float32),
                   normals_ha=n.astype(np.float32), meta={"baseline": 0.2, "T_world_cam": np.eye(4).tolist()})
    root = prepare_pairs_folder(tmp_path / "p")
    write_pair(root, 0, s)
    (root / "pairs.json").write_text(json.dumps({"format": "omnivo-pairs", "version": 1, "count": 1, "width": w,
                                                 "height": h, "fov_deg": None, "generator": {}}))
    back = open_pairs(root).read(0)
    for f in ("top", "bottom", "depth", "disparity", "valid", "visible"):
        np.testing.assert_array_equal(getattr(back, f), getattr(s, f))
    np.testing.assert_allclose(back.normals, s.normals, atol=1e-3)
    assert back.meta == s.meta
    mask = cv2.imread(str(root / "mask" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert set(np.unique(mask)) <= {0, MASK_VALID, MASK_VALID | MASK_VISIBLE}
    assert read_rgb(root / "top" / "000000.png").shape == (h, w, 3)
