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
    """Voxelise a closed trimesh (or a union of closed parts) in its own frame.

    A voxel is solid when its centre is inside the mesh: vertical rays through the voxel
    centres' columns (nudged off the grid by a tiny irrational offset so they miss edges
    and vertices) cross the triangles; the winding number below a centre (+1 entering
    where the surface faces down, -1 leaving where it faces up) > 0 means inside. An
    open container's cavity therefore stays empty and overlapping parts stay solid.
    """
    if mesh is None or len(getattr(mesh, "faces", [])) == 0:
        raise UserError("obstacle mesh has no faces")
    if not pitch_m > 0:
        raise UserError(f"voxel pitch must be positive, got {pitch_m}")
    p = float(pitch_m)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    lo = verts.min(axis=0) - p
    shape = tuple(int(n) for n in np.ceil((verts.max(axis=0) + p - lo) / p).astype(int) + 1)
    # ray (column) positions, offset off the lattice of mesh coordinates
    ox = lo[0] + p * 1.1e-4 * np.sqrt(2.0)
    oy = lo[1] + p * 1.3e-4 * np.sqrt(3.0)
    tri = verts[faces]  # (m, 3 vertices, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    keep = np.abs(area2) > 1e-18  # vertical triangles: rays run along them
    a, b, c, area2 = a[keep], b[keep], c[keep], area2[keep]
    i0 = np.ceil((np.minimum(np.minimum(a[:, 0], b[:, 0]), c[:, 0]) - ox) / p).astype(np.int64)
    i1 = np.floor((np.maximum(np.maximum(a[:, 0], b[:, 0]), c[:, 0]) - ox) / p).astype(np.int64)
    j0 = np.ceil((np.minimum(np.minimum(a[:, 1], b[:, 1]), c[:, 1]) - oy) / p).astype(np.int64)
    j1 = np.floor((np.maximum(np.maximum(a[:, 1], b[:, 1]), c[:, 1]) - oy) / p).astype(np.int64)
    ni = np.maximum(i1 - i0 + 1, 0)
    nj = np.maximum(j1 - j0 + 1, 0)
    count = ni * nj
    winding = np.zeros((shape[0], shape[1], shape[2] + 1), dtype=np.int32)
    # candidate (triangle, column) pairs, in chunks to bound memory
    order = np.nonzero(count)[0]
    csum = np.cumsum(count[order])
    chunk = 4_000_000
    start_t = 0
    while start_t < len(order):
        base = csum[start_t - 1] if start_t else 0
        stop_t = int(np.searchsorted(csum, base + chunk, side="right"))
        stop_t = max(stop_t, start_t + 1)
        t = order[start_t:stop_t]
        reps = count[t]
        tt = np.repeat(t, reps)
        local = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
        ii = i0[tt] + local // nj[tt]
        jj = j0[tt] + local % nj[tt]
        x = ox + ii * p
        y = oy + jj * p
        A, B, C, D = a[tt], b[tt], c[tt], area2[tt]
        # barycentric coordinates of (x, y) in the projected triangle
        w_b = ((x - A[:, 0]) * (C[:, 1] - A[:, 1]) - (C[:, 0] - A[:, 0]) * (y - A[:, 1])) / D
        w_c = ((B[:, 0] - A[:, 0]) * (y - A[:, 1]) - (x - A[:, 0]) * (B[:, 1] - A[:, 1])) / D
        w_a = 1.0 - w_b - w_c
        hit = (w_a >= 0) & (w_b >= 0) & (w_c >= 0)
        z = w_a * A[:, 2] + w_b * B[:, 2] + w_c * C[:, 2]
        # the projected winding sign is the sign of the normal's z: facing down = entering
        step = np.where(D < 0, 1, -1).astype(np.int32)
        kk = np.clip(np.ceil((z - lo[2]) / p).astype(np.int64), 0, shape[2])
        ok = hit & (ii >= 0) & (ii < shape[0]) & (jj >= 0) & (jj < shape[1])
        np.add.at(winding, (ii[ok], jj[ok], kk[ok]), step[ok])
        start_t = stop_t
    inside = np.cumsum(winding, axis=2)[:, :, :shape[2]] > 0
    return BodyGrid(occupancy=inside, origin_m=lo, pitch_m=p)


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
