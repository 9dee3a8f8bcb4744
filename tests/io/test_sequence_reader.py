import shutil

import numpy as np
import pytest

from io_helpers import HEIGHT, WIDTH, random_image
from omnivo.errors import SequenceError, TrajectoryError
from omnivo.io.calib import Calib
from omnivo.io.images import write_rgb
from omnivo.io.sequence import DEFAULT_FPS, Frame, open_sequence


def assert_error(root, *fragments):
    with pytest.raises(SequenceError) as e:
        open_sequence(root)
    message = str(e.value)
    for fragment in fragments:
        assert fragment in message, message
    return message


class TestOpenSequence:
    def test_contents(self, make_sequence):
        root = make_sequence(n=3, poses=True, depth=True)
        (root / "scene.ply").write_text("ply\n")
        seq = open_sequence(root)
        assert len(seq) == 3 and seq.names == ["000000", "000001", "000002"]
        assert (seq.calib.width, seq.calib.height, seq.calib.baseline) == (WIDTH, HEIGHT, 0.25)
        assert seq.gt_poses.shape == (3, 4, 4) and seq.has_depth
        assert seq.scene_mesh_path == root / "scene.ply"
        frame = seq[-1]
        assert (frame.index, frame.name) == (2, "000002")
        assert frame.top.shape == (HEIGHT, WIDTH, 3) and frame.top.dtype == np.uint8
        assert frame.depth_gt.shape == (HEIGHT, WIDTH) and frame.depth_gt.dtype == np.float32
        assert np.array_equal(frame.pose_gt, seq.gt_poses[2])
        assert [f.index for f in seq] == [0, 1, 2]
        with pytest.raises(IndexError):
            seq[3]

    def test_optional_parts_absent(self, make_sequence):
        seq = open_sequence(make_sequence())
        assert seq.gt_poses is None and not seq.has_depth and seq.scene_mesh_path is None
        assert seq[0].pose_gt is None and seq[0].depth_gt is None

    def test_timestamps_default_to_index_over_default_fps(self, make_sequence):
        seq = open_sequence(make_sequence(n=4))
        assert DEFAULT_FPS == 10.0
        assert np.allclose(seq.timestamps, [0.0, 0.1, 0.2, 0.3]) and seq.fps == DEFAULT_FPS

    def test_timestamps_from_calib_fps(self, make_sequence):
        seq = open_sequence(make_sequence(n=3, calib=Calib(0.2, fps=4.0)))
        assert seq.timestamps.tolist() == [0.0, 0.25, 0.5] and seq.fps == 4.0

    def test_timestamps_file_wins(self, make_sequence):
        root = make_sequence(n=3, calib=Calib(0.2, fps=4.0))
        (root / "timestamps.txt").write_text("# seconds\n10.0\n10.5\n\n11.0\n")
        seq = open_sequence(root)
        assert seq.timestamps.tolist() == [10.0, 10.5, 11.0] and seq[1].timestamp == 10.5

    def test_fps_from_timestamps_file(self, make_sequence):
        seq = open_sequence(make_sequence(n=3, times=True))
        assert seq.fps == pytest.approx(10.0)

    def test_unknown_files_are_ignored(self, make_sequence):
        root = make_sequence(n=2)
        (root / "meta.json").write_text("{}")
        (root / "gt_disparity").mkdir()
        (root / "top" / ".DS_Store").write_text("x")
        (root / "bottom" / "readme.txt").write_text("x")
        assert len(open_sequence(root)) == 2

    def test_grey_and_jpeg_images(self, tmp_path):
        root = tmp_path / "s"
        for sub in ("top", "bottom"):
            (root / sub).mkdir(parents=True)
            write_rgb(root / sub / "a.jpg", np.full((HEIGHT, WIDTH), 77, np.uint8))
        (root / "calib.yaml").write_text("baseline: 0.1\n")
        frame = open_sequence(root)[0]
        assert frame.name == "a" and frame.bottom.shape == (HEIGHT, WIDTH, 3)
        assert np.abs(frame.bottom.astype(int) - 77).max() <= 1

    def test_images_load_lazily(self, make_sequence):
        root = make_sequence(n=2)
        seq = open_sequence(root)
        new = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        write_rgb(root / "top" / "000001.png", new)  # after open, before access
        assert np.array_equal(seq[1].top, new)


