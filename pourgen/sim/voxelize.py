"""Voxelise obstacle meshes: once in the body frame, then looked up at any pose.

A mesh is sampled once, in its own frame, on a grid finer than the solver's cells
(:class:`BodyGrid`). Placing the body at a pose then costs one point lookup per solver
cell: the cell centre is carried into the body frame and the body grid's voxel there says
solid or not. The same rule serves static obstacles (numpy, :func:`occupancy_at_pose`)
and moving ones (the solver's taichi kernel), so both voxelise identically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pourgen.errors import UserError


@dataclass(frozen=True)
class BodyGrid:
    """Solid occupancy of a body in its own frame.

    Attributes:
        occupancy: (a, b, c) bool, True inside the body's material.
        origin_m: (3,) body-frame centre of voxel (0, 0, 0), metres.
        pitch_m: voxel edge, metres.
    """

    occupancy: np.ndarray
    origin_m: np.ndarray
    pitch_m: float


def body_grid(mesh, pitch_m: float) -> BodyGrid:
    """Voxelise a watertight (or union-of-watertight-parts) trimesh in its own frame.

    Surface voxels come from subdividing the triangles to the pitch; the enclosed material
    is filled by hole filling, so an open container's cavity (connected to the outside)
    stays empty while its walls are solid. Walls thinner than ``pitch_m`` still come out
    solid (surface voxels), one voxel thick.
    """
    import trimesh  # noqa: F401  (the mesh argument is a trimesh.Trimesh)
    from scipy import ndimage

    if mesh is None or len(getattr(mesh, "faces", [])) == 0:
        raise UserError("obstacle mesh has no faces")
    if not pitch_m > 0:
        raise UserError(f"voxel pitch must be positive, got {pitch_m}")
    vg = mesh.voxelized(pitch=float(pitch_m), method="subdivide")
    surface = np.asarray(vg.matrix, dtype=bool)
    # pad by one voxel so hole filling sees the outside all around
    padded = np.pad(surface, 1)
    filled = ndimage.binary_fill_holes(padded)
    origin = np.asarray(vg.transform[:3, 3], dtype=np.float64) - float(pitch_m)
    return BodyGrid(occupancy=filled, origin_m=origin, pitch_m=float(pitch_m))


def cell_centres(shape: tuple[int, int, int], origin_m, dx_m: float) -> tuple[np.ndarray, ...]:
    """Per-axis cell-centre coordinates (metres): origin + (index + 0.5) * dx."""
    o = np.asarray(origin_m, dtype=np.float64)
    return tuple(o[a] + (np.arange(shape[a]) + 0.5) * dx_m for a in range(3))


def occupancy_at_pose(grid: BodyGrid, pose: np.ndarray, shape: tuple[int, int, int],
                      origin_m, dx_m: float) -> np.ndarray:
    """Which solver cells the body covers at ``pose`` (4x4 body -> world).

    A cell is covered when its centre, carried into the body frame, falls in an occupied
    body voxel (nearest voxel). Returns (nx, ny, nz) bool.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise UserError(f"obstacle pose must be a 4x4 matrix, got shape {pose.shape}")
    out = np.zeros(shape, dtype=bool)
    # bounding box of the body in the world -> cell range to test
    occ = grid.occupancy
    ext = np.array(occ.shape) - 1
    corners = np.array([[i, j, k] for i in (0, ext[0]) for j in (0, ext[1]) for k in (0, ext[2])],
                       dtype=np.float64) * grid.pitch_m + grid.origin_m
    world = corners @ pose[:3, :3].T + pose[:3, 3]
    o = np.asarray(origin_m, dtype=np.float64)
    lo = np.floor((world.min(axis=0) - o) / dx_m - 1).astype(int)
    hi = np.ceil((world.max(axis=0) - o) / dx_m + 1).astype(int)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, np.array(shape))
    if np.any(hi <= lo):
        return out
    axes = [o[a] + (np.arange(lo[a], hi[a]) + 0.5) * dx_m for a in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    rot = pose[:3, :3]
    body = (pts - pose[:3, 3]) @ rot  # R^T (p - t) for each row
    idx = np.floor((body - grid.origin_m) / grid.pitch_m + 0.5).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.array(occ.shape)), axis=1)
    hit = np.zeros(len(pts), dtype=bool)
    ii = idx[inside]
    hit[inside] = occ[ii[:, 0], ii[:, 1], ii[:, 2]]
    out[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = hit.reshape(X.shape)
    return out
