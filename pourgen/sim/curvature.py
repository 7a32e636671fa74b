"""Interface curvature from the fill field, for surface tension in the free surface.

Surface tension enters the Koerner/Thuerey free surface as a pressure jump: the gas-side
distributions of an interface cell are reconstructed at the density
``rho_gas = 1 + 3 sigma kappa`` (lattice units, p = rho / 3) instead of the atmospheric 1,
where kappa = 1/R1 + 1/R2 is positive where the liquid is convex (a drop's inside is at
the higher pressure), see :func:`pourgen.sim.kernels.gas_density`.

The curvature is kappa = div n of the unit normal n pointing out of the liquid, by finite
differences of a smoothed fill (Bogner, Ruede & Harting, Phys. Rev. E 93, 043302, 2016,
their "finite-difference" method), in five passes per step (:func:`interface_curvature`),
one over the grid and four over lists of the cells that need them (an interface cell and
its neighbours are 1-3 % of a pour's grid):

* :func:`collect_interface`: the interface cells, listed (the one sweep: a flag per cell).
* :func:`mark_near`: the non-solid cells within one cell (26-neighbourhood) of an
  interface cell, listed once each and stamped with a number of this call's own.
* :func:`smooth_fill`: S phi, the binomial smoothing (1, 2, 1)^3 / 64 of the fill, there
  (elsewhere S phi = phi: the cells around are all liquid or all gas).
* :func:`normals`: at the same cells, n = -grad(S phi) / |grad(S phi)| by the isotropic
  27-point (Sobel) difference; the two together are the 5 x 5 x 5 stencil [-1, -2, 0, 2, 1]
  / 8 across and (1, 4, 6, 4, 1) / 16 along each axis, computed as two 27-point passes
  (54 reads per cell instead of 125).
* :func:`curvatures`: at interface cells, kappa = div n by the same 27-point difference of
  the neighbours' normals: the curvature of the smoothed fill's level set through the cell
  centre.

Each stencil reads its 27 cells directly, unrolled, where no wall is among them (most
cells); beside a wall it takes the wall's stand-ins (below). On the 128^3 bench pool
(0.9 % interface cells) the free-surface step with them runs 0.66x the plain step, against
0.53x when each pass ran over the whole grid (``make bench``). The lists are filled with
atomic appends, in no fixed order, but each cell's value is computed on its own, so a run
is bit-identical run to run.

Why this method: on voxelised spheres with exact fills it gives the mean curvature to
0.1 % at R = 4..16 cells with a 5-10 % scatter cell to cell; without the smoothing the
scatter is 11-16 % (growing with R: the unsmoothed fill's gradient noise does not shrink
with the curvature), and that scatter is what drives spurious currents. Moving each
estimate from the cell centre's level set to the interface (kappa / (1 - s kappa / 2),
s = 1/2 - phi) narrows the static scatter to 2-3 %, but in a running drop it amplified the
noise of nearly empty and nearly full cells: the spurious currents grew to a third of the
capillary speed instead of decaying. A local surface fit (Bogner et al.'s triangulation /
paraboloid fit) needs a per-cell least-squares fit over a varying set of neighbours: more
code and branching per cell for no better mean at these radii.

Walls: a neutral, 90 degree contact angle, in the manner of Bogner's dissertation (2017,
sec. 4.4.2.1) and waLBerla's free-surface code (fill reflected into obstacle cells, the
normal at the wall extrapolated to the contact angle): a wall mirrors the liquid.
In each 27-point stencil a solid neighbour takes the value of the open cell it mirrors:
its offset moved back towards the centre along the fewest axes that reach an open cell
(one axis at a flat wall, two at an edge where two walls meet). The fill behind the wall
is the fill in front of it (zero gradient through the wall), and a normal behind it is the
normal in front with its components across the wall reversed, as the mirror image of a
surface has them. A level surface meeting walls is then exactly level (kappa 0 to
rounding, edges included), and half a sphere centred on a wall has the whole sphere's
curvature at the contact line. Measured against the earlier treatment (solid cells took
the nearest open cell along one axis, else the centre's own fill, and normals unreflected):
at the vertical edges of a tank, where no single axis reaches an open cell, the top layer's
fill of 0.99 read as a concave corner (kappa -0.036 per cell), which pulled still water up
the corners into new interface cells, 2.35 cm/s after 0.2 s (now 2.3 mm/s, as without
surface tension); a half sphere against a wall had 0.70-0.74 of its curvature next to the
wall. Periodic axes wrap; the grid's padding is solid.

|kappa| is capped at ``KAPPA_MAX`` (a radius of one cell in both directions): sharper
features are not resolved, and their estimates are noise.
"""

