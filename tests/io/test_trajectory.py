"""omnivo.io.trajectory: TUM / KITTI / EuRoC readers and writers, one policy, the evo adapter, format detection."""

import math
from pathlib import Path

import numpy as np
import pytest
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from scipy.spatial.transform import Rotation

from io_helpers import random_poses
from omnivo.errors import InputError, TrajectoryError
from omnivo.io.trajectory import detect_format, load_trajectory, read_kitti, read_tum, write_kitti, write_tum

FR1_GT = Path("../shared/data/trajectories/freiburg1_xyz-groundtruth.txt")
# Two poses: identity at the origin, then 90° about z at (1, 2, 3).
TIMES = np.array([1.5, 1.75])
XYZ = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
Q_XYZW = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]])
R_90Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def expected_poses():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, :3] = R_90Z
    T[:, :3, 3] = XYZ
    return T


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def tum_text(sep=" "):
    rows = [[t, *p, *q] for t, p, q in zip(TIMES, XYZ, Q_XYZW)]
    return "# timestamp tx ty tz qx qy qz qw\n" + "".join(sep.join(repr(float(v)) for v in r) + "\n" for r in rows)


def kitti_text():
    return "".join(" ".join(repr(float(v)) for v in T[:3].reshape(-1)) + "\n" for T in expected_poses())


def euroc_text():
    header = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z [],v_x\n"
    rows = [[int(t * 1e9), *p, q[3], *q[:3], 0.0] for t, p, q in zip(TIMES, XYZ, Q_XYZW)]
    return header + "".join(", ".join(str(v) for v in r) + "\n" for r in rows)


class TestLoadTrajectory:
    def test_tum(self, tmp_path):
        traj = load_trajectory(write(tmp_path, "est.txt", tum_text()))
        assert isinstance(traj, PoseTrajectory3D) and traj.name.endswith("est.txt")
        np.testing.assert_array_equal(traj.timestamps, TIMES)
        np.testing.assert_allclose(np.array(traj.poses_se3), expected_poses(), atol=1e-12)

    def test_tum_with_tabs_blank_lines_and_trailing_spaces(self, tmp_path):
        text = tum_text(sep="\t  ").replace("\n", "  \n\n")
        traj = load_trajectory(write(tmp_path, "est.tum", text))
        np.testing.assert_allclose(np.array(traj.poses_se3), expected_poses(), atol=1e-12)

    def test_kitti_has_no_timestamps(self, tmp_path):
        traj = load_trajectory(write(tmp_path, "poses.txt", kitti_text()))
        assert type(traj) is PosePath3D
        np.testing.assert_allclose(np.array(traj.poses_se3), expected_poses(), atol=1e-12)

    def test_euroc_nanoseconds_and_wxyz(self, tmp_path):
        traj = load_trajectory(write(tmp_path, "data.csv", euroc_text()))
        assert isinstance(traj, PoseTrajectory3D)
        np.testing.assert_allclose(traj.timestamps, TIMES, rtol=1e-12)
        np.testing.assert_allclose(np.array(traj.poses_se3), expected_poses(), atol=1e-12)

    def test_our_writers_round_trip(self, tmp_path):
        rng = np.random.default_rng(3)
        T = np.tile(np.eye(4), (5, 1, 1))
        T[:, :3, :3] = Rotation.random(5, random_state=rng).as_matrix()
        T[:, :3, 3] = rng.normal(size=(5, 3))
        write_tum(tmp_path / "a.tum", np.arange(5) * 0.1, T)
        write_kitti(tmp_path / "a.kitti", T)
        for name in ("a.tum", "a.kitti"):
            np.testing.assert_allclose(np.array(load_trajectory(tmp_path / name).poses_se3), T, atol=1e-12)

    @pytest.mark.skipif(not FR1_GT.is_file(), reason="shared TUM trajectories absent")
    def test_real_tum_file(self):
        traj = load_trajectory(FR1_GT, "tum")
        lines = [ln for ln in FR1_GT.read_text().splitlines() if ln and not ln.startswith("#")]
        assert traj.num_poses == len(lines)
        assert traj.timestamps[0] == float(lines[0].split()[0])


class TestDetectFormat:
    @pytest.mark.parametrize(
        "name, text, fmt",
        [("a.txt", tum_text(), "tum"), ("a.txt", kitti_text(), "kitti"), ("a.txt", euroc_text(), "euroc"),
         ("a.tum", tum_text(), "tum"), ("a.kitti", kitti_text(), "kitti"), ("a.csv", euroc_text(), "euroc")],
    )
    def test_by_content(self, tmp_path, name, text, fmt):
        assert detect_format(write(tmp_path, name, text)) == fmt

    def test_extension_contradicting_content(self, tmp_path):
        path = write(tmp_path, "poses.kitti", tum_text())
        message = "poses.kitti: the extension .kitti says kitti but the content looks like tum"
        with pytest.raises(TrajectoryError, match=message):
            load_trajectory(path)
        assert load_trajectory(path, "tum").num_poses == 2  # an explicit format wins

    def test_explicit_format_must_fit(self, tmp_path):
        with pytest.raises(TrajectoryError, match=r"a.txt: line 1: a kitti line needs 12 values, got 8"):
            load_trajectory(write(tmp_path, "a.txt", tum_text().split("\n", 1)[1]), "kitti")
        with pytest.raises(InputError, match="unknown trajectory format 'g2o'"):
            load_trajectory(write(tmp_path, "b.txt", tum_text()), "g2o")


