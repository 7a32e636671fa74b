"""Interface curvature from the fill field, for surface tension in the free surface.

Surface tension enters the Koerner/Thuerey free surface as a pressure jump: the gas-side
distributions of an interface cell are reconstructed at the density
``rho_gas = 1 + 3 sigma kappa`` (lattice units, p = rho / 3) instead of the atmospheric 1,
where kappa = 1/R1 + 1/R2 is positive where the liquid is convex (a drop's inside is at
the higher pressure), see :func:`pourgen.sim.kernels.gas_density`.

The curvature is kappa = div n of the unit normal n pointing out of the liquid, by finite
differences of a smoothed fill (Bogner, Ruede & Harting, Phys. Rev. E 93, 043302, 2016,
their "finite-difference" method), in four passes per step (:func:`interface_curvature`):

* :func:`mark_near`: the cells within one cell (26-neighbourhood) of an interface cell.
* :func:`smooth_fill`: S phi, the binomial smoothing (1, 2, 1)^3 / 64 of the fill, there
  (elsewhere S phi = phi).
* :func:`normals`: at the same cells, n = -grad(S phi) / |grad(S phi)| by the isotropic
  27-point (Sobel) difference; the two together are the 5 x 5 x 5 stencil [-1, -2, 0, 2, 1]
  / 8 across and (1, 4, 6, 4, 1) / 16 along each axis, computed as two 27-point passes
  (54 reads per cell instead of 125).
* :func:`curvatures`: at interface cells, kappa = div n by the same 27-point difference of
  the neighbours' normals: the curvature of the smoothed fill's level set through the cell
  centre.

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

F32 = U8 = V3 = ti.template()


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
def _interior(a, n, periodic: ti.template()):
    """Is padded index a (from :func:`_at`) an interior cell (not the padding)?"""
    inside = True
    if ti.static(not periodic):
        inside = a >= 1 and a <= n
    return inside


@ti.func
def _mark_plane_cell(i, j, k, n, flag: ti.template(), near: ti.template(),
                     periodic: ti.template()):
    # an interface cell among the 9 of the (x, y) square around the cell
    m = 0.0
    for dx, dy in ti.static(ti.ndrange((-1, 2), (-1, 2))):
        a, b = _at(i, dx, n[0], periodic[0]), _at(j, dy, n[1], periodic[1])
        if flag[a, b, k] & L.INTERFACE:
            m = 1.0
    near[i, j, k][0] = m


@ti.func
def _mark_column_cell(i, j, k, n, near: ti.template(), periodic: ti.template()):
    # ... among the three squares of the cube around the cell
    m = 0.0
    for dz in ti.static(range(-1, 2)):
        c = _at(k, dz, n[2], periodic[2])
        if _interior(c, n[2], periodic[2]) and near[i, j, c][0] > 0.5:
            m = 1.0
    near[i, j, k][1] = m
    return m > 0.5


@ti.func
def _is_near(i, j, k, near: ti.template()):
    """Is an interface cell within one cell (26-neighbourhood or itself)? (After
    :func:`smooth_fill`.)"""
    return near[i, j, k][1] > 0.5


@ti.func
def _weight(dx, dy, dz):
    """2^(3 - |dx| - |dy| - |dz|): the 27-point binomial weights (1, 2, 1)^3 (sum 64), and
    times the offset / 32 the isotropic (Sobel) difference, 4, 2, 1 for face, edge and
    corner neighbours."""
    return ti.cast(1 << (3 - (ti.abs(dx) + ti.abs(dy) + ti.abs(dz))), ti.f32)


@ti.func
def _smooth_cell(i, j, k, n, flag: ti.template(), phi: ti.template(), near: ti.template(),
                 smooth: ti.template(), periodic: ti.template()):
    is_near = _mark_column_cell(i, j, k, n, near, periodic)
    if (flag[i, j, k] & L.SOLID) == 0:
        v = phi[i, j, k]
        # away from the interface the neighbourhood is all liquid or all gas: S phi = phi
        if is_near:
            acc = 0.0
            # loops, not unrolled: 27 cells with stand-in searches compile to much code
            for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
                src, _ = _stand_in(flag, i, j, k, ti.Vector([dx, dy, dz]), n, periodic)
                acc += _weight(dx, dy, dz) * phi[src]
            v = acc / 64.0
        smooth[i, j, k] = v


@ti.func
def _normal_cell(i, j, k, n, flag: ti.template(), smooth: ti.template(), normal: ti.template(),
                 periodic: ti.template()):
    # normal holds the near-interface marks until written here (this cell's only)
    if (flag[i, j, k] & L.SOLID) == 0 and _is_near(i, j, k, normal):
        g = ti.Vector([0.0, 0.0, 0.0])
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            o = ti.Vector([dx, dy, dz])
            src, _ = _stand_in(flag, i, j, k, o, n, periodic)
            g += (_weight(dx, dy, dz) / 32.0 * smooth[src]) * o
        norm = g.norm()
        nv = ti.Vector([0.0, 0.0, 0.0])
        if norm > GRAD_MIN:
            nv = -g / norm
        normal[i, j, k] = nv


@ti.func
def _curvature_cell(i, j, k, n, flag: ti.template(), normal: ti.template(),
                    curv: ti.template(), periodic: ti.template()):
    if flag[i, j, k] & L.INTERFACE:
        kappa = 0.0
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            src, flip = _stand_in(flag, i, j, k, ti.Vector([dx, dy, dz]), n, periodic)
            nv = normal[src] * flip
            kappa += _weight(dx, dy, dz) / 32.0 * (dx * nv[0] + dy * nv[1] + dz * nv[2])
        curv[i, j, k] = ti.min(ti.max(kappa, -KAPPA_MAX), KAPPA_MAX)


@ti.kernel
def mark_near(flag: U8, near: V3, periodic: ti.template(), loop3d: ti.template()):
    """The first half of marking the cells within one cell (26-neighbourhood or itself) of
    an interface cell, separably (9 + 3 reads per cell instead of 27): near[..][0] = 1
    where an interface cell lies in the cell's (x, y) square of 9, else 0, at every
    interior cell; :func:`smooth_fill` completes the marks along z.

    flag: (X, Y, Z) u8 padded cell flags; near: (X, Y, Z) x 3 float32 (the normal field,
    which :func:`normals` then overwrites where it is marked).
    """
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _mark_plane_cell(i, j, k, n, flag, near, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _mark_plane_cell(i, j, k, n, flag, near, periodic)


@ti.kernel
def smooth_fill(flag: U8, phi: F32, near: V3, smooth: F32, periodic: ti.template(),
                loop3d: ti.template()):
    """S phi, the fill smoothed by (1, 2, 1)^3 / 64, at every non-solid cell.

    flag: (X, Y, Z) u8 padded cell flags; phi: (X, Y, Z) float32 fill; near: after
    :func:`mark_near`; its near[..][1] is set here at every interior cell, 1 within one
    cell of an interface cell, else 0; smooth: (X, Y, Z) float32, written at non-solid
    cells (phi itself where unmarked, where smoothing would not change it).
    """
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _smooth_cell(i, j, k, n, flag, phi, near, smooth, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _smooth_cell(i, j, k, n, flag, phi, near, smooth, periodic)


@ti.kernel
def normals(flag: U8, smooth: F32, normal: V3, periodic: ti.template(), loop3d: ti.template()):
    """Unit normals (out of the liquid) of the smoothed fill near interface cells.

    flag as in :func:`smooth_fill`; smooth: its output; normal: (X, Y, Z) x 3 float32
    holding :func:`mark_near`'s marks, written at the marked cells (zero where the fill
    around is uniform), the only cells :func:`curvatures` reads.
    """
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _normal_cell(i, j, k, n, flag, smooth, normal, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _normal_cell(i, j, k, n, flag, smooth, normal, periodic)


@ti.kernel
def curvatures(flag: U8, normal: V3, curv: F32, periodic: ti.template(),
               loop3d: ti.template()):
    """kappa = 1/R1 + 1/R2 (1/cell, > 0 where the liquid is convex) at interface cells.

    flag, normal as in :func:`normals` (run first); curv: (X, Y, Z) float32, written
    at interface cells only (the only cells whose gas density reads it).
    """
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _curvature_cell(i, j, k, n, flag, normal, curv, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _curvature_cell(i, j, k, n, flag, normal, curv, periodic)


def interface_curvature(flag, phi, normal, curv, periodic: tuple, loop3d: bool) -> None:
    """The passes in order: ``curv`` (X, Y, Z) float32 ends with kappa at interface cells;
    elsewhere it holds the smoothed fill, its scratch use in between (no other cell's
    curvature is read), as ``normal`` holds the near-interface marks until the normals
    replace them. Fields as in :func:`smooth_fill` and :func:`normals`."""
    mark_near(flag, normal, periodic, loop3d)
    smooth_fill(flag, phi, normal, curv, periodic, loop3d)
    normals(flag, curv, normal, periodic, loop3d)
    curvatures(flag, normal, curv, periodic, loop3d)
