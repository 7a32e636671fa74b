"""Collision proxies: a container's solid grown by a margin, for coarse grids.

A wall sampled at cell centres lets liquid through along the lattice's diagonal links
unless it is more than sqrt(2) cells thick across (a slab of thickness T, normal n,
skips a link d when n . d > T, and |d| = sqrt(2) for D3Q19's diagonals); sampling the
solver's finer body grid takes up to another third of a cell. On the coarse presets the
8 mm walls are 1.25 cells, so the solver is given the container grown by a margin on
every side, while records and renders keep the real mesh.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy import ndimage
from skimage.measure import marching_cubes

from pourgen.geometry.cavity import solid_voxels


def grown_mesh(mesh: trimesh.Trimesh, margin_m: float, pitch_m: float) -> trimesh.Trimesh:
    """The closed mesh's solid dilated by margin_m (metres), as a closed mesh.

    Voxelised at pitch_m, the free voxels' distance to the solid is measured (exact
    Euclidean transform) and the surface at margin_m is taken by marching cubes, so it
    lies within about a voxel of the true offset surface. margin_m = 0 returns ``mesh``.
    """
    if margin_m <= 0:
        return mesh
    lo, hi = mesh.bounds
    pad = margin_m + 3 * pitch_m
    origin = lo - pad
    shape = tuple(int(n) for n in np.ceil((hi + pad - origin) / pitch_m))
    solid = solid_voxels(mesh, origin, pitch_m, shape)
    # distance from each voxel centre to the nearest solid voxel's centre; the solid's
    # boundary lies half a voxel beyond those centres
    dist = ndimage.distance_transform_edt(~solid) * pitch_m
    field = (margin_m + 0.5 * pitch_m) - dist  # > 0 inside the grown solid
    verts, faces, _, _ = marching_cubes(field, level=0.0, allow_degenerate=False)
    verts = origin + (verts + 0.5) * pitch_m
    grown = trimesh.Trimesh(verts, faces[:, ::-1], process=True)
    if grown.volume < 0:
        grown.invert()
    return grown