class TestBadFiles:
    @pytest.mark.parametrize(
        "text, message",
        [
            ("", "has no poses"),
            ("# only a comment\n\n", "has no poses"),
            ("1 2 3\n", "line 1: cannot tell the trajectory format"),
            (tum_text() + "2.0 1 2 3 0 0 0\n", "line 4: a tum line needs 8 values, got 7"),
            (tum_text() + "2.0 1 2 x 0 0 0 1\n", "line 4: not a number"),
            (tum_text() + "2.0 1 2 nan 0 0 0 1\n", "line 4: value is not finite"),
            (tum_text() + "2.0 1 2 3 0 0 0 0\n", "line 4: quaternion is not unit length"),
            (tum_text() + "1.75 1 2 3 0 0 0 1\n", "line 4: timestamp does not increase"),
            ("0 0 0 0 0 0 0 0 0 0 0 0\n", "line 1: rotation is not orthonormal"),
            ("-1 0 0 0 0 1 0 0 0 0 1 0\n", "line 1: rotation is a reflection"),
        ],
    )
    def test_message_names_file_and_line(self, tmp_path, text, message):
        with pytest.raises(TrajectoryError, match=f"bad.txt.*{message}"):
            load_trajectory(write(tmp_path, "bad.txt", text))

    def test_missing_file_and_folder(self, tmp_path):
        with pytest.raises(TrajectoryError, match="trajectory file .*nope.tum does not exist"):
            load_trajectory(tmp_path / "nope.tum")
        with pytest.raises(TrajectoryError, match="is not a file"):
            load_trajectory(tmp_path)

    def test_binary_file(self, tmp_path):
        path = tmp_path / "image.png"
        path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
        with pytest.raises(TrajectoryError, match="image.png is not a text trajectory file"):
            load_trajectory(path)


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

    def test_nearly_unit_quaternion_is_normalised(self, tmp_path):
        (tmp_path / "t.tum").write_text("0 0 0 0 0 0 0 1.005\n")
        assert np.abs(read_tum(tmp_path / "t.tum")[1][0] - np.eye(4)).max() < 1e-15

    def test_written_quaternion_has_positive_w(self, tmp_path, rng):
        write_tum(tmp_path / "t.tum", np.arange(20.0), random_poses(rng, 20))
        qw = [float(line.split()[7]) for line in (tmp_path / "t.tum").read_text().splitlines()]
        assert min(qw) >= 0

    @pytest.mark.parametrize(
        "line, problem",
        [("1 1 2 3 0 0 0", "a tum line needs 8 values, got 7"), ("1 1 2 x 0 0 0 1", "not a number"),
         ("1 1 2 3 0 0 0 0", "quaternion is not unit length"), ("1 1 2 3 0 0 0 2", "quaternion is not unit length"),
         ("1 1 nan 3 0 0 0 1", "value is not finite"), ("0 1 2 3 0 0 0 1", "timestamp does not increase"),
         ("-1 1 2 3 0 0 0 1", "timestamp does not increase")],
    )
    def test_malformed_line_names_file_and_line(self, tmp_path, line, problem):
        path = tmp_path / "t.tum"
        path.write_text("# header\n0 0 0 0 0 0 0 1\n" + line + "\n")
        with pytest.raises(TrajectoryError, match=problem) as e:
            read_tum(path)
        assert f"{path}: line 3" in str(e.value)

    def test_missing_file(self, tmp_path):
        with pytest.raises(TrajectoryError, match="trajectory file .*none.tum does not exist"):
            read_tum(tmp_path / "none.tum")

    def test_empty_file(self, tmp_path):
        (tmp_path / "t.tum").write_text("# nothing\n")
        with pytest.raises(TrajectoryError, match="trajectory file .*t.tum has no poses"):
            read_tum(tmp_path / "t.tum")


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
        with pytest.raises(TrajectoryError, match="k.txt: line 2: a kitti line needs 12 values, got 3"):
            read_kitti(path)


class TestOnePolicy:
    """The own readers and the evo adapter refuse the same files with the same message."""

    @pytest.mark.parametrize(
        "line, problem",
        [("2.0 1 2 3 0 0 0 2", "quaternion is not unit length"), ("1.5 1 2 3 0 0 0 1", "timestamp does not increase")],
    )
    def test_read_tum_and_load_trajectory_agree(self, tmp_path, line, problem):
        path = write(tmp_path, "bad.tum", tum_text() + line + "\n")
        for reader in (read_tum, load_trajectory):
            with pytest.raises(TrajectoryError, match=f"bad.tum: line 4: {problem}"):
                reader(path)

    def test_evo_poses_equal_our_poses(self, tmp_path):
        path = write(tmp_path, "a.tum", tum_text())
        np.testing.assert_allclose(np.array(load_trajectory(path).poses_se3), read_tum(path)[1], atol=1e-15)
