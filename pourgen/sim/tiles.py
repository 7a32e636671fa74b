"""Active tiles: the free-surface step sweeps only the part of the grid near the liquid.

The interior of the padded grid (cells 1..n per axis) is cut into cubic tiles of
``size`` cells a side (the last tile of an axis may be cut short by the grid). A cell is
*occupied* when it holds liquid (fluid or interface) or any mass (a gas cell keeping
stranded mass, a wall cell holding the mass of the liquid it covered). A tile is *active*
when an occupied cell lies in it or within one cell of it. Every pass of a step reads and
writes only the cells of active tiles:

* a step changes only occupied cells and their neighbours (gas next to a cell filling up
  becomes interface, excess mass goes to liquid neighbours), so cells outside the active
  tiles are gas or solid with no mass, and the dense step would leave them as they are
  (tested: the tiled and dense steps agree bit for bit, :mod:`tests.sim.test_tiles`);
* the last pass of a step, which applies the conversions, marks the tiles around each
  cell occupied after it (:func:`mark_around`), and :func:`rebuild_list` turns the marks
  into the next step's list of active tiles, on the device, with no host round trip;
* anything else that changes the fields (the start, a checkpoint, an obstacle's move)
  rebuilds the marks from every cell (:func:`mark_all`), once.

The list is filled with atomic appends, in no fixed order; each cell is computed on its
own, so the order changes nothing (a CPU run stays bit-identical run to run).
"""

import taichi as ti

from pourgen.sim import lattice as L

#: tile edge in cells: measured on a real pour state by bench/bench_lbm.py (4 against 8).
DEFAULT_TILE = 4


