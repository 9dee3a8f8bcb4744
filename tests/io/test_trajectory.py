import math

import numpy as np
import pytest

from io_helpers import random_poses
from omnivo.errors import SequenceError
from omnivo.io.trajectory import read_kitti, read_tum, write_kitti, write_tum


@pytest.fixture
def rng():
    return np.random.default_rng(2)


class TestTum:
    def test_round_trip(self, tmp_path, rng):
        stamps = np.sort(rng.uniform(1.3e9, 1.3e9 + 100, 50))
        poses = random_poses(rng, 50)
        write_tum(tmp_path / "t.tum", stamps, poses)
        t2, p2 = read_tum(tmp_path / "t.tum")
        assert np.array_equal(t2, stamps)
        assert np.abs(p2 - poses).max() < 1e-9

    def test_known_line(self, tmp_path):
        s = math.sqrt(0.5)
        (tmp_path / "t.tum").write_text(f"# timestamp tx ty tz qx qy qz qw\n\n  0.5 1 2 3 0 0 {s} {s}\n\n")
        t, p = read_tum(tmp_path / "t.tum")
        assert t.tolist() == [0.5]
        rot_z_90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
        assert np.allclose(p[0, :3, :3], rot_z_90, atol=1e-12)
        assert p[0, :3, 3].tolist() == [1, 2, 3] and p[0, 3].tolist() == [0, 0, 0, 1]

    def test_unnormalised_quaternion_is_normalised(self, tmp_path):
        (tmp_path / "t.tum").write_text("0 0 0 0 0 0 0 2\n")
        assert np.allclose(read_tum(tmp_path / "t.tum")[1][0], np.eye(4))

    def test_written_quaternion_has_positive_w(self, tmp_path, rng):
        write_tum(tmp_path / "t.tum", np.arange(20.0), random_poses(rng, 20))
        qw = [float(line.split()[7]) for line in (tmp_path / "t.tum").read_text().splitlines()]
        assert min(qw) >= 0

    @pytest.mark.parametrize(
        "line, problem",
        [("0 1 2 3 0 0 0", "expected 8 numbers"), ("0 1 2 x 0 0 0 1", "not a list of numbers"),
         ("0 1 2 3 0 0 0 0", "zero quaternion"), ("0 1 nan 3 0 0 0 1", "non-finite")],
    )
    def test_malformed_line_names_file_and_line(self, tmp_path, line, problem):
        path = tmp_path / "t.tum"
        path.write_text("# header\n0 0 0 0 0 0 0 1\n" + line + "\n")
        with pytest.raises(SequenceError, match=problem) as e:
            read_tum(path)
        assert f"{path}: line 3" in str(e.value)

    def test_missing_file(self, tmp_path):
        with pytest.raises(SequenceError, match="missing"):
            read_tum(tmp_path / "none.tum")

    def test_empty_file(self, tmp_path):
        (tmp_path / "t.tum").write_text("# nothing\n")
        t, p = read_tum(tmp_path / "t.tum")
        assert t.shape == (0,) and p.shape == (0, 4, 4)


class TestKitti:
    def test_twelve_numbers_per_line(self, tmp_path, rng):
        poses = random_poses(rng, 4)
        write_kitti(tmp_path / "k.txt", poses)
        lines = (tmp_path / "k.txt").read_text().splitlines()
        assert len(lines) == 4
        for line, pose in zip(lines, poses):
            assert [float(x) for x in line.split()] == pose[:3].reshape(-1).tolist()

    def test_round_trip(self, tmp_path, rng):
        poses = random_poses(rng, 5)
        write_kitti(tmp_path / "k.txt", poses)
        assert np.array_equal(read_kitti(tmp_path / "k.txt"), poses)

    def test_malformed_line(self, tmp_path):
        path = tmp_path / "k.txt"
        path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 2 3\n")
        with pytest.raises(SequenceError, match="line 2: expected 12 numbers"):
            read_kitti(path)
