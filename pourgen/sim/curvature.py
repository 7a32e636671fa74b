"""Interface curvature from the fill field, for surface tension in the free surface.

Surface tension enters the Koerner/Thuerey free surface as a pressure jump: the gas-side
distributions of an interface cell are reconstructed at the density
``rho_gas = 1 + 3 sigma kappa`` (lattice units, p = rho / 3) instead of the atmospheric 1,
where kappa = 1/R1 + 1/R2 is positive where the liquid is convex (a drop's inside is at
the higher pressure), see :func:`pourgen.sim.kernels.gas_density`.

The curvature is kappa = div n of the unit normal n pointing out of the liquid, by finite
differences of a smoothed fill (Bogner, Ruede & Harting, Phys. Rev. E 93, 043302, 2016,
their "finite-difference" method), in two passes per step:

* :func:`normals`: at every cell within one cell (26-neighbourhood) of an interface cell,
  n = -grad(S phi) / |grad(S phi)|, with S the binomial smoothing (1, 2, 1)^3 / 64 and the
  gradient the isotropic 27-point (Sobel) difference; both are separable and together a
  5 x 5 x 5 stencil, per axis [-1, -2, 0, 2, 1] / 8 across and (1, 4, 6, 4, 1) / 16 along.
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

Solid cells in a stencil take the fill (for the gradient) or the normal (for the
divergence) of the nearest non-solid cell towards the stencil's centre, along one axis
where possible: behind a flat wall they repeat the values in front of it, so a level
surface meeting a wall stays flat (a neutral, 90 degree contact). Taking the centre
cell's own value instead bends the fill's level sets at every wall: still water in a
tank then moved at 3.8 cm/s. Periodic axes wrap; the grid's padding is solid.

|kappa| is capped at ``KAPPA_MAX`` (a radius of one cell in both directions): sharper
features are not resolved, and their estimates are noise.
"""

import taichi as ti

from pourgen.sim import lattice as L

#: the largest |kappa| (1/cell): two principal radii of one cell.
KAPPA_MAX = 2.0
#: below this |grad phi| (1/cell) a cell has no meaningful normal (uniform fill around it).
GRAD_MIN = 1e-6

# 27-point isotropic difference (Sobel): weights 4, 2, 1 for face, edge, corner over 32
_OFFSETS = tuple((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                 if (a, b, c) != (0, 0, 0))
_SOBEL = {1: 4.0 / 32.0, 2: 2.0 / 32.0, 3: 1.0 / 32.0}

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


@ti.func
def _stand_in(flag: ti.template(), i, j, k, o, n, periodic: ti.template()):
    """Padded index of the cell whose value the cell at offset o of (i, j, k) gives: itself
    unless solid, else the first non-solid of o moved towards the centre along one axis
    (x, y, z; one step, then two), then along all axes at once (ending at the centre,
    which is never solid here). Behind a flat wall the first suffices: the wall's cells
    repeat the values in front of them (zero gradient through the wall)."""
    idx = _index(i, j, k, o, n, periodic)
    if flag[idx] & L.SOLID:
        found = False
        for a in ti.static(range(3)):
            q = o
            while not found and q[a] != 0:
                q[a] -= 1 if q[a] > 0 else -1
                cand = _index(i, j, k, q, n, periodic)
                if (flag[cand] & L.SOLID) == 0:
                    idx = cand
                    found = True
        q = o
        while not found and (q != 0).any():
            for a in ti.static(range(3)):
                if q[a] != 0:
                    q[a] -= 1 if q[a] > 0 else -1
            cand = _index(i, j, k, q, n, periodic)
            if (flag[cand] & L.SOLID) == 0:
                idx = cand
                found = True
    return idx


@ti.func
def _near_interface(i, j, k, n, flag: ti.template(), periodic: ti.template()):
    """Is the cell or one of its 26 neighbours an interface cell?"""
    near = (flag[i, j, k] & L.INTERFACE) != 0
    for o in ti.static(_OFFSETS):
        if flag[_index(i, j, k, ti.Vector(o), n, periodic)] & L.INTERFACE:
            near = True
    return near


@ti.func
def _smooth_weight(d):
    """(1, 4, 6, 4, 1) / 16 at d = -2..2."""
    return (6.0 - 1.5 * ti.abs(d) - 0.5 * d * d) / 16.0


@ti.func
def _diff_weight(d):
    """(-1, -2, 0, 2, 1) / 8 at d = -2..2: the central difference of the smoothing."""
    w = 0.0
    if d != 0:
        w = (1.0 if d > 0 else -1.0) * (3.0 - ti.abs(d)) / 8.0
    return w


@ti.func
def _normal_cell(i, j, k, n, flag: ti.template(), phi: ti.template(), normal: ti.template(),
                 periodic: ti.template()):
    fl = flag[i, j, k]
    if (fl & L.SOLID) == 0 and _near_interface(i, j, k, n, flag, periodic):
        g = ti.Vector([0.0, 0.0, 0.0])
        # a loop, not unrolled: 125 cells with stand-in searches compile to too much code
        for dx, dy, dz in ti.ndrange((-2, 3), (-2, 3), (-2, 3)):
            v = phi[_stand_in(flag, i, j, k, ti.Vector([dx, dy, dz]), n, periodic)]
            sx, sy, sz = _smooth_weight(dx), _smooth_weight(dy), _smooth_weight(dz)
            g += v * ti.Vector([_diff_weight(dx) * sy * sz, sx * _diff_weight(dy) * sz,
                                sx * sy * _diff_weight(dz)])
        norm = g.norm()
        nv = ti.Vector([0.0, 0.0, 0.0])
        if norm > GRAD_MIN:
            nv = -g / norm
        normal[i, j, k] = nv


@ti.kernel
def normals(flag: U8, phi: F32, normal: V3, periodic: ti.template(), loop3d: ti.template()):
    """Unit normals (out of the liquid) of the smoothed fill near interface cells.

    flag: (X, Y, Z) u8 padded cell flags; phi: (X, Y, Z) float32 fill; normal: (X, Y, Z)
    x 3 float32, written only within one cell of an interface cell (zero where the fill
    around is uniform), read only there by :func:`curvatures`.
    """
    n = ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _normal_cell(i, j, k, n, flag, phi, normal, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _normal_cell(i, j, k, n, flag, phi, normal, periodic)


@ti.func
def _curvature_cell(i, j, k, n, flag: ti.template(), normal: ti.template(),
                    curv: ti.template(), periodic: ti.template()):
    if flag[i, j, k] & L.INTERFACE:
        kappa = 0.0
        for o in ti.static(_OFFSETS):
            nv = normal[_stand_in(flag, i, j, k, ti.Vector(o), n, periodic)]
            kappa += ti.static(_SOBEL[abs(o[0]) + abs(o[1]) + abs(o[2])]) * (
                o[0] * nv[0] + o[1] * nv[1] + o[2] * nv[2])
        curv[i, j, k] = ti.min(ti.max(kappa, -KAPPA_MAX), KAPPA_MAX)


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