class TestFrame:
    def test_loader_runs_once_on_access(self):
        calls = []

        def load():
            calls.append(1)
            return np.ones((2, 4, 3), np.uint8)

        frame = Frame(index=0, name="a", timestamp=0.0, top=load, bottom=np.zeros((2, 4, 3), np.uint8))
        assert calls == [] and frame.depth_gt is None
        assert frame.top.sum() == 24 and frame.top.sum() == 24
        assert calls == [1] and "name='a'" in repr(frame)


class TestSequenceErrors:
    def test_missing_folder(self, tmp_path):
        assert_error(tmp_path / "nope", str(tmp_path / "nope"), "does not exist")

    def test_missing_calib(self, make_sequence):
        root = make_sequence()
        (root / "calib.yaml").unlink()
        assert_error(root, str(root / "calib.yaml"), "missing")

    @pytest.mark.parametrize("sub", ["top", "bottom"])
    def test_missing_image_folder(self, make_sequence, sub):
        root = make_sequence()
        shutil.rmtree(root / sub)
        assert_error(root, str(root / sub), "folder is missing")

    def test_no_images(self, make_sequence):
        root = make_sequence()
        for p in (root / "top").iterdir():
            p.unlink()
        assert_error(root, str(root / "top"), "no images")

    def test_names_differ(self, make_sequence):
        root = make_sequence(n=9)
        for i in range(7):
            (root / "bottom" / f"00000{i}.png").unlink()
        (root / "top" / "000008.png").unlink()
        message = assert_error(root, str(root), "file names differ", "missing in bottom/: 000000.png",
                               "(+2 more)", "missing in top/: 000008.png")
        assert "000005.png" not in message  # only the first few are listed

    def test_sizes_differ_names_both_files(self, make_sequence):
        root = make_sequence(n=3)
        write_rgb(root / "bottom" / "000002.png", random_image(np.random.default_rng(0), HEIGHT * 2, WIDTH * 2))
        assert_error(root, str(root / "bottom" / "000002.png"), str(root / "top" / "000000.png"),
                     f"{WIDTH * 2}x{HEIGHT * 2}", f"{WIDTH}x{HEIGHT}")

    def test_aspect_without_fov(self, tmp_path, make_sequence):
        root = make_sequence(n=2, calib=Calib(0.2, fov_deg=(-180, 180, -90, 0)))
        assert open_sequence(root).calib.fov_deg == (-180.0, 180.0, -90.0, 0.0)
        (root / "calib.yaml").write_text("baseline: 0.2\n")
        for sub in ("top", "bottom"):
            write_rgb(root / sub / "000000.png", random_image(np.random.default_rng(0), HEIGHT, WIDTH + 1))
            write_rgb(root / sub / "000001.png", random_image(np.random.default_rng(0), HEIGHT, WIDTH + 1))
        assert_error(root, str(root / "top" / "000000.png"), "not 2:1", "fov_deg")

    @pytest.mark.parametrize("cut", [True, False])
    def test_unreadable_image_raises_on_load(self, make_sequence, cut):
        root = make_sequence(n=2)
        path = root / "top" / "000001.png"
        data = path.read_bytes()
        path.write_bytes(data[: len(data) - 20] if cut else data[:33] + bytes(len(data) - 33 - 12) + data[-12:])
        seq = open_sequence(root)  # headers are intact: open succeeds
        assert seq[0].top.shape == (HEIGHT, WIDTH, 3)
        with pytest.raises(SequenceError, match="truncated" if cut else "corrupt") as e:
            seq[1].top
        assert str(path) in str(e.value)

    def test_broken_header_raises_on_open(self, make_sequence):
        root = make_sequence(n=2)
        path = root / "bottom" / "000001.png"
        path.write_bytes(b"garbage")
        assert_error(root, str(path), "not a PNG or JPEG")

    @pytest.mark.parametrize("count", [2, 4])
    def test_wrong_timestamp_count(self, make_sequence, count):
        root = make_sequence(n=3)
        (root / "timestamps.txt").write_text("".join(f"{i}\n" for i in range(count)))
        assert_error(root, str(root / "timestamps.txt"), f"expected 3 timestamps (one per frame), got {count}")

    def test_non_monotonic_timestamps(self, make_sequence):
        root = make_sequence(n=3)
        (root / "timestamps.txt").write_text("0.0\n0.2\n0.1\n")
        assert_error(root, str(root / "timestamps.txt"), "line 3", "not after the previous one")

    def test_bad_timestamp_text(self, make_sequence):
        root = make_sequence(n=3)
        (root / "timestamps.txt").write_text("0.0\nsoon\n0.1\n")
        assert_error(root, str(root / "timestamps.txt"), "line 2", "not a time")

    def test_wrong_pose_count(self, make_sequence):
        root = make_sequence(n=3, poses=True)
        path = root / "groundtruth.tum"
        path.write_text("".join(path.read_text().splitlines(keepends=True)[:2]))
        assert_error(root, str(path), "expected 3 poses (one per frame), got 2")

    def test_pose_times_must_match_frames(self, make_sequence):
        root = make_sequence(n=3, poses=True, times=True)
        (root / "timestamps.txt").write_text("1.5\n1.6\n1.75\n")
        assert_error(root, str(root / "groundtruth.tum"), "pose 3", "frame 000002", "timestamps.txt")

    def test_malformed_groundtruth_line(self, make_sequence):
        root = make_sequence(n=3, poses=True)
        path = root / "groundtruth.tum"
        path.write_text(path.read_text() + "1 2 3\n")
        with pytest.raises(TrajectoryError, match=f"{path}: line 4: a tum line needs 8 values, got 3"):
            open_sequence(root)

    def test_depth_missing_for_a_frame(self, make_sequence):
        root = make_sequence(n=3, depth=True)
        (root / "depth" / "000001.npy").unlink()
        assert_error(root, str(root / "depth"), "000001.npy")

    def test_depth_wrong_shape_raises_on_load(self, make_sequence):
        root = make_sequence(n=2, depth=True)
        path = root / "depth" / "000001.npy"
        np.save(path, np.ones((HEIGHT, WIDTH + 1), np.float32))
        seq = open_sequence(root)
        assert seq[0].depth_gt.shape == (HEIGHT, WIDTH)
        with pytest.raises(SequenceError, match=r"shape \(8, 17\), expected \(8, 16\)") as e:
            seq[1].depth_gt
        assert str(path) in str(e.value)

    def test_depth_not_float(self, make_sequence):
        root = make_sequence(n=1, depth=True)
        np.save(root / "depth" / "000000.npy", np.ones((HEIGHT, WIDTH), np.uint16))
        with pytest.raises(SequenceError, match="must be float"):
            open_sequence(root)[0].depth_gt

    def test_depth_unreadable(self, make_sequence):
        root = make_sequence(n=1, depth=True)
        path = root / "depth" / "000000.npy"
        path.write_bytes(b"not numpy")
        with pytest.raises(SequenceError, match="cannot read depth") as e:
            open_sequence(root)[0].depth_gt
        assert str(path) in str(e.value)


