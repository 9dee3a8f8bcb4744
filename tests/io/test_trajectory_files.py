"""omnivo.io.trajectory_files: TUM / KITTI / EuRoC files into evo trajectories, format detection, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from scipy.spatial.transform import Rotation

from omnivo.errors import InputError
from omnivo.io.trajectory import write_kitti, write_tum
from omnivo.io.trajectory_files import detect_format, load_trajectory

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
        with pytest.raises(InputError, match="poses.kitti.*extension .kitti says kitti.*looks like tum"):
            load_trajectory(path)
        assert load_trajectory(path, "tum").num_poses == 2  # an explicit format wins

    def test_explicit_format_must_fit(self, tmp_path):
        with pytest.raises(InputError, match=r"a.txt line 1: a kitti line needs 12 values, got 8"):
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
        with pytest.raises(InputError, match=f"bad.txt.*{message}"):
            load_trajectory(write(tmp_path, "bad.txt", text))

    def test_missing_file_and_folder(self, tmp_path):
        with pytest.raises(InputError, match="nope.tum does not exist"):
            load_trajectory(tmp_path / "nope.tum")
        with pytest.raises(InputError, match="is not a file"):
            load_trajectory(tmp_path)

    def test_binary_file(self, tmp_path):
        path = tmp_path / "image.png"
        path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
        with pytest.raises(InputError, match="image.png is not a text trajectory file"):
            load_trajectory(path)