import taichi as ti

from pourgen.sim import lattice as L

#: the largest |kappa| (1/cell): two principal radii of one cell.
KAPPA_MAX = 2.0
#: below this |grad phi| (1/cell) a cell has no meaningful normal (uniform fill around it).
GRAD_MIN = 1e-6

F32 = U8 = V3 = I32 = ti.template()


@ti.func
def _at(i, d, n, periodic: ti.template()):
    """Padded index i + d (|d| <= 2) along an axis of n interior cells: wrapped when
    periodic, else clamped into the solid padding."""
    a = i + d
    if ti.static(periodic):
        a = (a - 1 + 2 * n) % n + 1
    else:
        a = ti.min(ti.max(a, 0), n + 1)
    return a


@ti.func
def _index(i, j, k, o, n, periodic: ti.template()):
    return ti.Vector([_at(i, o[0], n[0], periodic[0]), _at(j, o[1], n[1], periodic[1]),
                      _at(k, o[2], n[2], periodic[2])])


# the axis subsets of a neighbour offset to move back to the centre, fewest first
_SHRINK = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 1, 1))


@ti.func
def _stand_in(flag: ti.template(), i, j, k, o, n, periodic: ti.template()):
    """The cell whose value stands in for the neighbour at offset o (each |o_a| <= 1) of
    (i, j, k), and the wall's reflection: returns (padded index, flip), flip (3,) +-1.

    A non-solid neighbour stands for itself (flip all +1). A solid one is mirrored out of
    the wall: o's components are moved back to the centre, the fewest axes first (x, y,
    z among equals), until the cell is not solid; the axes moved are those the wall
    crosses (one at a flat wall, two at an edge where two walls meet; the centre itself is
    never solid here). So the fill behind a wall is the fill in front of it (zero gradient
    through the wall), and a normal behind it is the one in front with its components
    across the wall reversed (flip -1): a surface meeting a wall at 90 degrees, the
    neutral contact angle, gets no curvature from the wall."""
    idx = _index(i, j, k, o, n, periodic)
    flip = ti.Vector([1.0, 1.0, 1.0])
    if flag[idx] & L.SOLID:
        found = False
        for sh in ti.static(_SHRINK):
            keep = ti.Vector([1 - sh[0], 1 - sh[1], 1 - sh[2]])
            cand = _index(i, j, k, o * keep, n, periodic)
            if not found and (flag[cand] & L.SOLID) == 0:
                found = True
                idx = cand
                for a in ti.static(range(3)):
                    if ti.static(sh[a]):
                        if o[a] != 0:
                            flip[a] = -1.0
    return idx, flip


@ti.func
def _weight(dx, dy, dz):
    """2^(3 - |dx| - |dy| - |dz|): the 27-point binomial weights (1, 2, 1)^3 (sum 64), and
    times the offset / 32 the isotropic (Sobel) difference, 4, 2, 1 for face, edge and
    corner neighbours."""
    return ti.cast(1 << (3 - (ti.abs(dx) + ti.abs(dy) + ti.abs(dz))), ti.f32)


@ti.func
def _cell(c, shape):
    """Padded (i, j, k) of linear index c = (i * Y + j) * Z + k."""
    k = c % shape[2]
    ij = c // shape[2]
    return ti.Vector([ij // shape[1], ij % shape[1], k])


@ti.func
def _open_around(c, s, flag: ti.template()):
    """Can the 27-point stencil of padded cell c read its cells directly: c two or more
    cells from the grid's edge (c + o, |o_a| <= 1, interior: no clamping or wrapping) and
    no wall among them (no stand-ins)? Else the stencil takes :func:`_stand_in`'s cells."""
    seen = ti.u8(L.SOLID)
    if (c[0] >= 2 and c[0] <= s[0] - 3 and c[1] >= 2 and c[1] <= s[1] - 3
            and c[2] >= 2 and c[2] <= s[2] - 3):
        seen = ti.u8(0)
        for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
            seen |= flag[c + ti.Vector([dx, dy, dz])]
    return (seen & L.SOLID) == 0


@ti.func
def _smoothed(i, phi: ti.template(), smooth: ti.template(), stamp: ti.template(), sid):
    """S phi at padded cell i (not solid): the smoothed fill where :func:`smooth_fill` wrote
    it this call (stamp sid), else phi (all liquid or all gas around: smoothing would not
    change it)."""
    v = phi[i]
    if stamp[i] == sid:
        v = smooth[i]
    return v


@ti.func
def collect_at(i, j, k, flag: ti.template(), cells: ti.template(), count: ti.template()):
    """List padded cell (i, j, k) in cells[0 : count[0]] if it is an interface cell."""
    if flag[i, j, k] & L.INTERFACE:
        cells[ti.atomic_add(count[0], 1)] = (i * flag.shape[1] + j) * flag.shape[2] + k


@ti.kernel
def collect_interface(flag: U8, cells: I32, count: I32, loop3d: ti.template()):
    """The interface cells' linear padded indices into cells[0 : count[0]] (in no fixed
    order: every later pass computes each cell on its own).

    flag: (X, Y, Z) u8 padded cell flags; cells: (X * Y * Z,) int32; count: (2,) int32.
    """
    count[0] = 0
    s = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, s[0] - 1), (1, s[1] - 1), (1, s[2] - 1)):
            collect_at(i, j, k, flag, cells, count)
    else:
        for i, j in ti.ndrange((1, s[0] - 1), (1, s[1] - 1)):
            for k in range(1, s[2] - 1):
                collect_at(i, j, k, flag, cells, count)


