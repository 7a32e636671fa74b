"""The liquid's surface per frame: marching cubes on the fill field, smoothed, in metres.

The solver's fill field is 1 in liquid, 0 in gas and fractional in the one-cell
interface. Where the liquid is resolved (blocks of full cells and the cells around
them) its 0.5 level set is the free surface, but taken as it is it shows the grid:
binary stretches step from cell to cell. So the field is first blurred a little
(Gaussian, 0.7 cell), except where the blur would turn a liquid cell to gas, which
keeps its fill; on coarse grids it is then sampled at twice the resolution
(trilinear), which gives thin features enough vertices for the last step, Taubin's
lambda|mu smoothing, which removes what is left of the stepping without shrinking the
volume. On a 20-degree staircase of 0/1 cells the surface's normals end up within 9
degrees of the plane's (median), from 25 unsmoothed.

Liquid thinner than that (a stream or film a cell or two across, which the solver holds
as a chain of partly filled cells around at most a line of full ones) has no half-full
level to speak of: the 0.5 level keeps the fuller cells as beads and drops the rest
(on a quick-preset pour, 39 % of the liquid in flight and 57 % of that in the target
were left in the mesh). It is drawn from a skeleton instead (:func:`thin_field`, a
particle skinning of the thin part): each such cell a node, joined to its liquid
neighbours by paths of marching-grid samples, with tubes around them whose radius holds
the cell's fill. That keeps what the solver holds connected where it is connected, with
its volume. A film a cell thick (squares of liquid cells with no liquid square beside
them) also joins its four cells' face-centre sample, so that it is a sheet 2 R thick
rather than a net of tubes. Within a few % on straight chains, drops and flat films;
staircases of diagonal chains come out up to a third too large where thinnest (their
corners), and a block of thin cells, where the tubes merge, up to twice. On the quick
cup-bowl-f90-fast pour the mesh holds 97 % of the solver's volume in the pourer, 108 %
in the target and 105 % in flight (medians over the frames with the region holding over
2 % of the liquid). The tubes are smoothed with
the rest and then given back the volume smoothing takes from anything a few samples
across. A field of thin liquid rather than a sub-cell (PLIC-like) reconstruction: the
fill says how much liquid a cell holds, not where in it, and tubes through the cell
centres are the guess that joins neighbours.

Next to walls the fill is 0 in the solid cells, which would leave the surface at the
voxels' faces, up to half a cell off the real wall, with a gap a renderer would show.
Solid cells therefore get ``WALL_SHARE`` of their liquid neighbours' fill, which moves
the surface a third of a cell into the wall's material (the wall is drawn over it)
without pushing it through a wall only a cell thick.
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from skimage.measure import find_contours, marching_cubes

LEVEL = 0.5
WALL_SHARE = 0.4  # solid cells take this share of their liquid neighbours' fill
FULL = 0.999  # a cell this full is bulk liquid (the solver's fluid cells read 1)
MIN_THIN_FILL = 0.05  # thinner liquid is left to the blurred field (mist; no hair-thin tubes)
#: cells of the grid kept around the liquid: more than the surface's steps reach from it
#: (the wall share 1, the blur's 3 at sigma 0.7, the box's 1), so cropping to it changes
#: no value the level set is taken from
CROP_MARGIN = 8
_CROSS = ndimage.generate_binary_structure(3, 1)
_CUBE = np.ones((3, 3, 3), dtype=bool)
_OFFSETS = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=np.int64) - 1  # (26, 3)


def extend_into_solid(fill: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """Give each solid cell WALL_SHARE of the largest fill among its non-solid face neighbours."""
    fluid_only = np.where(solid, 0.0, fill)
    grown = ndimage.grey_dilation(fluid_only, footprint=_CROSS, mode="constant", cval=0.0)
    return np.where(solid, WALL_SHARE * grown, fill)


def thin_liquid(fill: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) bool: liquid the grid does not resolve, all but the resolved bulk.

    The resolved bulk is every block of 2 x 2 x 2 full cells and the cells around it:
    there the half-full level is the surface. Elsewhere (a stream, film or drop a cell or
    two across, held as partly filled cells around at most a line of full ones) the
    liquid is drawn by its skeleton (:func:`thin_field`).
    """
    core = ndimage.binary_opening(fill >= FULL, structure=np.ones((2, 2, 2), dtype=bool))
    resolved = ndimage.binary_dilation(core, structure=_CUBE)
    return (fill >= MIN_THIN_FILL) & ~resolved


