"""Surfaces of revolution: a closed (r, z) profile turned about the z axis into a watertight mesh.

A container here is the solid swept by a profile polygon in the half plane r >= 0: the
profile starts and ends on the axis (r = 0, the poles) and runs, in between, over the
outer wall, the lip and the inner wall. The cavity is described by the inner wall alone
(`RevolvedCavity`), so its volume and fill heights are exact integrals of a piecewise
linear radius, not voxel counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

SEGMENTS = 96  # facets around the axis: the polygon's area is 0.07 % under the circle's


def revolve(profile_rz: np.ndarray, segments: int = SEGMENTS) -> trimesh.Trimesh:
    """Turn a profile about the z axis into a closed, outward-facing triangle mesh.

    profile_rz: (N, 2) metres, points (r, z) in order along the section's boundary; the
    first and the last have r = 0 (poles), all others r > 0. Returns a watertight mesh.
    """
    p = np.asarray(profile_rz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError("profile must be (N >= 3, 2) points (r, z)")
    if p[0, 0] != 0.0 or p[-1, 0] != 0.0 or np.any(p[1:-1, 0] <= 0.0):
        raise ValueError("profile must start and end on the axis (r = 0) and stay off it between")
    rings = p[1:-1]
    n_ring = len(rings)
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    cos, sin = np.cos(phi), np.sin(phi)
    ring_v = np.stack(
        [
            (rings[:, 0:1] * cos[None, :]).ravel(),
            (rings[:, 0:1] * sin[None, :]).ravel(),
            np.repeat(rings[:, 1], segments),
        ],
        axis=1,
    )
    bottom = n_ring * segments
    top = bottom + 1
    vertices = np.vstack([ring_v, [[0.0, 0.0, p[0, 1]], [0.0, 0.0, p[-1, 1]]]])

    j = np.arange(segments)
    jn = (j + 1) % segments
    faces = [np.stack([np.full(segments, bottom), jn, j], axis=1)]
    for i in range(n_ring - 1):
        a, b = i * segments + j, i * segments + jn
        c, d = (i + 1) * segments + j, (i + 1) * segments + jn
        faces.append(np.stack([a, b, d], axis=1))
        faces.append(np.stack([a, d, c], axis=1))
    last = (n_ring - 1) * segments
    faces.append(np.stack([np.full(segments, top), last + j, last + jn], axis=1))
    mesh = trimesh.Trimesh(vertices, np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.is_watertight:
        raise ValueError("revolved profile did not close into a watertight mesh")
    return mesh


def lip_arc(r_outer: float, r_inner: float, z_top: float, points: int = 7) -> np.ndarray:
    """A rounded lip: the half circle over the wall top from (r_outer, z_top) to (r_inner, z_top).

    Returns (points, 2) (r, z), bulging upward by half the wall's width.
    """
    centre = 0.5 * (r_outer + r_inner)
    radius = 0.5 * (r_outer - r_inner)
    a = np.linspace(0.0, np.pi, points)
    return np.stack([centre + radius * np.cos(a), z_top + radius * np.sin(a)], axis=1)


@dataclass(frozen=True, eq=False)
class RevolvedCavity:
    """The inside of a container of revolution, bounded by its inner wall.

    wall_rz: (M, 2) points (r, z) of the inner wall from the floor's edge up to the lip's
    crest, z non-decreasing; the floor is the plane z = wall_rz[0, 1]. lip_z_m: where the
    straight inner wall ends and the lip's rounding begins. A point is inside
    when floor <= z <= crest and its distance from the axis is below the wall's radius
    at that height. Lengths in metres, volumes in m^3.
    """

    wall_rz: np.ndarray
    lip_z_m: float

    def __post_init__(self) -> None:
        w = np.asarray(self.wall_rz, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2 or np.any(np.diff(w[:, 1]) < 0):
            raise ValueError("cavity wall must be (M >= 2, 2) points (r, z) with z non-decreasing")
        object.__setattr__(self, "wall_rz", w)

    @property
    def floor_z_m(self) -> float:
        return float(self.wall_rz[0, 1])

    @property
    def rim_z_m(self) -> float:
        return float(self.wall_rz[-1, 1])

    @property
    def volume_m3(self) -> float:
        return self.volume_below(self.rim_z_m)

    @property
    def max_radius_m(self) -> float:
        """Largest radius of the inner wall below the lip's rounding (m)."""
        w = self.wall_rz
        return float(w[w[:, 1] <= self.lip_z_m + 1e-12, 0].max())

    def radius_at(self, z_m: np.ndarray) -> np.ndarray:
        """Inner wall radius (m) at heights z_m (any shape); 0 outside [floor, crest]."""
        z = np.asarray(z_m, dtype=np.float64)
        r = np.interp(z, self.wall_rz[:, 1], self.wall_rz[:, 0])
        return np.where((z >= self.floor_z_m) & (z <= self.rim_z_m), r, 0.0)

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 3) body-frame points -> (N,) bool, True inside the cavity."""
        p = np.asarray(points_m, dtype=np.float64)
        r = np.hypot(p[:, 0], p[:, 1])
        return r < self.radius_at(p[:, 2])

    def volume_below(self, z_m: float) -> float:
        """Cavity volume (m^3) between the floor and height z_m (body frame)."""
        w = self.wall_rz
        z = float(np.clip(z_m, self.floor_z_m, self.rim_z_m))
        total = 0.0
        for (r0, z0), (r1, z1) in zip(w[:-1], w[1:]):
            if z1 <= z0 or z <= z0:
                continue
            if z < z1:  # cut the segment at z: the radius is linear in height
                r1 = r0 + (r1 - r0) * (z - z0) / (z1 - z0)
                z1 = z
            # frustum: pi h (r0^2 + r0 r1 + r1^2) / 3
            total += np.pi * (z1 - z0) * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0
        return float(total)

    def height_for_volume(self, volume_m3: float) -> float:
        """Body-frame height z (m) of a level surface holding volume_m3 above the floor."""
        if not 0.0 <= volume_m3 <= self.volume_m3 * (1 + 1e-12):
            raise ValueError(f"volume {volume_m3} m^3 outside [0, {self.volume_m3}] m^3")
        lo, hi = self.floor_z_m, self.rim_z_m
        for _ in range(80):  # bisection: volume_below is monotone; 80 halvings reach 1e-24 m
            mid = 0.5 * (lo + hi)
            if self.volume_below(mid) < volume_m3:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)