@ti.func
def mark_near_at(t, flag: ti.template(), cells: ti.template(), near: ti.template(),
                 count: ti.template(), stamp: ti.template(), sid, periodic: ti.template()):
    """List (and stamp ``sid``) the non-solid cells around the t-th interface cell that no
    other has listed yet (one iteration of :func:`mark_near`)."""
    s = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = s - 2
    c = _cell(cells[t], s)
    for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
        idx = _index(c[0], c[1], c[2], ti.Vector([dx, dy, dz]), n, periodic)
        # the padding is solid; a plain read first spares most atomics (a near cell
        # is seen from up to 27 interface cells)
        if (flag[idx] & L.SOLID) == 0 and stamp[idx] != sid:
            if ti.atomic_max(stamp[idx], sid) != sid:
                near[ti.atomic_add(count[1], 1)] = (idx[0] * s[1] + idx[1]) * s[2] + idx[2]


@ti.kernel
def mark_near(flag: U8, cells: I32, near: I32, count: I32, stamp: I32, sid: ti.i32,
              periodic: ti.template()):
    """The non-solid cells within one cell (26-neighbourhood or itself) of an interface
    cell, each once, into near[0 : count[1]], each stamped ``sid`` (a number this call
    only: no field is cleared between calls).

    cells, count: after :func:`collect_interface`; near: (X * Y * Z,) int32; stamp: (X,
    Y, Z) int32, below sid everywhere before the call.
    """
    count[1] = 0
    for t in range(count[0]):
        mark_near_at(t, flag, cells, near, count, stamp, sid, periodic)


@ti.func
def smooth_at(t, flag: ti.template(), phi: ti.template(), near: ti.template(),
              smooth: ti.template(), periodic: ti.template()):
    """S phi at the t-th near cell (one iteration of :func:`smooth_fill`)."""
    s = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = s - 2
    c = _cell(near[t], s)
    acc = 0.0
    if _open_around(c, s, flag):  # unrolled, the neighbours read directly
        for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
            acc += _weight(dx, dy, dz) * phi[c + ti.Vector([dx, dy, dz])]
    else:  # walls mirror the liquid: the loop with stand-ins (the same sum in the same
        # order where no wall is near)
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            src, _ = _stand_in(flag, c[0], c[1], c[2], ti.Vector([dx, dy, dz]), n, periodic)
            acc += _weight(dx, dy, dz) * phi[src]
    smooth[c] = acc / 64.0


@ti.kernel
def smooth_fill(flag: U8, phi: F32, near: I32, count: I32, smooth: F32,
                periodic: ti.template()):
    """S phi, the fill smoothed by (1, 2, 1)^3 / 64, at the cells :func:`mark_near` listed.

    smooth: (X, Y, Z) float32, written there only (elsewhere S phi = phi,
    :func:`_smoothed`).
    """
    for t in range(count[1]):
        smooth_at(t, flag, phi, near, smooth, periodic)


@ti.func
def normal_at(t, flag: ti.template(), phi: ti.template(), near: ti.template(),
              smooth: ti.template(), stamp: ti.template(), sid, normal: ti.template(),
              periodic: ti.template()):
    """The unit normal at the t-th near cell (one iteration of :func:`normals`)."""
    s = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = s - 2
    c = _cell(near[t], s)
    g = ti.Vector([0.0, 0.0, 0.0])
    if _open_around(c, s, flag):
        for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
            if ti.static(dx != 0 or dy != 0 or dz != 0):  # the centre's weight is 0
                o = ti.Vector([dx, dy, dz])
                g += (_weight(dx, dy, dz) / 32.0 * _smoothed(c + o, phi, smooth, stamp, sid)) * o
    else:
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            o = ti.Vector([dx, dy, dz])
            src, _ = _stand_in(flag, c[0], c[1], c[2], o, n, periodic)
            g += (_weight(dx, dy, dz) / 32.0 * _smoothed(src, phi, smooth, stamp, sid)) * o
    norm = g.norm()
    nv = ti.Vector([0.0, 0.0, 0.0])
    if norm > GRAD_MIN:
        nv = -g / norm
    normal[c] = nv