@functools.cache
def _profile_tables(upsample: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(radius, tube cross-section, lone-point volume) of the skeleton field, in samples.

    Around a skeleton of samples the field is 0.5 + 0.5 (R - d), d the distance to the
    nearest skeleton sample: marching cubes puts the surface about R from it. What it
    encloses, per sample of a straight run (an area, from marching squares on a slice) and
    around a lone sample (a volume), is measured here once on the sample grid itself, so
    that radii can be chosen to hold a cell's fill exactly.
    """
    radius = np.linspace(0.0, 6.0, 121)
    area, point = np.zeros_like(radius), np.zeros_like(radius)
    axis = np.arange(-8, 9, dtype=np.float64)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    d2, d3 = np.hypot(x[:, :, 8], y[:, :, 8]), np.sqrt(x * x + y * y + z * z)
    for i, r in enumerate(radius[1:], start=1):
        for c in find_contours(0.5 + 0.5 * (r - d2), LEVEL):
            area[i] += 0.5 * abs(np.dot(c[:, 0], np.roll(c[:, 1], 1)) - np.dot(c[:, 1], np.roll(c[:, 0], 1)))
        verts, faces, _, _ = marching_cubes(0.5 + 0.5 * (r - d3), LEVEL, allow_degenerate=False)
        point[i] = abs(trimesh.Trimesh(verts, faces, process=False).volume)
    return radius, area, point


def thin_field(fill: np.ndarray, thin: np.ndarray, upsample: int) -> np.ndarray:
    """The thin liquid as tubes and films on the marching grid: ((n - 1) * upsample + 1,) per axis.

    Sample (u i, u j, u k) is cell (i, j, k)'s centre. Each thin cell is a node of a
    skeleton joined to its liquid neighbours by paths of samples (axis by axis, so that
    marching cubes keeps them joined); a diagonal neighbour is joined only when no other
    liquid cell of their block already links the two. Each thin cell's tubes get the
    radius whose cross-section (or, alone, whose ball) times the skeleton samples it owns
    holds its fill, so the tubes carry the solver's volume however thin.
    """
    u = upsample
    shape = tuple((n - 1) * u + 1 for n in fill.shape)
    nodes = np.argwhere(thin)
    if len(nodes) == 0:
        return np.zeros(shape)
    liquid = fill > 0
    node_id = np.full(fill.shape, -1, dtype=np.int64)
    node_id[tuple(nodes.T)] = np.arange(len(nodes))
    owned = np.ones(len(nodes))  # skeleton samples each node owns: its own, then its paths'
    paths = []  # (first node, second node or -1, samples (m, L - 1, 3), L)
    for d in _OFFSETS:
        nb = nodes + d
        ok = liquid[tuple(nb.T)]
        other = node_id[tuple(nb.T)]
        ok &= (other < 0) | (tuple(d) > (0, 0, 0))  # a pair of thin cells once
        if np.abs(d).sum() > 1:  # diagonal: only where no third liquid cell of the block links them
            lo = np.minimum(nodes, nb)
            for c in np.ndindex(*(np.abs(d) + 1)):
                cell = lo + np.array(c)
                if np.any(np.all(cell == nodes, axis=1) | np.all(cell == nb, axis=1)):
                    continue
                ok &= ~liquid[tuple(cell.T)]
        if not ok.any():
            continue
        steps = [np.eye(3, dtype=np.int64)[a] * np.sign(d[a]) for a in range(3) for _ in range(u * abs(d[a]))]
        walk = np.cumsum(steps, axis=0)[:-1]  # (L - 1, 3): the samples between the two nodes
        a, b = np.nonzero(ok)[0], other[ok]
        paths.append((a, b, u * nodes[a][:, None, :] + walk[None], len(steps)))
        share = (len(steps) - 1) / 2.0
        np.add.at(owned, a, share)
        np.add.at(owned, b[b >= 0], share)
    films = _film_squares(liquid, thin) if u == 2 else []
    in_film = np.zeros(len(nodes), dtype=bool)
    for corners, _ in films:  # a film's face-centre sample is shared by its four cells
        for c in corners:
            ids = node_id[tuple(c.T)]
            np.add.at(owned, ids[ids >= 0], 0.25)
            in_film[ids[ids >= 0]] = True
    radius, area, point = _profile_tables(u)
    f = fill[tuple(nodes.T)] * u**3  # fill in samples^3
    alone = owned == 1.0
    r_node = np.where(alone, np.interp(f, point, radius), np.interp(f / owned, area, radius))
    # a film's samples make a sheet 2 R thick: R samples of it per sample holds half the fill
    r_node = np.where(in_film, np.minimum(0.5 * f / owned, radius[-1]), r_node)
    r_field = np.zeros(shape)
    np.maximum.at(r_field, tuple((u * nodes).T), r_node)
    for corners, centre in films:
        ids = np.stack([node_id[tuple(c.T)] for c in corners])  # (4, m)
        r = np.where(ids >= 0, r_node[np.maximum(ids, 0)], 0.0)
        r_mean = r.sum(axis=0) / np.maximum((ids >= 0).sum(axis=0), 1)
        np.maximum.at(r_field, tuple(centre.T), r_mean)
    for a, b, samples, length in paths:
        t = np.arange(1, length)
        r_a = r_node[a][:, None]
        r_b = np.where(b >= 0, r_node[np.maximum(b, 0)], r_node[a])[:, None]
        r = np.where(t < length / 2, r_a, np.where(t > length / 2, r_b, 0.5 * (r_a + r_b)))
        np.maximum.at(r_field, tuple(samples.reshape(-1, 3).T), r.ravel())
    # distances to the skeleton, only in the box it can reach
    reach = int(np.ceil(r_field.max())) + 2
    idx = np.argwhere(r_field > 0)
    lo = np.maximum(idx.min(axis=0) - reach, 0)
    hi = np.minimum(idx.max(axis=0) + reach + 1, shape)
    box = tuple(slice(l, h) for l, h in zip(lo, hi))
    r_box = r_field[box]
    dist, near = ndimage.distance_transform_edt(r_box == 0, return_indices=True)
    out = np.zeros(shape)
    out[box] = np.clip(0.5 + 0.5 * (r_box[tuple(near)] - dist), 0.0, 1.0)
    return out


def _film_squares(liquid: np.ndarray, thin: np.ndarray) -> list[tuple[list[np.ndarray], np.ndarray]]:
    """Squares of four liquid cells, one thin at least, with neither side a square of
    liquid too (a film a cell thick, not the inside of a block): per orientation, the
    four corner cells ((m, 3) each) and the face-centre samples ((m, 3), doubled grid)."""
    out = []
    for normal in range(3):
        a, b = [ax for ax in range(3) if ax != normal]
        ea, eb = np.eye(3, dtype=np.int64)[a], np.eye(3, dtype=np.int64)[b]
        full4 = np.logical_and.reduce(_square_corners(liquid, a, b))
        any_thin = np.logical_or.reduce(_square_corners(thin, a, b))
        side = np.zeros_like(full4)  # a square of liquid above or below it
        lo_s, hi_s = [slice(None)] * 3, [slice(None)] * 3
        lo_s[normal], hi_s[normal] = slice(0, -1), slice(1, None)
        side[tuple(lo_s)] |= full4[tuple(hi_s)]
        side[tuple(hi_s)] |= full4[tuple(lo_s)]
        corner = np.argwhere(full4 & any_thin & ~side)
        if len(corner):
            out.append(([corner, corner + ea, corner + eb, corner + ea + eb], 2 * corner + ea + eb))
    return out


def _square_corners(mask: np.ndarray, a: int, b: int) -> list[np.ndarray]:
    """The four corners of every square of cells in the a-b planes: 4 arrays one shorter along a and b."""
    n = mask.shape
    parts = []
    for da, db in ((0, 0), (1, 0), (0, 1), (1, 1)):
        s_ = [slice(None)] * 3
        s_[a] = slice(da, n[a] - 1 + da)
        s_[b] = slice(db, n[b] - 1 + db)
        parts.append(mask[tuple(s_)])
    return parts


def liquid_surface(
    fill: np.ndarray,
    origin_m,
    dx_m: float,
    solid: np.ndarray | None = None,
    sigma_cells: float = 0.7,
    upsample: int = 2,
    taubin_iterations: int = 20,
    crop_margin: int | None = CROP_MARGIN,
) -> trimesh.Trimesh:
    """The free surface as a closed triangle mesh in world metres (0 faces when dry).

    fill: (nx, ny, nz) fill fraction in [0, 1]; cell (i, j, k) is centred at
    origin_m + ((i, j, k) + 0.5) * dx_m. solid: optional (nx, ny, nz) bool obstacle cells.
    upsample: 1 or 2, the marching-cubes sampling per cell. Liquid touching the domain's
    faces is closed there (the field is padded with gas). crop_margin: the cells kept
    around the liquid's box (the same mesh as the whole grid's, at a fraction of the
    work); None works on the whole grid.
    """
    if upsample not in (1, 2):
        raise ValueError("upsample must be 1 or 2")
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    fill = np.asarray(fill)
    wet = np.nonzero(fill > 0)
    if not len(wet[0]):
        return empty
    # every step below reaches a few cells from the liquid: work on the box around it
    # (CROP_MARGIN cells of gas and walls all round), its corner at ``at`` (padded index)
    margin = max(fill.shape) if crop_margin is None else int(crop_margin)
    at = np.maximum(np.array([a.min() for a in wet]) - margin, 0)
    crop = tuple(slice(a, min(b.max() + margin + 1, n)) for a, b, n in zip(at, wet, fill.shape))
    raw = np.pad(np.asarray(fill[crop], dtype=np.float64), 1)
    thin = thin_liquid(raw)
    f = raw
    if solid is not None:
        f = extend_into_solid(f, np.pad(np.asarray(solid, dtype=bool)[crop], 1))
    f = np.where(thin, 0.0, f)  # thin liquid is drawn by its skeleton (thin_field)
    if f.max() < LEVEL and not thin.any():
        return empty
    if sigma_cells > 0:
        blurred = ndimage.gaussian_filter(f, sigma_cells, mode="constant", cval=0.0)
        # a liquid cell the blur would turn to gas (a stream or droplet a cell across) keeps its fill
        f = np.where((f >= LEVEL) & (blurred < LEVEL), f, blurred)
    # only the box around the liquid can hold the level set (a cell of gas all round)
    near = np.nonzero((f > 1e-3) | thin)
    lo = np.maximum(np.array([a.min() for a in near]) - 1, 0)
    hi = np.minimum(np.array([a.max() for a in near]) + 2, f.shape)
    box = tuple(slice(l, h) for l, h in zip(lo, hi))
    f, thin, raw = f[box], thin[box], raw[box]
    lo = lo + at  # the box's corner in the whole grid's padded index
    if upsample == 2:
        f = _midpoints(f)
    tubes = thin_field(raw, thin, upsample) if thin.any() else np.zeros_like(f)
    field = np.maximum(f, tubes)
    if field.max() <= LEVEL:
        return empty
    verts, faces, _, _ = marching_cubes(field, level=LEVEL, allow_degenerate=False)
    # padded index -> world: one cell of padding, cell centres at +0.5
    origin = np.asarray(origin_m, dtype=np.float64)
    mesh = trimesh.Trimesh(origin + (lo + verts / upsample - 0.5) * dx_m, faces[:, ::-1], process=True)
    if taubin_iterations > 0 and len(mesh.faces):
        grid = ((mesh.vertices - origin) / dx_m + 0.5 - lo) * upsample
        on_tube = ndimage.map_coordinates(tubes, grid.T, order=1) >= ndimage.map_coordinates(f, grid.T, order=1)
        _smooth(mesh, on_tube, taubin_iterations, dx_m / upsample)
    return mesh


def _midpoints(f: np.ndarray) -> np.ndarray:
    """Trilinear samples at the cell centres and every midpoint: 2n - 1 per axis."""
    out = f
    for axis in range(3):
        n = out.shape[axis]
        shape = list(out.shape)
        shape[axis] = 2 * n - 1
        up = np.empty(shape)
        even = [slice(None)] * 3
        odd = [slice(None)] * 3
        even[axis], odd[axis] = slice(0, None, 2), slice(1, None, 2)
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, n - 1), slice(1, n)
        up[tuple(even)] = out
        up[tuple(odd)] = 0.5 * (out[tuple(lo)] + out[tuple(hi)])
        out = up
    return out


def _smooth(mesh: trimesh.Trimesh, on_tube: np.ndarray, iterations: int, spacing_m: float) -> None:
    """Taubin's lambda|mu smoothing, in place, then the tubes given back what it took.

    Smoothing removes the sample grid's steps without shrinking a surface many samples
    across, but it does shrink a tube a few samples across. So each connected piece's
    volume is restored afterwards by moving its tube vertices (on_tube: (n,) bool) along
    their normals by the one offset that returns the piece to its volume before.
    spacing_m: the marching grid's sample spacing.
    """
    if not on_tube.any():
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=iterations)
        return
    faces = mesh.faces
    labels = _pieces(faces, len(mesh.vertices))
    before = _piece_volumes(mesh.vertices, faces, labels)
    trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=iterations)
    verts = mesh.vertices.view(np.ndarray).copy()
    for _ in range(3):  # the offset changes the area and the normals: later passes take up the rest
        tri = verts[faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # (m, 3): 2 x area x normal
        normals = np.zeros_like(verts)
        np.add.at(normals, faces.ravel(), np.repeat(cross, 3, axis=0))
        areas = np.linalg.norm(normals, axis=1) / 6.0  # a third of the faces around each vertex
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
        after = _piece_volumes(verts, faces, labels)
        tube_area = np.bincount(labels, weights=np.where(on_tube, areas, 0.0), minlength=len(after))
        offset = np.where(tube_area > 0, (before - after) / np.maximum(tube_area, 1e-30), 0.0)
        # at most half a sample a pass: a drop a sample across, smoothed to a point, stays one
        offset = np.clip(offset, -0.5 * spacing_m, 0.5 * spacing_m)
        verts += np.where(on_tube, offset[labels], 0.0)[:, None] * normals
    mesh.vertices = verts


def _pieces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(n_vertices,) the connected piece of the mesh each vertex belongs to."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)[1]


def _piece_volumes(verts: np.ndarray, faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Each connected piece's enclosed volume (signed: outward faces give it > 0)."""
    tri = verts[faces]
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    return np.bincount(labels[faces[:, 0]], weights=signed, minlength=labels.max() + 1)


def solver_surface(solver, parcels: dict, origin_m, dx_m: float, upsample: int = 2) -> trimesh.Trimesh:
    """A solver's liquid as a record draws it: the grid's surface (:func:`liquid_surface`
    of its fill, walls as solid) and ``parcels`` (:meth:`FreeSurfaceLBM.parcels`) as drops
    and stream tubes (:func:`pourgen.sim.parcel_mesh.parcel_mesh`)."""
    from pourgen.sim.lattice import CELL_SOLID
    from pourgen.sim.parcel_mesh import parcel_mesh

    grid = liquid_surface(solver.fill_fraction(), origin_m, dx_m, solid=solver.cell_types() == CELL_SOLID,
                          upsample=upsample)
    if not len(parcels["id"]):
        return grid
    drops = parcel_mesh(parcels)
    return trimesh.util.concatenate([m for m in (grid, drops) if len(m.faces)])
