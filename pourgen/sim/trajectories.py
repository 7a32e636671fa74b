"""The pourer's motion: tilt against time (the authors' three pours) and the rigid pose it gives.

The tilt curves are the data in :data:`pourgen.variants.TRAJECTORIES` (slow, fast,
partial). The pourer turns about the horizontal y axis through its lip's outer edge on
the side facing the target (+x): a positive tilt tips the opening toward +x and down.
Poses are 4x4 body -> world matrices, metres; angular velocity in rad/s (world frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pourgen.errors import UserError
from pourgen.variants import TRAJECTORIES, Trajectory


def get_trajectory(name: str) -> Trajectory:
    """The named pour (slow, fast, partial); a UserError for any other name."""
    try:
        return TRAJECTORIES[name]
    except KeyError:
        raise UserError(f"unknown trajectory {name!r}: one of {', '.join(TRAJECTORIES)}") from None


def tilt_rate_deg_s(traj: Trajectory, t_s: float) -> float:
    """d tilt / dt (deg/s) at t_s, the rate of the phase that starts at or before t_s."""
    peak = min(traj.rate_deg_s * traj.rise_s, traj.max_deg)
    if t_s < 0.0:
        return 0.0
    if t_s < traj.rise_s:
        return traj.rate_deg_s if traj.rate_deg_s * t_s < traj.max_deg else 0.0
    if traj.return_rate_deg_s <= 0.0 or t_s < traj.hold_until_s:
        return 0.0
    back = peak - traj.return_rate_deg_s * (t_s - traj.hold_until_s)
    return -traj.return_rate_deg_s if back > 0.0 else 0.0


def rotation_y(angle_rad: float) -> np.ndarray:
    """3x3 rotation about +y: (0, 0, 1) goes to (sin a, 0, cos a)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def tilt_pose(tilt_deg: float, lip_body_m: np.ndarray, pivot_world_m: np.ndarray) -> np.ndarray:
    """Body -> world 4x4 of a container tilted by tilt_deg about the y axis through its lip.

    lip_body_m: (3,) the lip point in the body frame; pivot_world_m: (3,) where it sits.
    At tilt 0 the container stands upright with its lip at the pivot.
    """
    rot = rotation_y(np.radians(tilt_deg))
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = np.asarray(pivot_world_m, dtype=np.float64) - rot @ np.asarray(lip_body_m, dtype=np.float64)
    return pose


@dataclass(frozen=True)
class PourMotion:
    """A pourer following a trajectory about a fixed pivot.

    lip_body_m: (3,) pivot point in the pourer's body frame; pivot_m: (3,) in the world.
    """

    trajectory: Trajectory
    lip_body_m: tuple[float, float, float]
    pivot_m: tuple[float, float, float]

    def tilt_deg(self, t_s: float) -> float:
        return self.trajectory.tilt_deg(t_s)

    def pose(self, t_s: float) -> np.ndarray:
        """(4, 4) body -> world at time t_s."""
        return tilt_pose(self.tilt_deg(t_s), np.array(self.lip_body_m), np.array(self.pivot_m))

    def angular_velocity_rad_s(self, t_s: float) -> np.ndarray:
        """(3,) world-frame angular velocity at t_s; the pivot is the fixed point."""
        return np.array([0.0, np.radians(tilt_rate_deg_s(self.trajectory, t_s)), 0.0])

    def tilt_range_deg(self, duration_s: float) -> tuple[float, float]:
        """Smallest and largest tilt reached in [0, duration_s]."""
        traj = self.trajectory
        corners = [traj.rise_s, traj.hold_until_s]  # where the piecewise-linear tilt turns
        t = np.concatenate([np.linspace(0.0, duration_s, int(duration_s * 100) + 2), corners])
        tilts = [self.tilt_deg(float(x)) for x in t[t <= duration_s]]
        return min(tilts), max(tilts)
