"""The cavity of any closed container mesh, found by voxels: where water poured in stays.

Used for user meshes, whose inside is not known in closed form, and in the tests to
check the closed-form cavities of the procedural containers. A free cell belongs to
the cavity when, standing upright, water there could not drain: the cell is not
connected to the outside through free cells at its own height or lower. This is exact
for a spout or a hole in the wall (the cavity ends at its lowest opening) and leaves
out the gap between a mug and its handle, which a convex hull (or the mesh capped at
its rim) would count. A hollow sealed inside the solid (a double wall, a closed
bottle) traps water too but cannot be filled or poured from: cells not connected to
the air around through free cells at any height are left out of the cavity and
counted apart (``sealed_m3``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

# Column centres are shifted by this fraction of a cell (irrational ratios) so that no
# column passes exactly through a mesh edge or vertex, where parity would be ambiguous.
_JITTER = np.array([0.41421356e-4, 0.73205081e-4])


def solid_voxels(
    mesh: trimesh.Trimesh, origin_m: np.ndarray, pitch_m: float, shape: tuple[int, int, int]
) -> np.ndarray:
    """Solid occupancy of a closed mesh at cell centres: (nx, ny, nz) bool.

    Cell (i, j, k) has its centre at origin_m + ((i, j, k) + 0.5) * pitch_m. Inside is
    decided by the parity of the mesh's crossings of the vertical line below the centre
    (needs a closed mesh).
    """
    nx, ny, nz = shape
    o = np.asarray(origin_m, dtype=np.float64)
    tri = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
    # column coordinates in cell units, centres at integer + 0.5 (+ jitter)
    uv = (tri[:, :, :2] - o[:2]) / pitch_m - 0.5 - _JITTER
    zc = tri[:, :, 2]
    lo = np.clip(np.ceil(uv.min(axis=1)).astype(np.int64), 0, [nx, ny])
    hi = np.clip(np.floor(uv.max(axis=1)).astype(np.int64) + 1, 0, [nx, ny])
    size = np.maximum(hi - lo, 0)
    count = size[:, 0] * size[:, 1]
    keep = count > 0
    tri_id = np.repeat(np.nonzero(keep)[0], count[keep])
    start = np.cumsum(count[keep]) - count[keep]
    local = np.arange(len(tri_id)) - np.repeat(start, count[keep])
    w = size[tri_id, 1]
    ci = lo[tri_id, 0] + local // np.maximum(w, 1)
    cj = lo[tri_id, 1] + local % np.maximum(w, 1)
    a, b, c = uv[tri_id, 0], uv[tri_id, 1], uv[tri_id, 2]
    px, py = ci.astype(np.float64), cj.astype(np.float64)
    # barycentric coordinates of the column centre in the projected triangle
    det = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    ok = np.abs(det) > 1e-18
    det = np.where(ok, det, 1.0)
    l0 = ((b[:, 1] - c[:, 1]) * (px - c[:, 0]) + (c[:, 0] - b[:, 0]) * (py - c[:, 1])) / det
    l1 = ((c[:, 1] - a[:, 1]) * (px - c[:, 0]) + (a[:, 0] - c[:, 0]) * (py - c[:, 1])) / det
    l2 = 1.0 - l0 - l1
    hit = ok & (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
    t = tri_id[hit]
    z = l0[hit] * zc[t, 0] + l1[hit] * zc[t, 1] + l2[hit] * zc[t, 2]
    # first cell whose centre lies above the crossing
    k0 = np.clip(np.ceil((z - o[2]) / pitch_m - 0.5).astype(np.int64), 0, nz)
    crossings = np.zeros((nx, ny, nz + 1), dtype=np.int32)
    np.add.at(crossings, (ci[hit], cj[hit], k0), 1)
    return (np.cumsum(crossings[:, :, :nz], axis=2) % 2).astype(bool)


def trapped_cells(solid: np.ndarray) -> np.ndarray:
    """Free cells from which water cannot drain to the grid's sides or bottom: (nx, ny, nz) bool.

    solid: (nx, ny, nz) bool with at least one free layer on every side and below the
    object. A free cell at layer k is trapped when it is not 6-connected to the sides or
    bottom through free cells of layers 0..k. Layers are taken bottom up: each layer's
    4-connected pieces join the pieces below they touch (union-find), a group drains
    when any piece of it touches the sides or lies in the bottom layer, and a layer's
    cells are trapped when their group does not drain by then: one 2D labelling a layer
    instead of a 3D one of all the layers below.
    """
    nx, ny, nz = solid.shape
    free = ~solid
    trapped = np.zeros_like(solid)
    parent: list[int] = [0]  # piece ids from 1 (0: solid); parent[i] == i at a group's root
    drains: list[bool] = [False]

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    below = np.zeros((nx, ny), dtype=np.int64)
    for k in range(nz):
        labels, n = ndimage.label(free[:, :, k])
        first = len(parent)
        ids = np.where(labels > 0, labels + (first - 1), 0)
        sides = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
        touching = np.zeros(n + 1, dtype=bool)
        touching[sides] = True
        parent.extend(range(first, first + n))
        drains.extend(bool(k == 0 or t) for t in touching[1:])
        both = (ids > 0) & (below > 0)
        span = len(parent)  # every id is below it: a pair as one integer, deduplicated
        for pair in np.unique(ids[both] * span + below[both]).tolist():
            ra, rb = root(pair // span), root(pair % span)
            if ra != rb:
                parent[rb] = ra
                drains[ra] = drains[ra] or drains[rb]
        out = np.array([False] + [drains[root(i)] for i in range(first, first + n)])
        trapped[:, :, k] = free[:, :, k] & ~out[labels]
        below = ids
    return trapped


def open_cells(free: np.ndarray) -> np.ndarray:
    """Free cells 6-connected through free cells to a face of the grid (any height):
    the air around and every hollow with a way out. free: (nx, ny, nz) bool."""
    labels, _ = ndimage.label(free)
    faces = np.concatenate([labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(),
                            labels[:, -1].ravel(), labels[:, :, 0].ravel(), labels[:, :, -1].ravel()])
    return np.isin(labels, np.unique(faces[faces > 0]))


@dataclass(frozen=True, eq=False)
class VoxelCavity:
    """A cavity as a boolean grid in the container's body frame.

    mask: (nx, ny, nz) bool; cell (i, j, k) spans origin_m + [index, index + 1) * pitch_m.
    sealed_m3: volume of the hollows closed inside the solid, left out of ``mask``.
    Volumes in m^3, heights in metres (body frame).
    """

    origin_m: np.ndarray
    pitch_m: float
    mask: np.ndarray
    sealed_m3: float = 0.0

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, cells_longest: int = 96) -> VoxelCavity:
        """Voxelise a closed mesh (body frame, z up) and keep the trapped free cells open
        to the air. In x and y the grid is symmetric about the mesh's bounding-box centre,
        so that a mirror-symmetric container's cavity is as symmetric as its mesh."""
        lo, hi = mesh.bounds
        pitch = float((hi - lo).max()) / cells_longest
        half = np.ceil(0.5 * (hi[:2] - lo[:2]) / pitch) + 2.0  # cells each side of the centre
        origin = np.append(0.5 * (lo[:2] + hi[:2]) - half * pitch, lo[2] - 2.0 * pitch)
        nz = int(np.ceil((hi[2] - origin[2]) / pitch + 1.0))
        shape = (int(2 * half[0]), int(2 * half[1]), nz)
        solid = solid_voxels(mesh, origin, pitch, shape)
        trapped = trapped_cells(solid)
        reachable = open_cells(~solid)
        return cls(origin_m=origin, pitch_m=pitch, mask=trapped & reachable,
                   sealed_m3=float(np.count_nonzero(trapped & ~reachable)) * pitch**3)

    def opening_centre_m(self) -> np.ndarray:
        """(2,) x, y of the centroid of the cavity's top layer (body frame, m): the middle
        of where liquid comes in and goes out."""
        k = np.nonzero(self.mask.any(axis=(0, 1)))[0]
        if not len(k):
            return np.zeros(2)
        i, j = np.nonzero(self.mask[:, :, k[-1]])
        return self.origin_m[:2] + (np.array([i.mean(), j.mean()]) + 0.5) * self.pitch_m

    def _layer_volumes(self) -> np.ndarray:
        return self.mask.sum(axis=(0, 1)).astype(np.float64) * self.pitch_m**3

    @property
    def floor_z_m(self) -> float:
        k = np.nonzero(self._layer_volumes())[0]
        return float(self.origin_m[2] + k[0] * self.pitch_m) if len(k) else float(self.origin_m[2])

    @property
    def rim_z_m(self) -> float:
        k = np.nonzero(self._layer_volumes())[0]
        top = k[-1] + 1 if len(k) else 0
        return float(self.origin_m[2] + top * self.pitch_m)

    @property
    def volume_m3(self) -> float:
        return float(self._layer_volumes().sum())

    @property
    def max_radius_m(self) -> float:
        """Radius of the circle with the largest layer's area."""
        return float(np.sqrt(self._layer_volumes().max() / self.pitch_m / np.pi))

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 3) body-frame points -> (N,) bool, True inside the cavity."""
        idx = np.floor((np.asarray(points_m, dtype=np.float64) - self.origin_m) / self.pitch_m)
        idx = idx.astype(np.int64)
        ok = np.all((idx >= 0) & (idx < self.mask.shape), axis=1)
        out = np.zeros(len(idx), dtype=bool)
        i = idx[ok]
        out[ok] = self.mask[i[:, 0], i[:, 1], i[:, 2]]
        return out

    def volume_below(self, z_m: float) -> float:
        """Cavity volume (m^3) below body-frame height z_m, linear within a layer."""
        layer = self._layer_volumes()
        edges = self.origin_m[2] + np.arange(len(layer) + 1) * self.pitch_m
        return float(np.interp(z_m, edges, np.concatenate([[0.0], np.cumsum(layer)])))

    def height_for_volume(self, volume_m3: float) -> float:
        """Body-frame height z (m) of a level surface holding volume_m3 above the floor."""
        if not 0.0 <= volume_m3 <= self.volume_m3 * (1 + 1e-12):
            raise ValueError(f"volume {volume_m3} m^3 outside [0, {self.volume_m3}] m^3")
        layer = self._layer_volumes()
        cum = np.concatenate([[0.0], np.cumsum(layer)])
        edges = self.origin_m[2] + np.arange(len(layer) + 1) * self.pitch_m
        k = int(np.searchsorted(cum, volume_m3, side="left"))
        k = min(max(k, 1), len(layer))
        lo_v, hi_v = cum[k - 1], cum[k]
        frac = 0.0 if hi_v <= lo_v else (volume_m3 - lo_v) / (hi_v - lo_v)
        return float(edges[k - 1] + frac * self.pitch_m)
