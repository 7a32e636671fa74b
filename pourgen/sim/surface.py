"""The liquid's surface per frame: marching cubes on the fill field, smoothed, in metres.

The solver's fill field is 1 in liquid, 0 in gas and fractional in the one-cell
interface. Its 0.5 level set is the free surface, but taken as it is it shows the grid:
binary stretches step from cell to cell. So the field is first blurred a little
(Gaussian, 0.7 cell), except where the blur would turn a liquid cell to gas (a stream
or droplet one cell across), which keeps its fill; on coarse grids it is then sampled
at twice the resolution (trilinear), which gives thin features enough vertices for the
last step, Taubin's lambda|mu smoothing, which removes what is left of the stepping
without shrinking the volume. On a 20-degree staircase of 0/1 cells the surface's
normals end up within 9 degrees of the plane's (median), from 25 unsmoothed.

Next to walls the fill is 0 in the solid cells, which would leave the surface at the
voxels' faces, up to half a cell off the real wall, with a gap a renderer would show.
Solid cells therefore get ``WALL_SHARE`` of their liquid neighbours' fill, which moves
the surface a third of a cell into the wall's material (the wall is drawn over it)
without pushing it through a wall only a cell thick.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage
from skimage.measure import marching_cubes

from pourgen.records import atomic_write_bytes

LEVEL = 0.5
WALL_SHARE = 0.4  # solid cells take this share of their liquid neighbours' fill
_CROSS = ndimage.generate_binary_structure(3, 1)


def extend_into_solid(fill: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """Give each solid cell WALL_SHARE of the largest fill among its non-solid face neighbours."""
    fluid_only = np.where(solid, 0.0, fill)
    grown = ndimage.grey_dilation(fluid_only, footprint=_CROSS, mode="constant", cval=0.0)
    return np.where(solid, WALL_SHARE * grown, fill)


def liquid_surface(
    fill: np.ndarray,
    origin_m,
    dx_m: float,
    solid: np.ndarray | None = None,
    sigma_cells: float = 0.7,
    upsample: int = 2,
    taubin_iterations: int = 20,
) -> trimesh.Trimesh:
    """The free surface as a closed triangle mesh in world metres (0 faces when dry).

    fill: (nx, ny, nz) fill fraction in [0, 1]; cell (i, j, k) is centred at
    origin_m + ((i, j, k) + 0.5) * dx_m. solid: optional (nx, ny, nz) bool obstacle cells.
    upsample: 1 or 2, the marching-cubes sampling per cell. Liquid touching the domain's
    faces is closed there (the field is padded with gas).
    """
    if upsample not in (1, 2):
        raise ValueError("upsample must be 1 or 2")
    f = np.asarray(fill, dtype=np.float64)
    if solid is not None:
        f = extend_into_solid(f, np.asarray(solid, dtype=bool))
    f = np.pad(f, 1)
    if f.max() < LEVEL:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    if sigma_cells > 0:
        blurred = ndimage.gaussian_filter(f, sigma_cells, mode="constant", cval=0.0)
        # a liquid cell the blur would turn to gas (a stream or droplet a cell across) keeps its fill
        f = np.where((f >= LEVEL) & (blurred < LEVEL), f, blurred)
    # only the box around the liquid can hold the level set (a cell of gas all round)
    near = np.nonzero(f > 1e-3)
    lo = np.maximum(np.array([a.min() for a in near]) - 1, 0)
    hi = np.minimum(np.array([a.max() for a in near]) + 2, f.shape)
    f = f[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    if upsample == 2:  # 2n - 1 samples per axis: the old cell centres and the midpoints
        n = np.array(f.shape)
        f = ndimage.zoom(f, (2 * n - 1) / n, order=1, grid_mode=False)
    verts, faces, _, _ = marching_cubes(f, level=LEVEL, allow_degenerate=False)
    # padded index -> world: one cell of padding, cell centres at +0.5
    verts = np.asarray(origin_m, dtype=np.float64) + (lo + verts / upsample - 0.5) * dx_m
    mesh = trimesh.Trimesh(verts, faces[:, ::-1], process=True)
    if taubin_iterations > 0 and len(mesh.faces):
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=taubin_iterations)
    return mesh


def ply_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary little-endian PLY (float32 positions and normals, int32 faces); deterministic."""
    normals = len(mesh.faces) > 0
    return trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=normals)


def write_ply(mesh: trimesh.Trimesh, path: Path) -> None:
    """Write ``mesh`` as PLY to ``path`` atomically."""
    atomic_write_bytes(Path(path), ply_bytes(mesh))
