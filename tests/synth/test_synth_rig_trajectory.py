import numpy as np
import open3d as o3d
import pytest
from scipy.spatial.transform import Rotation

from omnivo.synth.rig import Rig, RigConfig, inside_solid, sample_rig, segment_clearance
from omnivo.synth.trajectory import TrajectoryConfig, plan_trajectory

from synth_helpers import box_room, scene


def dense_clearance(s, a, b, n=200) -> float:
    pts = np.linspace(a, b, n).astype(np.float32)
    return float(s.raycaster().compute_distance(o3d.core.Tensor(pts)).numpy().min())


class TestRig:
    def test_top_center_is_up_the_rig_y_axis(self):
        R = Rotation.from_euler("YXZ", [30, 20, -10], degrees=True).as_matrix()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, (1.0, -1.0, 2.0)
        rig = Rig(T, 0.3)
        np.testing.assert_allclose(rig.top_center, T[:3, 3] + R @ np.array([0, -0.3, 0]))
        assert np.linalg.norm(rig.top_center - rig.bottom_center) == pytest.approx(0.3)

    def test_non_ideal_top_camera(self):
        """p_bottom = R_bottom_top · p_top + t_bottom_top, so T_world_top = T_world_cam · [R | t]."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.from_euler("YXZ", [30, 20, -10], degrees=True).as_matrix(), (1.0, -1.0, 2.0)
        R_bt = Rotation.from_euler("xyz", [1.0, -2.0, 0.5], degrees=True).as_matrix()
        t_bt = np.array([0.01, -0.2995, 0.0])
        rig = Rig(T, 0.3, R_bt, t_bt)
        T_bottom_top = np.eye(4)
        T_bottom_top[:3, :3], T_bottom_top[:3, 3] = R_bt, t_bt
        np.testing.assert_allclose(rig.T_world_top, T @ T_bottom_top, atol=1e-15)
        p_top = np.array([0.3, -0.2, 1.5, 1.0])
        np.testing.assert_allclose(rig.T_world_top @ p_top, T @ np.r_[R_bt @ p_top[:3] + t_bt, 1.0], atol=1e-14)
        ideal = Rig(T, 0.3)
        np.testing.assert_allclose(ideal.T_world_top[:3, :3], T[:3, :3])

    @pytest.mark.parametrize("kind", ["indoor", "outdoor", "chaotic"])
    def test_sampled_rigs_follow_the_paper(self, kind):
        s, cfg = scene(kind), RigConfig()
        rng = np.random.default_rng(4)
        for _ in range(5):
            rig = sample_rig(s, rng, cfg)
            assert rig is not None
            assert cfg.baseline[0] <= rig.baseline <= cfg.baseline[1]
            yaw, pitch, roll = Rotation.from_matrix(rig.T_world_cam[:3, :3]).as_euler("YXZ", degrees=True)
            assert abs(pitch) <= 45 + 1e-6 and abs(roll) <= 45 + 1e-6
            assert dense_clearance(s, rig.bottom_center, rig.top_center) >= cfg.capsule_radius
            assert not inside_solid(s, rig.bottom_center) and not inside_solid(s, rig.top_center)

    def test_segment_clearance_is_a_lower_bound(self):
        s = scene("indoor")
        rng = np.random.default_rng(0)
        for _ in range(10):
            a = s.sample_free_point(rng)
            b = a + rng.normal(size=3) * 0.4
            assert segment_clearance(s, a, b, 0.2) <= dense_clearance(s, a, b) + 1e-6

    def test_inside_solid(self):
        room = box_room()
        assert not inside_solid(room, np.zeros(3))
        s = scene("outdoor")
        assert inside_solid(s, np.array([0.0, 0.3, 0.0]))  # inside the ground slab


@pytest.fixture(scope="module")
def planned():
    s = scene("indoor", 2)
    cfg = TrajectoryConfig()
    for seed in range(10):
        traj = plan_trajectory(s, np.random.default_rng(seed), 30, 0.2, cfg)
        if traj is not None:
            return s, cfg, traj
    pytest.fail("no trajectory in 10 tries")


class TestTrajectory:
    def test_collision_free_at_every_frame(self, planned):
        s, cfg, traj = planned
        for T in traj.poses:
            rig = Rig(T, 0.2)
            assert dense_clearance(s, rig.bottom_center, rig.top_center) >= cfg.clearance

    def test_speed_and_yaw_rate_limits(self, planned):
        _, cfg, traj = planned
        dt = 1.0 / cfg.fps
        np.testing.assert_allclose(np.diff(traj.timestamps), dt)
        speed = np.linalg.norm(np.diff(traj.poses[:, [0, 2], 3], axis=0), axis=1) / dt
        assert cfg.min_speed - 1e-6 <= speed.min() and speed.max() <= cfg.max_speed + 1e-6
        ypr = Rotation.from_matrix(traj.poses[:, :3, :3]).as_euler("YXZ", degrees=True)
        yaw_rate = np.abs(np.diff(np.unwrap(np.radians(ypr[:, 0])))) / dt
        assert np.degrees(yaw_rate.max()) <= cfg.max_yaw_rate_deg + 1e-6
        assert np.abs(ypr[:, 1:]).max() <= cfg.wobble_deg + 1e-6

    def test_smooth(self, planned):
        _, cfg, traj = planned
        dt = 1.0 / cfg.fps
        v = np.diff(traj.poses[:, [0, 2], 3], axis=0) / dt
        accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / dt
        w_max = np.radians(cfg.max_yaw_rate_deg)
        assert accel.max() <= cfg.max_accel + cfg.max_speed * w_max + 1e-6  # tangential + centripetal

    def test_deterministic(self):
        s = scene("indoor", 2)
        a = plan_trajectory(s, np.random.default_rng(3), 10, 0.2)
        b = plan_trajectory(s, np.random.default_rng(3), 10, 0.2)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a.poses, b.poses)