def tile_counts(shape: tuple, size: int) -> tuple:
    """Tiles per axis for a padded grid ``shape`` (interior = shape - 2)."""
    return tuple(-(-(s - 2) // size) for s in shape)


class TileSet:
    """The tile fields of one padded grid shape, placed by ``fb`` (a ``ti.FieldsBuilder``).

    mark: (TX, TY, TZ) u8, 1 where the next step's tile is active (written by the passes,
    cleared by :func:`rebuild_list`); tiles: (TX * TY * TZ,) int32 linear tile indices of
    the active tiles, count: (1,) int32 their number."""

    def __init__(self, fb, shape: tuple, size: int) -> None:
        self.size = int(size)
        self.counts = tile_counts(shape, self.size)
        total = self.counts[0] * self.counts[1] * self.counts[2]
        self.mark = ti.field(ti.u8)
        self.tiles = ti.field(ti.i32)
        self.count = ti.field(ti.i32)
        fb.dense(ti.ijk, self.counts).place(self.mark)
        fb.dense(ti.i, total).place(self.tiles)
        fb.dense(ti.i, 1).place(self.count)


@ti.func
def occupied(fl, m):
    """Does a cell with flag ``fl`` and mass ``m`` need its tile and the tiles around it
    active (it holds liquid or mass)?"""
    return (fl & (L.FLUID | L.INTERFACE)) != 0 or m != 0.0


@ti.func
def _axis_tiles(c, n, size: ti.template(), periodic: ti.template()):
    """Tile indices along one axis of the cells c - 1 .. c + 1 (c interior, 1..n): the
    tile of c, and the one before / after where c lies on a tile's edge (wrapped on a
    periodic axis, none past a wall). Returns (lo, hi, wrap_lo, wrap_hi): tiles lo..hi,
    plus the last tile if wrap_lo, the first if wrap_hi."""
    nt = (n + size - 1) // size
    lo = (ti.max(c - 1, 1) - 1) // size
    hi = (ti.min(c + 1, n) - 1) // size
    wrap_lo = False
    wrap_hi = False
    if ti.static(periodic):
        wrap_lo = c == 1 and nt > 1 and hi != nt - 1
        wrap_hi = c == n and nt > 1 and lo != 0
    return lo, hi, wrap_lo, wrap_hi


@ti.func
def _mark_axis_range(mark: ti.template(), a0, a1, b0, b1, c0, c1):
    for a in range(a0, a1 + 1):
        for b in range(b0, b1 + 1):
            for c in range(c0, c1 + 1):
                if mark[a, b, c] == 0:  # most cells find their tiles marked: read first
                    mark[a, b, c] = ti.u8(1)


@ti.func
def mark_around(i, j, k, n, mark: ti.template(), size: ti.template(), periodic: ti.template()):
    """Mark the tiles holding padded cell (i, j, k) and its 26 neighbours (several
    threads may write the same 1: the result does not depend on their order)."""
    x0, x1, xl, xh = _axis_tiles(i, n[0], size, periodic[0])
    y0, y1, yl, yh = _axis_tiles(j, n[1], size, periodic[1])
    z0, z1, zl, zh = _axis_tiles(k, n[2], size, periodic[2])
    _mark_axis_range(mark, x0, x1, y0, y1, z0, z1)
    if ti.static(periodic[0] or periodic[1] or periodic[2]):
        nt = ti.Vector([mark.shape[0], mark.shape[1], mark.shape[2]])
        # the wrapped neighbours: each axis's range, or its far tile where it wraps
        for ax in ti.static(range(1, 8)):
            use = True
            r = ti.Vector([x0, x1, y0, y1, z0, z1])
            for a in ti.static(range(3)):
                if ti.static(ax & (1 << a)):
                    lo_w = (xl, yl, zl)[a]
                    hi_w = (xh, yh, zh)[a]
                    if lo_w:
                        r[2 * a] = nt[a] - 1
                        r[2 * a + 1] = nt[a] - 1
                    elif hi_w:
                        r[2 * a] = 0
                        r[2 * a + 1] = 0
                    else:
                        use = False
            if use:
                _mark_axis_range(mark, r[0], r[1], r[2], r[3], r[4], r[5])


@ti.func
def tile_origin(t, mark: ti.template(), size: ti.template()):
    """Padded index of the first cell of linear tile t."""
    tz = t % mark.shape[2]
    txy = t // mark.shape[2]
    return ti.Vector([1 + (txy // mark.shape[1]) * size, 1 + (txy % mark.shape[1]) * size,
                      1 + tz * size])


@ti.func
def tile_cell(origin, c, n, size: ti.template()):
    """Padded index of the c-th cell (k fastest) of the tile at ``origin``, and whether it
    lies inside the grid (the last tiles of an axis may be cut short)."""
    i = origin[0] + c // (size * size)
    j = origin[1] + (c // size) % size
    k = origin[2] + c % size
    return i, j, k, i <= n[0] and j <= n[1] and k <= n[2]


@ti.func
def each_active_cell(fn: ti.template(), n, mark: ti.template(), tiles: ti.template(),
                     count: ti.template(), size: ti.template(), loop3d: ti.template()):
    """Call ``fn(i, j, k)`` for every interior cell of the active tiles: on the CPU a
    thread per tile walking its cells k fastest (contiguous), on a GPU (``loop3d``) a
    thread per cell. Called at a kernel's top level, this is one parallel loop."""
    vol = ti.static(size * size * size)
    if ti.static(loop3d):
        for x in range(count[0] * vol):
            o = tile_origin(tiles[x // vol], mark, size)
            i, j, k, inside = tile_cell(o, x % vol, n, size)
            if inside:
                fn(i, j, k)
    else:
        for t in range(count[0]):
            o = tile_origin(tiles[t], mark, size)
            # the tile's cells, cut at the grid's far faces, k fastest
            for i in range(o[0], ti.min(o[0] + size, n[0] + 1)):
                for j in range(o[1], ti.min(o[1] + size, n[1] + 1)):
                    for k in range(o[2], ti.min(o[2] + size, n[2] + 1)):
                        fn(i, j, k)


@ti.func
def each_interior_cell(fn: ti.template(), n, loop3d: ti.template()):
    """Call ``fn(i, j, k)`` for every interior cell, as the dense kernels loop: a thread
    per (i, j) column walking k on the CPU, a thread per cell on a GPU (``loop3d``).
    Called at a kernel's top level, this is one parallel loop."""
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            fn(i, j, k)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                fn(i, j, k)


@ti.func
def rebuild_list(mark: ti.template(), tiles: ti.template(), count: ti.template()):
    """The marked tiles into tiles[0 : count[0]]; the marks cleared for the next step."""
    count[0] = 0
    # a range over the tiles, not a struct-for (whose list generation is several more
    # tasks a step)
    for t in range(mark.shape[0] * mark.shape[1] * mark.shape[2]):
        c = t % mark.shape[2]
        b = (t // mark.shape[2]) % mark.shape[1]
        a = t // (mark.shape[1] * mark.shape[2])
        if mark[a, b, c] != 0:
            tiles[ti.atomic_add(count[0], 1)] = t
            mark[a, b, c] = ti.u8(0)


@ti.kernel
def mark_all(flag: ti.template(), mass: ti.template(), mark: ti.template(), tiles: ti.template(),
             count: ti.template(), size: ti.template(), periodic: ti.template()):
    """The active tiles from every cell (after anything but a step changed the fields)."""
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
        for k in range(1, n[2] + 1):
            if occupied(flag[i, j, k], mass[i, j, k]):
                mark_around(i, j, k, n, mark, size, periodic)
    rebuild_list(mark, tiles, count)


@ti.kernel
def active_mask(mark: ti.template(), tiles: ti.template(), count: ti.template(),
                size: ti.template(), out: ti.types.ndarray(dtype=ti.u8, ndim=3)):
    """(nx, ny, nz) u8: 1 at the interior cells of the active tiles (for tests and the
    bench's active share)."""
    n = ti.Vector([out.shape[0], out.shape[1], out.shape[2]])
    vol = ti.static(size * size * size)
    for t in range(count[0]):
        o = tile_origin(tiles[t], mark, size)
        for c in range(vol):
            i, j, k, inside = tile_cell(o, c, n, size)
            if inside:
                out[i - 1, j - 1, k - 1] = ti.u8(1)
