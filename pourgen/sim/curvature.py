"""Interface curvature from the fill field, for surface tension in the free surface.

Surface tension enters the Koerner/Thuerey free surface as a pressure jump: the gas-side
distributions of an interface cell are reconstructed at the density
``rho_gas = 1 + 3 sigma kappa`` (lattice units, p = rho / 3) instead of the atmospheric 1,
where kappa = 1/R1 + 1/R2 is positive where the liquid is convex (a drop's inside is at
the higher pressure), see :func:`gas_density`.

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

Solid cells take the fill (for the gradient) or the normal (for the divergence) of the
cell whose value is being computed, so they add no gradient: a neutral (90 degree)
contact with walls. Periodic axes wrap; the grid's padding is solid.

|kappa| is capped at ``KAPPA_MAX`` (a radius of one cell in both directions): sharper
features are not resolved, and their estimates are noise.
"""

import taichi as ti

from pourgen.sim import lattice as L

#: the largest |kappa| (1/cell): two principal radii of one cell.
KAPPA_MAX = 2.0
#: below this |grad phi| (1/cell) a cell has no meaningful normal (uniform fill around it).
GRAD_MIN = 1e-6

_D = (-1.0 / 8.0, -2.0 / 8.0, 0.0, 2.0 / 8.0, 1.0 / 8.0)  # smoothed central difference
_S = (1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0)  # smoothing along
# 27-point isotropic difference (Sobel): weights 4, 2, 1 for face, edge, corner over 32
_OFFSETS = tuple((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                 if (a, b, c) != (0, 0, 0))
_SOBEL = {1: 4.0 / 32.0, 2: 2.0 / 32.0, 3: 1.0 / 32.0}

F32 = U8 = V3 = ti.template()


@ti.func
def _at(i, d: ti.template(), n, periodic: ti.template()):
    """Padded index i + d (|d| <= 2) along an axis of n interior cells: wrapped when
    periodic, else clamped into the solid padding."""
    a = i + d
    if ti.static(periodic):
        a = (a - 1 + 2 * n) % n + 1
    else:
        a = ti.min(ti.max(a, 0), n + 1)
    return a


@ti.func
def _near_interface(i, j, k, n, flag: ti.template(), periodic: ti.template()):
    """Is the cell or one of its 26 neighbours an interface cell?"""
    near = (flag[i, j, k] & L.INTERFACE) != 0
    for o in ti.static(_OFFSETS):
        a = _at(i, o[0], n[0], periodic[0])
        b = _at(j, o[1], n[1], periodic[1])
        c = _at(k, o[2], n[2], periodic[2])
        if flag[a, b, c] & L.INTERFACE:
            near = True
    return near


@ti.func
def _normal_cell(i, j, k, n, flag: ti.template(), phi: ti.template(), normal: ti.template(),
                 periodic: ti.template()):
    fl = flag[i, j, k]
    if (fl & L.SOLID) == 0 and _near_interface(i, j, k, n, flag, periodic):
        own = phi[i, j, k]
        g = ti.Vector([0.0, 0.0, 0.0])
        for dy in ti.static(range(-2, 3)):
            for dz in ti.static(range(-2, 3)):
                b = _at(j, dy, n[1], periodic[1])
                c = _at(k, dz, n[2], periodic[2])
                row_d = 0.0  # difference along x of this row
                row_s = 0.0  # smoothing along x of this row
                for dx in ti.static(range(-2, 3)):
                    a = _at(i, dx, n[0], periodic[0])
                    v = phi[a, b, c]
                    if flag[a, b, c] & L.SOLID:
                        v = own
                    if ti.static(dx != 0):
                        row_d += _D[dx + 2] * v
                    row_s += _S[dx + 2] * v
                g[0] += _S[dy + 2] * _S[dz + 2] * row_d
                if ti.static(dy != 0):
                    g[1] += _D[dy + 2] * _S[dz + 2] * row_s
                if ti.static(dz != 0):
                    g[2] += _S[dy + 2] * _D[dz + 2] * row_s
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
        own = normal[i, j, k]
        kappa = 0.0
        for o in ti.static(_OFFSETS):
            a = _at(i, o[0], n[0], periodic[0])
            b = _at(j, o[1], n[1], periodic[1])
            c = _at(k, o[2], n[2], periodic[2])
            nv = normal[a, b, c]
            if flag[a, b, c] & L.SOLID:
                nv = own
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


@ti.func
def gas_density(curv: ti.template(), i, j, k, sigma, tension: ti.template()):
    """Density the gas-side distributions of interface cell (i, j, k) are rebuilt from:
    the atmosphere's 1 plus the Laplace pressure jump 3 sigma kappa (p = rho / 3), with
    sigma the lattice surface tension. Without surface tension the curvature field is
    not read."""
    rho = 1.0
    if ti.static(tension):
        rho += 3.0 * sigma * curv[i, j, k]
    return rho
