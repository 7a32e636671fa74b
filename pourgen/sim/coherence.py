"""How much of a frame's liquid is one stream, and how much liquid its mesh holds where.

Both measures fill the frame's liquid mesh (:mod:`pourgen.sim.surface`) on a fine voxel
grid (``VOXEL_M``, 2 mm: about a third of a quick-preset cell, so that a stream one cell
thick is several voxels across) and sort the voxels by where their centres lie.

Coherence: the airborne liquid is what lies outside both containers (their cavities at
their poses and their walls as the solver sees them, grown by the preset's margin) and
above the table's spill layer. It is split into face-connected pieces; pieces under
``MIN_PIECE_SHARE`` of it (mist) are not counted. A pour that stays one stream has one
piece holding nearly all of it; spray has many, none holding much. A record's summary
is taken over the frames with at least ``FLIGHT_SHARE`` of the liquid in flight
(``volumes.csv``), where a stream exists to be judged.

Region volumes: the voxels sorted into the four regions of ``volumes.csv`` (the solver
cell each voxel centre falls in, and that cell's region), so that the mesh's volume in
the pourer, the target, in flight and spilled can be set against the solver's.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

from pourgen.mesh_file import load_mesh
from pourgen.sim.voxelize import BodyGrid, body_grid

VOXEL_M = 0.002
MIN_PIECE_SHARE = 0.01
FLIGHT_SHARE = 0.02
_FACES = ndimage.generate_binary_structure(3, 1)


@dataclass(frozen=True)
class LiquidVoxels:
    """A closed liquid mesh filled on a grid: voxel centres inside it.

    occupancy: (a, b, c) bool; voxel (i, j, k) is centred at origin_m + (i, j, k) * pitch_m.
    """

    occupancy: np.ndarray
    origin_m: np.ndarray
    pitch_m: float

    def centres(self) -> np.ndarray:
        """(N, 3) world centres of the occupied voxels, C order of (i, j, k)."""
        return self.origin_m + np.argwhere(self.occupancy) * self.pitch_m


def fill_mesh(mesh: trimesh.Trimesh, pitch_m: float = VOXEL_M) -> LiquidVoxels:
    """The voxels whose centres lie inside ``mesh`` (an empty grid when it has no faces)."""
    if len(mesh.faces) == 0:
        return LiquidVoxels(np.zeros((0, 0, 0), dtype=bool), np.zeros(3), pitch_m)
    grid = body_grid(mesh, pitch_m)
    return LiquidVoxels(grid.occupancy, grid.origin_m, grid.pitch_m)


@dataclass(frozen=True, eq=False)
class Body:
    """A container as a coherence measure sees it: its cavity and its solid walls.

    cavity: has ``contains((N, 3) body-frame points) -> (N,) bool``.
    solid: the walls the solver voxelises (the collision mesh) in the body frame.
    """

    cavity: object
    solid: BodyGrid

    @classmethod
    def from_meshes(cls, cavity, collision_mesh: trimesh.Trimesh, pitch_m: float = VOXEL_M / 2) -> Body:
        return cls(cavity=cavity, solid=body_grid(collision_mesh, pitch_m))

    def covers(self, points_m: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N,) bool: in the cavity or the walls at ``pose`` (4x4)."""
        pose = np.asarray(pose, dtype=np.float64)
        body = (np.asarray(points_m, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]  # R^T (x - t)
        g = self.solid
        idx = np.floor((body - g.origin_m) / g.pitch_m + 0.5).astype(np.int64)
        ok = np.all((idx >= 0) & (idx < g.occupancy.shape), axis=1)
        wall = np.zeros(len(body), dtype=bool)
        wall[ok] = g.occupancy[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        return wall | self.cavity.contains(body)


@dataclass(frozen=True)
class Coherence:
    """The airborne liquid of one frame.

    pieces: face-connected pieces holding over MIN_PIECE_SHARE of it each.
    largest_share: the largest piece's share of it (NaN when nothing is airborne).
    airborne_m3: its volume (voxel count * pitch^3).
    """

    pieces: int
    largest_share: float
    airborne_m3: float


def coherence(voxels: LiquidVoxels, bodies: list[tuple[Body, np.ndarray]], floor_z_m: float,
              min_share: float = MIN_PIECE_SHARE) -> Coherence:
    """Pieces of the liquid outside every (body, pose) and above floor_z_m (world z, m)."""
    occ = voxels.occupancy
    if not occ.any():
        return Coherence(0, math.nan, 0.0)
    where = np.argwhere(occ)
    pts = voxels.origin_m + where * voxels.pitch_m
    keep = pts[:, 2] >= floor_z_m
    for body, pose in bodies:
        keep &= ~body.covers(pts, pose)
    airborne = np.zeros_like(occ)
    airborne[tuple(where[keep].T)] = True
    labels, n = ndimage.label(airborne, structure=_FACES)
    if n == 0:
        return Coherence(0, math.nan, 0.0)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:].astype(np.float64)
    total = sizes.sum()
    return Coherence(pieces=int((sizes > min_share * total).sum()), largest_share=float(sizes.max() / total),
                     airborne_m3=float(total * voxels.pitch_m**3))


def region_volumes(voxels: LiquidVoxels, regions: dict[str, np.ndarray], origin_m, dx_m: float,
                   exclude: np.ndarray | None = None) -> dict[str, float]:
    """The mesh's volume (m^3) in each region of solver cells.

    regions: name -> (nx, ny, nz) bool over the solver's cells (origin_m, dx_m: its grid);
    a voxel counts where the cell holding its centre is in the region. exclude: optional
    (nx, ny, nz) bool cells left out of every region (solid cells, which the mesh reaches
    into by design, see surface.py, while the solver keeps no liquid there).
    """
    shape = next(iter(regions.values())).shape
    out = {name: 0.0 for name in regions}
    if not voxels.occupancy.any():
        return out
    cell = np.floor((voxels.centres() - np.asarray(origin_m, dtype=np.float64)) / dx_m).astype(np.int64)
    inside = np.all((cell >= 0) & (cell < shape), axis=1)
    cell = cell[inside]
    flat = np.ravel_multi_index(tuple(cell.T), shape)
    if exclude is not None:
        flat = flat[~np.asarray(exclude, dtype=bool).ravel()[flat]]
    counts = np.bincount(flat, minlength=math.prod(shape))
    for name, mask in regions.items():
        out[name] = float(counts[np.asarray(mask, dtype=bool).ravel()].sum() * voxels.pitch_m**3)
    return out


def summary(per_frame: list[Coherence], flight_share: np.ndarray) -> dict:
    """meta.json's ``coherence``: per-frame figures and their medians where liquid flies.

    flight_share: (frames,) flight volume / initial volume per frame (volumes.csv).
    """
    fly = np.asarray(flight_share, dtype=np.float64) >= FLIGHT_SHARE
    pieces = np.array([c.pieces for c in per_frame], dtype=np.float64)
    share = np.array([c.largest_share for c in per_frame], dtype=np.float64)
    judged = fly & np.isfinite(share)
    return {
        "voxel_m": VOXEL_M,
        "min_piece_share": MIN_PIECE_SHARE,
        "flight_share": FLIGHT_SHARE,
        "frames_judged": int(judged.sum()),
        "median_pieces": float(np.median(pieces[judged])) if judged.any() else None,
        "max_pieces": int(pieces[judged].max()) if judged.any() else None,
        "median_largest_share": float(np.median(share[judged])) if judged.any() else None,
        "pieces": [c.pieces for c in per_frame],
        "largest_share": [None if math.isnan(c.largest_share) else round(c.largest_share, 6) for c in per_frame],
    }


def liquid_coherence(liquid_paths: list[Path], bodies: list[tuple[Body, list[np.ndarray]]],
                     floor_z_m: float) -> list[Coherence]:
    """:func:`coherence` of each frame's liquid PLY; bodies: (body, its (4, 4) pose per frame)."""
    out = []
    for k, path in enumerate(liquid_paths):
        mesh = load_mesh(Path(path), "ply", process=False)
        out.append(coherence(fill_mesh(mesh), [(b, poses[k]) for b, poses in bodies], floor_z_m))
    return out


def record_coherence(record_dir: Path) -> dict:
    """:func:`summary` of a complete simulation record on disk (its containers rebuilt from meta.json)."""
    from pourgen.geometry import load_container
    from pourgen.geometry.collision import grown_mesh
    from pourgen.records import SimulationRecord
    from pourgen.sim.scene import SPILL_LAYER_CELLS

    rec = SimulationRecord.open(Path(record_dir))
    meta = rec.meta
    dx = float(meta["units"]["dx_m"])
    poses = rec.poses()
    bodies = []
    for name in ("pourer", "target"):
        c = load_container(meta["variant"][f"{name}_source"], name, meta["variant"].get(f"{name}_scale", 1.0))
        body = Body.from_meshes(c.cavity, grown_mesh(c.mesh, float(meta["wall_margin_m"]), dx / 4.0))
        bodies.append((body, [np.array(p) for p in poses[name]]))
    per_frame = liquid_coherence([rec.liquid_path(k) for k in range(rec.frames)], bodies, SPILL_LAYER_CELLS * dx)
    flight = np.array([r["flight_m3"] for r in rec.volumes()]) / float(meta["initial_volume_m3"])
    return summary(per_frame, flight)


def main(argv: list[str] | None = None) -> None:
    """``python -m pourgen.sim.coherence RECORD...``: each record's summary medians as JSON lines."""
    import sys

    for path in (sys.argv[1:] if argv is None else argv):
        s = record_coherence(Path(path))
        print(json.dumps({"record": Path(path).name, **{k: v for k, v in s.items()
                                                      if k not in ("pieces", "largest_share")}}))


if __name__ == "__main__":
    main()