@ti.kernel
def normals(flag: U8, phi: F32, near: I32, count: I32, smooth: F32, stamp: I32, sid: ti.i32,
            normal: V3, periodic: ti.template()):
    """Unit normals (out of the liquid) of the smoothed fill at the listed near cells.

    smooth: after :func:`smooth_fill`; normal: (X, Y, Z) x 3 float32, written at the
    near cells (zero where the fill around is uniform), the only cells
    :func:`curvatures` reads.
    """
    for t in range(count[1]):
        normal_at(t, flag, phi, near, smooth, stamp, sid, normal, periodic)


@ti.func
def curvature_at(t, flag: ti.template(), cells: ti.template(), normal: ti.template(),
                 curv: ti.template(), periodic: ti.template()):
    """kappa at the t-th interface cell (one iteration of :func:`curvatures`)."""
    s = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = s - 2
    c = _cell(cells[t], s)
    kappa = 0.0
    if _open_around(c, s, flag):
        for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
            if ti.static(dx != 0 or dy != 0 or dz != 0):
                nv = normal[c + ti.Vector([dx, dy, dz])]
                kappa += _weight(dx, dy, dz) / 32.0 * (dx * nv[0] + dy * nv[1] + dz * nv[2])
    else:
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            src, flip = _stand_in(flag, c[0], c[1], c[2], ti.Vector([dx, dy, dz]), n, periodic)
            nv = normal[src] * flip
            kappa += _weight(dx, dy, dz) / 32.0 * (dx * nv[0] + dy * nv[1] + dz * nv[2])
    curv[c] = ti.min(ti.max(kappa, -KAPPA_MAX), KAPPA_MAX)


@ti.kernel
def curvatures(flag: U8, cells: I32, count: I32, normal: V3, curv: F32,
               periodic: ti.template()):
    """kappa = 1/R1 + 1/R2 (1/cell, > 0 where the liquid is convex) at the interface cells
    :func:`collect_interface` listed.

    normal: after :func:`normals`; curv: (X, Y, Z) float32, written at interface cells
    only (the only cells whose gas density reads it).
    """
    for t in range(count[0]):
        curvature_at(t, flag, cells, normal, curv, periodic)


class Scratch:
    """The passes' working fields for one padded grid shape: the interface and near-cell
    lists (int32, a cell each at most), their lengths and the near stamps (int32 per
    cell): 12 bytes per cell, placed by ``fb`` (a ``ti.FieldsBuilder``) beside the solver's
    fields."""

    #: stamps handed out in this process, rising: a stamp left in a reused field by any
    #: earlier call is below every later call's, so no field needs clearing.
    _next_stamp = 0

    def __init__(self, fb, shape: tuple) -> None:
        cells = shape[0] * shape[1] * shape[2]
        self.cells, self.near, self.count, self.stamp = (ti.field(ti.i32) for _ in range(4))
        fb.dense(ti.i, cells).place(self.cells)
        fb.dense(ti.i, cells).place(self.near)
        fb.dense(ti.i, 2).place(self.count)
        fb.dense(ti.ijk, shape).place(self.stamp)

    @classmethod
    def stamp_id(cls) -> int:
        cls._next_stamp += 1
        return cls._next_stamp


def interface_curvature(flag, phi, normal, curv, scratch: Scratch, periodic: tuple,
                        loop3d: bool) -> None:
    """The passes in order: ``curv`` (X, Y, Z) float32 ends with kappa at interface cells;
    at the other cells near them it holds the smoothed fill, its scratch use in between
    (no other cell's curvature is read), and elsewhere what it held before. One sweep
    over the grid (the flags, to list the interface cells); the rest runs over the
    interface cells and their neighbours only (1-3 % of a pour's grid)."""
    sid = Scratch.stamp_id()
    cells, near, count, stamp = scratch.cells, scratch.near, scratch.count, scratch.stamp
    collect_interface(flag, cells, count, loop3d)
    mark_near(flag, cells, near, count, stamp, sid, periodic)
    smooth_fill(flag, phi, near, count, curv, periodic)
    normals(flag, phi, near, count, curv, stamp, sid, normal, periodic)
    curvatures(flag, cells, count, normal, curv, periodic)
