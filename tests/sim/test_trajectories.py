"""The three pours and the pourer's rigid motion about its lip."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.errors import UserError
from pourgen.sim.trajectories import PourMotion, get_trajectory, tilt_pose, tilt_rate_deg_s


@pytest.mark.parametrize(
    "name, samples",
    [
        ("slow", [(0, 0), (5, 45), (11, 99), (15, 99)]),
        ("fast", [(0, 0), (5, 90), (10, 180), (15, 180)]),
        ("partial", [(0, 0), (2.5, 50), (5, 100), (7, 100), (9, 60), (12, 0), (15, 0)]),
    ],
)
def test_tilt_curves_are_the_authors(name, samples):
    traj = get_trajectory(name)
    for t, deg in samples:
        assert traj.tilt_deg(t) == pytest.approx(deg, abs=1e-9)


@pytest.mark.parametrize("name", ["slow", "fast", "partial"])
def test_rate_is_the_derivative_of_tilt(name):
    traj = get_trajectory(name)
    h = 1e-4
    for t in np.arange(0.05, 15.0, 0.1):
        numeric = (traj.tilt_deg(t + h) - traj.tilt_deg(t - h)) / (2 * h)
        assert tilt_rate_deg_s(traj, t) == pytest.approx(numeric, abs=1e-6)
    assert tilt_rate_deg_s(traj, -1.0) == 0.0 and tilt_rate_deg_s(traj, 20.0) == 0.0


def test_unknown_trajectory_is_a_user_error():
    with pytest.raises(UserError, match="slow"):
        get_trajectory("sideways")


def test_pose_turns_about_the_lip():
    lip = np.array([0.04, 0.0, 0.104])
    pivot = np.array([-0.05, 0.0, 0.2])
    for tilt in (0.0, 30.0, 90.0, 180.0):
        pose = tilt_pose(tilt, lip, pivot)
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3))
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
        assert np.allclose(pose[:3, :3] @ lip + pose[:3, 3], pivot)  # the lip stays put
    up = tilt_pose(0.0, lip, pivot)
    assert np.allclose(up[:3, 3], pivot - lip)  # upright, base centre below the pivot
    side = tilt_pose(90.0, lip, pivot)
    assert np.allclose(side[:3, :3] @ [0, 0, 1], [1, 0, 0])  # opening toward the target (+x)
    flipped = tilt_pose(180.0, lip, pivot)
    base = flipped[:3, 3]
    assert base[2] > pivot[2] and base[0] > pivot[0]  # upside down, over the target side


def test_angular_velocity_moves_points_like_the_poses():
    motion = PourMotion(get_trajectory("partial"), (0.04, 0.0, 0.104), (-0.05, 0.0, 0.2))
    p_body = np.array([-0.03, 0.01, 0.02, 1.0])
    for t in (1.0, 6.0, 8.5):
        h = 1e-5
        a, b = motion.pose(t - h) @ p_body, motion.pose(t + h) @ p_body
        v_numeric = (b - a)[:3] / (2 * h)
        x = (motion.pose(t) @ p_body)[:3]
        v = np.cross(motion.angular_velocity_rad_s(t), x - np.array(motion.pivot_m))
        assert np.allclose(v, v_numeric, atol=1e-6)
    assert motion.tilt_range_deg(15.0) == (0.0, 100.0)
    assert motion.tilt_range_deg(3.0) == pytest.approx((0.0, 60.0))
