"""Pinhole cameras: intrinsics, OpenGL projection and look-at poses (z-up world, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NEAR_M = 0.01
FAR_M = 50.0


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with square pixels and the principal point at the image centre.

    ``pose`` is the 4x4 camera -> world transform in the OpenGL convention (the camera
    looks down its -z axis, y up, x right).
    """

    width: int
    height: int
    hfov_deg: float
    pose: np.ndarray  # (4, 4) float64, camera -> world

    @property
    def fx(self) -> float:
        """Focal length in pixels."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def vfov_rad(self) -> float:
        return 2.0 * math.atan(0.5 * self.height / self.fx)

    def intrinsics(self) -> dict:
        """fx, fy, cx, cy and K (3x3) in OpenCV pixel coordinates (x right, y down, pixel
        centres at integer coordinates, so the image centre is ((W-1)/2, (H-1)/2))."""
        f = self.fx
        cx, cy = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        return {"fx": f, "fy": f, "cx": cx, "cy": cy, "K": [[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]],
                "hfov_deg": self.hfov_deg,
                "convention": "OpenCV pixels: x right, y down, pixel centres at integer coordinates; K maps "
                              "camera coordinates x right, y down, z forward, i.e. the OpenGL camera frame "
                              "of camera_poses times diag(1, -1, -1)"}

    def view(self) -> np.ndarray:
        """(4, 4) world -> camera transform."""
        return rigid_inverse(self.pose)

    def projection(self) -> np.ndarray:
        """(4, 4) OpenGL projection (camera frame -> clip space), symmetric frustum."""
        t = math.tan(math.radians(self.hfov_deg) / 2.0)
        aspect = self.width / self.height
        n, f = NEAR_M, FAR_M
        p = np.zeros((4, 4))
        p[0, 0] = 1.0 / t
        p[1, 1] = aspect / t
        p[2, 2] = -(f + n) / (f - n)
        p[2, 3] = -2.0 * f * n / (f - n)
        p[3, 2] = -1.0
        return p


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    r, t = m[:3, :3], m[:3, 3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t
    return out


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(4, 4) camera -> world pose of a camera at ``eye`` looking at ``target`` (OpenGL axes,
    world z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    up = np.array([0.0, 0.0, 1.0])
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up: any horizontal right
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, true_up, back, eye
    return pose


def orbit_pose(target: np.ndarray, azimuth_deg: float, pitch_deg: float, distance_m: float) -> np.ndarray:
    """Camera pose on a sphere around ``target``: azimuth about world z from +x, pitch above
    the table plane, looking at ``target``."""
    az, el = math.radians(azimuth_deg), math.radians(pitch_deg)
    offset = distance_m * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return look_at(np.asarray(target, float) + offset, target)