class TestMasks:
    def test_absent_masks_are_all_valid(self, make_sequence):
        seq = open_sequence(make_sequence(n=1))
        assert not seq.has_masks
        assert seq.masks["top"].shape == (HEIGHT, WIDTH) and seq.masks["top"].all() and seq.masks["bottom"].all()

    def test_written_masks_read_back(self, make_sequence):
        root = make_sequence(n=1)
        valid = np.ones((HEIGHT, WIDTH), dtype=bool)
        valid[:2] = False
        write_rgb(root / "mask_bottom.png", np.where(valid, 7, 0).astype(np.uint8))  # any non-zero is valid
        seq = open_sequence(root)
        assert seq.has_masks and seq.masks["top"].all()
        np.testing.assert_array_equal(seq.masks["bottom"], valid)

    def test_wrong_size(self, make_sequence):
        root = make_sequence(n=1)
        write_rgb(root / "mask_top.png", np.zeros((HEIGHT, WIDTH + 2), dtype=np.uint8))
        assert_error(root, "mask_top.png", f"mask is {WIDTH + 2}x{HEIGHT}", f"images are {WIDTH}x{HEIGHT}")

    def test_colour_mask(self, make_sequence):
        root = make_sequence(n=1)
        write_rgb(root / "mask_top.png", np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8))
        assert_error(root, "mask_top.png", "3-channel", "8-bit grey")
