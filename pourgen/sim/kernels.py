"""Taichi kernels of the free-surface LBM (see :mod:`pourgen.sim.solver` for the method).

Every kernel takes its arrays as taichi fields (template arguments: taichi compiles a
kernel per field layout and keeps it in its offline cache, so a grid size is compiled
once per machine; fields run about twice as fast as ndarrays here) and reads the grid
size from their shapes. Arrays are padded by one cell on every side: interior cells are
1..n per axis, the padding is solid wall (or, along periodic axes, never read: indices
wrap).

Each kernel writes only its own cell, and reads only neighbour values the kernel does not
change, or flag bits that read the same before and after the change: results do not
depend on the order threads run in (bit-identical runs on the CPU). The one shared write,
the blow-up flag, is an atomic minimum (the first bad step), the same in any order.

Each scalar array is a dense field of its own, so a pass over flags moves one byte per
cell. The two distribution buffers are separate fields: stream_collide is compiled once
per direction (fsrc, fdst), with constant addresses. How the 19 values of a cell are laid
out is the solver's choice (:data:`pourgen.sim.solver.SOA_BY_ARCH`,
:data:`pourgen.sim.solver.CELL_ORDER`); the kernels index them the same way either way,
one direction at a time (:func:`load19`, :func:`store19`).

The per-step kernels take ``loop3d``: False runs a thread per (i, j) column walking k (the
CPU's layout: few threads, each streaming along the contiguous axis), True a thread per
cell (what a GPU needs to fill its cores: 128^2 columns are 16k threads, 128^3 cells 2M).
The two agree to float32 rounding: the compiler schedules their arithmetic differently.
"""

import taichi as ti

from pourgen.sim import lattice as L

_C = L.C
_W = L.W
_OPP = L.OPP

# field arguments: (X, Y, Z) x 19 float32 distributions (one buffer), (X, Y, Z) u8
# flags, (X, Y, Z) float32 scalars, (X, Y, Z) x 3 float32 wall velocity, (1,) int32
F19 = U8 = F32 = V3 = I32 = ti.template()

#: fill offset for interface conversions (Thuerey 2007): avoids flickering cells.
KAPPA = 1e-3
#: an interface cell without fluid neighbours and below this fill empties (lonely cell).
LONELY_FILL = 0.1
#: a fluid/interface density outside this range (or NaN) is a blow-up.
RHO_MIN, RHO_MAX = 0.2, 5.0
#: lattice speed cap: faster cells are slowed to it (only runaway cells reach it; the
#: speed scale of the Units maps to 0.1).
SPEED_LIMIT = 0.25
#: a fluid cell keeps a mass-density difference below this (float32 rounding noise).
ROUNDING_EXCESS = 1e-6

OBST_NONE = 0
OBST_STATIC = 1  # static obstacles and the domain wall


@ti.func
def load19(f: ti.template(), i, j, k):
    """The 19 values of cell (i, j, k), read one direction at a time.

    Every access to the distributions goes through :func:`load19`, :func:`store19` or one
    direction's scalar field: the solver may place the directions of a cell in any order
    (:data:`pourgen.sim.solver.CELL_ORDER`), which taichi's whole-vector accesses and
    ``to_numpy`` do not follow."""
    v = ti.Vector.zero(ti.f32, 19)
    for q in ti.static(range(19)):
        v[q] = ti.static(f.get_scalar_field(q))[i, j, k]
    return v


@ti.func
def store19(f: ti.template(), i, j, k, v):
    """Write the 19 values ``v`` of cell (i, j, k), one direction at a time."""
    for q in ti.static(range(19)):
        ti.static(f.get_scalar_field(q))[i, j, k] = v[q]


@ti.func
def feq(rho, u):
    """(19,) second-order equilibrium for density rho and velocity u."""
    out = ti.Vector.zero(ti.f32, 19)
    uu = u.dot(u)
    for q in ti.static(range(19)):
        cu = _C[q][0] * u[0] + _C[q][1] * u[1] + _C[q][2] * u[2]
        out[q] = _W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu)
    return out


@ti.func
def moments(fv):
    """Density and momentum of a (19,) distribution vector."""
    rho = 0.0
    jx = 0.0
    jy = 0.0
    jz = 0.0
    for q in ti.static(range(19)):
        rho += fv[q]
        if ti.static(_C[q][0] == 1):
            jx += fv[q]
        if ti.static(_C[q][0] == -1):
            jx -= fv[q]
        if ti.static(_C[q][1] == 1):
            jy += fv[q]
        if ti.static(_C[q][1] == -1):
            jy -= fv[q]
        if ti.static(_C[q][2] == 1):
            jz += fv[q]
        if ti.static(_C[q][2] == -1):
            jz -= fv[q]
    return rho, ti.Vector([jx, jy, jz])


@ti.func
def neighbour_mean(rho_sum, u_sum, count):
    """Mean density and velocity of ``count`` neighbours (rest at unit density if none):
    the state a cell that newly holds liquid starts from."""
    rho_n = 1.0
    u_n = ti.Vector([0.0, 0.0, 0.0])
    if count > 0:
        rho_n = rho_sum / count
        u_n = u_sum / count
    return rho_n, u_n


@ti.func
def fluid_velocity(fv, g):
    """Density and velocity of post-collision distributions under gravity g (along -z).

    With Guo forcing the post-collision momentum is j + F, the physical one j + F / 2.
    """
    rho, j = moments(fv)
    return rho, j / rho + ti.Vector([0.0, 0.0, 0.5 * g])


@ti.func
def nb(i, j, k, dx: ti.template(), dy: ti.template(), dz: ti.template(), n,
       periodic: ti.template()):
    """Index of the neighbour at offset (dx, dy, dz), wrapping periodic axes."""
    a = i + dx
    b = j + dy
    c = k + dz
    if ti.static(periodic[0] and dx != 0):
        if a == 0:
            a = n[0]
        elif a == n[0] + 1:
            a = 1
    if ti.static(periodic[1] and dy != 0):
        if b == 0:
            b = n[1]
        elif b == n[1] + 1:
            b = 1
    if ti.static(periodic[2] and dz != 0):
        if c == 0:
            c = n[2]
        elif c == n[2] + 1:
            c = 1
    return a, b, c


@ti.func
def interior(flag: ti.template()):
    """Interior cell counts (nx, ny, nz) of a padded array."""
    return ti.Vector([flag.shape[0] - 2, flag.shape[1] - 2, flag.shape[2] - 2])


@ti.func
def gas_density(i, j, k, curv: ti.template(), sigma, tension: ti.template()):
    """Gas density the atmospheric reconstruction imposes at interface cell (i, j, k):
    the atmosphere's (1, the reference density), plus the Laplace pressure jump of
    surface tension, 3 sigma kappa (p = rho / 3; lattice surface tension ``sigma``,
    curvature ``curv`` from :mod:`pourgen.sim.curvature`, > 0 where the liquid is convex).
    The one place a pressure jump across the surface enters the free-surface boundary
    condition; without ``tension`` the curvature is not read."""
    rho = 1.0
    if ti.static(tension):
        rho += 3.0 * sigma * curv[i, j, k]
    return rho


@ti.func
def pair_sums(fin):
    """Sums and differences of the reverse pairs of a (19,) distribution vector:
    P[q] = fin[q] + fin[opp q], D[q] = fin[q] - fin[opp q] at odd q (0 at even q).

    The density, momentum, second moments (even in c: from P) and the TRT collision all
    work on these, so each pair is added once per cell."""
    P = ti.Vector.zero(ti.f32, 19)
    D = ti.Vector.zero(ti.f32, 19)
    for q in ti.static(range(1, 19, 2)):
        P[q] = fin[q] + fin[_OPP[q]]
        D[q] = fin[q] - fin[_OPP[q]]
    return P, D


@ti.func
def pair_moments(f0, P, D):
    """Density and momentum from the rest value ``f0`` and the pair sums (:func:`pair_sums`)."""
    rho = f0
    jx = 0.0
    jy = 0.0
    jz = 0.0
    for q in ti.static(range(1, 19, 2)):
        rho += P[q]
        if ti.static(_C[q][0] != 0):
            jx += float(_C[q][0]) * D[q]
        if ti.static(_C[q][1] != 0):
            jy += float(_C[q][1]) * D[q]
        if ti.static(_C[q][2] != 0):
            jz += float(_C[q][2]) * D[q]
    return rho, ti.Vector([jx, jy, jz])


@ti.func
def eddy_tau(P, rho, inv_rho, u, fz, tau0, les_c):
    """Relaxation time with the Smagorinsky eddy viscosity (Hou et al. 1996):
    tau = (tau0 + sqrt(tau0^2 + 18 C_s^2 sqrt(2 Pi:Pi) / rho)) / 2, ``les_c`` = 18 C_s^2.

    Pi is the non-equilibrium momentum flux of the pre-collision distributions, from their
    pair sums ``P`` (:func:`pair_sums`; second moments are even in c), with the Guo force
    correction: under a force density F (here (0, 0, fz)) the second moment
    sum_q c c fin - rho/3 I - rho u u carries -(F u + u F) / 2 besides the strain rate
    (Krueger et al. 2017, eq. 6.29), which a uniformly accelerating liquid (no strain at
    all) would otherwise turn into eddy viscosity. The moment form needs no equilibrium:
    sum_q c c feq = rho/3 I + rho u u exactly on D3Q19. ``inv_rho`` = 1 / rho.
    """
    sxx = 0.0
    syy = 0.0
    szz = 0.0
    sxy = 0.0
    sxz = 0.0
    syz = 0.0
    for q in ti.static(range(1, 19, 2)):
        cx, cy, cz = ti.static(_C[q][0], _C[q][1], _C[q][2])
        if ti.static(cx != 0):
            sxx += P[q]
        if ti.static(cy != 0):
            syy += P[q]
        if ti.static(cz != 0):
            szz += P[q]
        if ti.static(cx * cy != 0):
            sxy += float(cx * cy) * P[q]
        if ti.static(cx * cz != 0):
            sxz += float(cx * cz) * P[q]
        if ti.static(cy * cz != 0):
            syz += float(cy * cz) * P[q]
    r3 = rho * (1.0 / 3.0)
    ru = rho * u
    pxx = sxx - r3 - ru[0] * u[0]
    pyy = syy - r3 - ru[1] * u[1]
    pzz = szz - r3 - ru[2] * u[2] + fz * u[2]
    pxy = sxy - ru[0] * u[1]
    pxz = sxz - ru[0] * u[2] + 0.5 * fz * u[0]
    pyz = syz - ru[1] * u[2] + 0.5 * fz * u[1]
    qn = ti.sqrt(2.0 * (pxx * pxx + pyy * pyy + pzz * pzz
                        + 2.0 * (pxy * pxy + pxz * pxz + pyz * pyz)))
    return 0.5 * (tau0 + ti.sqrt(tau0 * tau0 + les_c * qn * inv_rho))


@ti.func
def collide(f0, P, D, rho, inv_rho, J, u, tau0, les_c, g, les: ti.template()):
    """TRT collision (magic parameter 1/4, which stabilises tau -> 1/2 and puts
    bounce-back walls halfway for Poiseuille flow to second order), Smagorinsky eddy
    viscosity (:func:`eddy_tau`), Guo gravity; returns the (19,) post-collision values of
    the pre-collision rest value ``f0`` and pair sums ``P``, ``D`` (:func:`pair_sums`),
    with density ``rho`` (``inv_rho`` = 1 / rho), momentum ``J`` = rho u and velocity ``u``.

    Per reverse pair (q, opp q), with the symmetric and antisymmetric parts of the
    equilibrium, Es = w (rho + (4.5 (c.J)^2 - 1.5 J.J) / rho) and Ea = 3 w c.J, and of Guo's
    source for F = (0, 0, -rho g), s+ = w (9 (c.u)(c.F) - 3 u.F) = 3 w g (J_z - 3 c_z c.J)
    and s- = 3 w c.F = -3 w c_z rho g (terms of zero velocity components left out at
    compile time), the new halves are P/2 + w_p (Es - P/2) + (1 - w_p/2) s+ and
    D/2 + w_m (Ea - D/2) + (w_p/2) s-, w_m = 2 - w_p (magic parameter
    (1/w_p - 1/2)(1/w_m - 1/2) = 1/4). Written in the momentum, only Es waits for the
    division by rho; written as A + w_p B, only the last multiply-add waits for the eddy
    viscosity's square roots and division, and the rest runs beside them.
    """
    w_p = 1.0 / tau0
    if ti.static(les):
        w_p = 1.0 / eddy_tau(P, rho, inv_rho, u, -rho * g, tau0, les_c)
    jj = J.dot(J)
    gz3 = 3.0 * g * J[2]  # -3 u.F
    out = ti.Vector.zero(ti.f32, 19)
    s0 = _W[0] * gz3
    out[0] = (f0 + s0) + w_p * ((_W[0] * rho - f0 - 0.5 * s0) - (1.5 * _W[0]) * jj * inv_rho)
    for q in ti.static(range(1, 19, 2)):
        p = ti.static(_OPP[q])
        cx, cy, cz = ti.static(_C[q][0], _C[q][1], _C[q][2])
        w = ti.static(_W[q])
        cj = 0.0
        if ti.static(cx != 0):
            cj += cx * J[0]
        if ti.static(cy != 0):
            cj += cy * J[1]
        if ti.static(cz != 0):
            cj += cz * J[2]
        s_plus = w * gz3
        s_minus = 0.0
        if ti.static(cz != 0):
            s_plus -= (9.0 * w * cz) * g * cj
            s_minus = -(3.0 * w * cz) * g * rho
        half_p = 0.5 * P[q]
        half_d = 0.5 * D[q]
        ea = (3.0 * w) * cj
        new_s = (half_p + s_plus) + w_p * ((w * rho - half_p - 0.5 * s_plus)
                                           + w * (4.5 * cj * cj - 1.5 * jj) * inv_rho)
        new_a = (2.0 * ea - half_d) + w_p * (half_d - ea + 0.5 * s_minus)
        out[q] = new_s + new_a
        out[p] = new_s - new_a
    return out


@ti.kernel
def init_equilibrium(f: F19, rho: F32):
    """Distributions at rest with the given density."""
    for i, j, k in f:
        store19(f, i, j, k, feq(rho[i, j, k], ti.Vector([0.0, 0.0, 0.0])))


@ti.func
def _stream_collide_cell(i, j, k, n, fsrc: ti.template(), fdst: ti.template(), flag: ti.template(),
                         bulk: ti.template(), mass: ti.template(), massex: ti.template(),
                         phi: ti.template(), rho_out: ti.template(), wall_u: ti.template(),
                         bad: ti.template(), step, tau0, les_c, g, les: ti.template(),
                         free_surface: ti.template(), periodic: ti.template(), curv: ti.template(),
                         sigma, tension: ti.template(), parcels: ti.template()):
    """One cell of :func:`stream_collide`. With ``parcels`` (:mod:`pourgen.sim.parcels`)
    an interface cell with no liquid neighbour that touches a wall stays interface (a
    drop resting on the wall) instead of turning to gas."""
    fl = flag[i, j, k]
    if fl & (L.FLUID | L.INTERFACE):
        fo = load19(fsrc, i, j, k)  # own post-collision values of the last step
        fin = ti.Vector.zero(ti.f32, 19)
        fin[0] = fo[0]
        gas_mask = 0
        has_fluid = False
        has_liquid = False
        dm = 0.0
        is_interface = (fl & L.INTERFACE) != 0
        touches_solid = False
        if fl == L.FLUID and bulk[i, j, k] != 0:
            # inside the liquid (all 18 neighbours were fluid at the last step,
            # and any that stopped being fluid since is interface, whose link
            # weight from a fluid cell is also 1): no flag checks
            for q in ti.static(range(1, 19)):
                p = ti.static(_OPP[q])
                a, b, c = nb(i, j, k, -_C[q][0], -_C[q][1], -_C[q][2], n, periodic)
                v = ti.static(fsrc.get_scalar_field(q))[a, b, c]  # one direction's value
                fin[q] = v
                if ti.static(free_surface):
                    dm += v - fo[p]
        else:
            phi_self = 0.0
            gas_possible = False  # only interface cells border gas
            if ti.static(free_surface):
                gas_possible = is_interface
                if is_interface:
                    phi_self = phi[i, j, k]
            # the wall density of the moving-wall bounce-back: this cell's, from the
            # last step (collision conserves it)
            rho_w = 0.0
            for q in ti.static(range(19)):
                rho_w += fo[q]
            all_fluid = fl == L.FLUID
            for q in ti.static(range(1, 19)):
                p = ti.static(_OPP[q])
                a, b, c = nb(i, j, k, -_C[q][0], -_C[q][1], -_C[q][2], n, periodic)
                fs = flag[a, b, c]
                if fs != L.FLUID:
                    all_fluid = False
                if fs & L.SOLID:
                    touches_solid = True
                    # bounce-back from a wall moving with wall_u (Ladd 1994):
                    # f_q = f_opp + 2 w_q rho_w (c_q . u_w) / c_s^2
                    uw = wall_u[a, b, c]
                    cuw = _C[q][0] * uw[0] + _C[q][1] * uw[1] + _C[q][2] * uw[2]
                    fin[q] = fo[p] + 6.0 * _W[q] * rho_w * cuw
                elif gas_possible and (fs & L.GAS) != 0:
                    gas_mask |= ti.static(1 << q)
                else:
                    v = ti.static(fsrc.get_scalar_field(q))[a, b, c]
                    fin[q] = v
                    if ti.static(free_surface):
                        has_liquid = True
                        if fs & L.FLUID:
                            has_fluid = True
                            dm += v - fo[p]
                        elif is_interface:
                            dm += 0.5 * (phi_self + phi[a, b, c]) * (v - fo[p])
                        else:
                            dm += v - fo[p]
            bulk[i, j, k] = ti.u8(1) if all_fluid else ti.u8(0)
        if ti.static(free_surface):
            if gas_mask != 0:
                # gas side: reconstruct from the gas density (Koerner et al. 2005)
                _, u_o = fluid_velocity(fo, g)
                fa = feq(gas_density(i, j, k, curv, sigma, tension), u_o)
                for q in ti.static(range(1, 19)):
                    p = ti.static(_OPP[q])
                    if gas_mask & ti.static(1 << q):
                        fin[q] = fa[p] + fa[q] - fo[p]
        P, D = pair_sums(fin)
        rho, jm = pair_moments(fin[0], P, D)
        J = jm + ti.Vector([0.0, 0.0, -0.5 * g * rho])  # rho u: Guo's half force step
        inv_rho = 1.0 / rho
        u = J * inv_rho
        if not (rho > RHO_MIN and rho < RHO_MAX):
            ti.atomic_min(bad[0], step)
        uu = u.dot(u)
        if uu > SPEED_LIMIT * SPEED_LIMIT:
            # runaway cell (a stranded droplet under gravity): move its
            # equilibrium part to the capped velocity, keep the rest
            u_cap = u * (SPEED_LIMIT / ti.sqrt(uu))
            fin += feq(rho, u_cap) - feq(rho, u)
            u = u_cap
            J = rho * u_cap
            P, D = pair_sums(fin)
        store19(fdst, i, j, k, collide(fin[0], P, D, rho, inv_rho, J, u, tau0, les_c, g, les))
        if ti.static(free_surface):
            # the surface passes need the density; the plain step leaves it to
            # store_density when it is read
            rho_out[i, j, k] = rho
            # sum the small terms first: added one by one to m ~ 1 they would
            # round away systematically (a float32 mass leak)
            for q in ti.static(range(1, 19)):
                a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                dm += massex[a, b, c]
            m = mass[i, j, k] + dm
            mass[i, j, k] = m
            if is_interface:
                if m > (1.0 + KAPPA) * rho or gas_mask == 0:
                    flag[i, j, k] = ti.u8(L.IF)
                elif m < -KAPPA * rho or (not has_fluid and m < LONELY_FILL * rho) or (
                        not has_liquid):
                    # emptied, lonely, or a stranded droplet (no liquid neighbour:
                    # it could never move); its mass stays in the gas cell, counted,
                    # until liquid passes by and takes it in (or, with parcels, flies
                    # on as a parcel)
                    held = False
                    if ti.static(parcels):
                        held = touches_solid and not has_liquid and m >= -KAPPA * rho
                    if not held:
                        flag[i, j, k] = ti.u8(L.IG)


@ti.kernel
def stream_collide(fsrc: F19, fdst: F19, flag: U8, bulk: U8, mass: F32, massex: F32,
                   phi: F32, rho_out: F32, wall_u: V3, bad: I32, step: ti.i32, tau0: ti.f32,
                   les_c: ti.f32, g: ti.f32, les: ti.template(), free_surface: ti.template(),
                   periodic: ti.template(), loop3d: ti.template(), curv: F32, sigma: ti.f32,
                   tension: ti.template()):
    """Pull-stream ``fsrc`` into ``fdst`` and collide; mass exchange.

    With ``tension``, the gas side of interface cells is rebuilt at :func:`gas_density` of
    the curvature ``curv`` and the lattice surface tension ``sigma``.

    The two buffers are separate fields passed as templates, so both parities are
    compiled with constant addresses. A density out of range (or NaN) writes the lowest
    such ``step`` into ``bad[0]``, which the host reads once per :meth:`step` call.
    """
    n = interior(flag)
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _stream_collide_cell(i, j, k, n, fsrc, fdst, flag, bulk, mass, massex, phi, rho_out,
                                 wall_u, bad, step, tau0, les_c, g, les, free_surface, periodic,
                                 curv, sigma, tension, False)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _stream_collide_cell(i, j, k, n, fsrc, fdst, flag, bulk, mass, massex, phi,
                                     rho_out, wall_u, bad, step, tau0, les_c, g, les,
                                     free_surface, periodic, curv, sigma, tension, False)


@ti.kernel
def store_density(f: F19, flag: U8, rho: F32):
    """Density of the distributions ``f`` into ``rho`` at fluid/interface cells (the plain
    step does not write it every step)."""
    n = interior(flag)
    for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
        if flag[i, j, k] & (L.FLUID | L.INTERFACE):
            r, _ = moments(load19(f, i, j, k))
            rho[i, j, k] = r


@ti.kernel
def read_distributions(f: F19, out: ti.types.ndarray(dtype=ti.f32, ndim=4)):
    """Copy the distributions ``f`` into ``out`` (X, Y, Z, 19), in lattice order."""
    for i, j, k in ti.ndrange(out.shape[0], out.shape[1], out.shape[2]):
        v = load19(f, i, j, k)
        for q in ti.static(range(19)):
            out[i, j, k, q] = v[q]


@ti.kernel
def write_distributions(f: F19, src: ti.types.ndarray(dtype=ti.f32, ndim=4)):
    """Copy ``src`` (X, Y, Z, 19), in lattice order, into the distributions ``f``."""
    for i, j, k in ti.ndrange(src.shape[0], src.shape[1], src.shape[2]):
        v = ti.Vector.zero(ti.f32, 19)
        for q in ti.static(range(19)):
            v[q] = src[i, j, k, q]
        store19(f, i, j, k, v)


@ti.func
def _surface_1_cell(i, j, k, n, flag: ti.template(), periodic: ti.template()):
    """One cell of :func:`surface_1`."""
    if flag[i, j, k] == L.IF:
        for q in ti.static(range(1, 19)):
            a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
            fn = flag[a, b, c]
            if fn == L.GAS:
                flag[a, b, c] = ti.u8(L.GI)
            elif fn == L.IG or fn == L.IP:  # it stays: liquid is filling in beside it
                flag[a, b, c] = ti.u8(L.INTERFACE)


@ti.kernel
def surface_1(flag: U8, periodic: ti.template(), loop3d: ti.template()):
    """Gas next to a cell becoming fluid -> interface; such emptying cells stay interface.

    Scattered from the (few) cells becoming fluid: several may write the same value to
    one neighbour, and the result does not depend on their order.
    """
    n = interior(flag)
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _surface_1_cell(i, j, k, n, flag, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _surface_1_cell(i, j, k, n, flag, periodic)


@ti.func
def _surface_2_cell(i, j, k, n, f: ti.template(), flag: ti.template(), rho: ti.template(), g,
                    periodic: ti.template()):
    """One cell of :func:`surface_2`."""
    fl = flag[i, j, k]
    if fl == L.GI:
        us = ti.Vector([0.0, 0.0, 0.0])
        cnt = 0
        for q in ti.static(range(1, 19)):
            a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
            fn = flag[a, b, c]
            if (fn & (L.FLUID | L.INTERFACE)) != 0 and (fn & L.TO_GAS) == 0:
                _, un = fluid_velocity(load19(f, a, b, c), g)
                us += un
                cnt += 1
        _, u_n = neighbour_mean(0.0, us, cnt)  # the density is the atmosphere's, not theirs
        store19(f, i, j, k, feq(1.0, u_n))
        rho[i, j, k] = 1.0
    elif fl == L.IG or fl == L.IP:
        for q in ti.static(range(1, 19)):
            a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
            if flag[a, b, c] == L.FLUID:
                flag[a, b, c] = ti.u8(L.INTERFACE)


@ti.kernel
def surface_2(f: F19, flag: U8, rho: F32, g: ti.f32, periodic: ti.template(),
              loop3d: ti.template()):
    """New interface cells: equilibrium of the neighbours' mean velocity at the
    atmospheric density (a new interface cell lies at the free surface, where the
    pressure is the gas pressure). Fluid next to a cell becoming gas -> interface
    (scattered from those cells; the neighbour averages read the fluid/interface bits,
    the same before and after).

    Taking the neighbours' mean density instead (Koerner et al.) lets a film one or two
    cells thick on a wall flicker between interface and gas with a growing density
    swing: each rebirth copied the swing of the cell it grew from, and the atmospheric
    reconstruction turned rho into about 2 - rho the step after (a 6.4 mm mug pour blew
    up at 7.4 s that way)."""
    n = interior(flag)
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _surface_2_cell(i, j, k, n, f, flag, rho, g, periodic)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _surface_2_cell(i, j, k, n, f, flag, rho, g, periodic)


@ti.func
def final_liquid(fl):
    """Will this flag be fluid or interface once the conversions are applied?"""
    return ((fl & (L.FLUID | L.INTERFACE)) != 0 and (fl & L.TO_GAS) == 0) or (
        fl & L.TO_INTERFACE) != 0


@ti.func
def _surface_3_cell(i, j, k, n, flag: ti.template(), mass: ti.template(), massex: ti.template(),
                    phi: ti.template(), rho: ti.template(), periodic: ti.template(),
                    emit: ti.template()):
    """One cell of :func:`surface_3`. ``emit``: None, or ``emit(i, j, k, fl, m)`` that
    takes the mass ``m`` of a cell turning to gas (flag ``fl`` before) into a parcel and
    returns 1, or 0 when it cannot (:mod:`pourgen.sim.parcels`): it is asked for the
    cells marked IP and for those whose mass no liquid neighbour can take."""
    fl = flag[i, j, k]
    m = 0.0
    settled = True  # nothing to convert or hand out: only a stale excess share to clear
    if fl == L.GAS:
        m = mass[i, j, k]
        settled = m == 0.0
    elif fl == L.FLUID:
        m = mass[i, j, k]
        settled = ti.abs(m - rho[i, j, k]) < ROUNDING_EXCESS
    elif (fl & L.SOLID) == 0:
        m = mass[i, j, k]
        settled = False
    if settled:
        # a solid cell, the bulk of the liquid (fill 1, mass = density to rounding) or
        # empty gas (fill 0) keep their mass, fill and flag: reads, no writes
        if massex[i, j, k] != 0.0:
            massex[i, j, k] = 0.0
    else:
        r = rho[i, j, k]
        ex = 0.0
        ph = 0.0
        if fl == L.FLUID or fl == L.IF:
            ex = m - r
            m = r
            ph = 1.0
            flag[i, j, k] = ti.u8(L.FLUID)
        elif fl == L.INTERFACE or fl == L.GI:
            if m > r:
                ex = m - r
            elif m < 0.0:
                ex = m
            m = ti.min(ti.max(m, 0.0), r)
            ph = m / r
            flag[i, j, k] = ti.u8(L.INTERFACE)
        else:  # gas, or interface becoming gas
            ex = m
            m = 0.0
            flag[i, j, k] = ti.u8(L.GAS)
            if ti.static(emit):
                if fl == L.IP and ex > 0.0:
                    if emit(i, j, k, fl, ex) != 0:
                        ex = 0.0
        share = 0.0
        if ex != 0.0:
            cnt = 0
            for q in ti.static(range(1, 19)):
                a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                if final_liquid(flag[a, b, c]):
                    cnt += 1
            if cnt > 0:
                share = ex / cnt
            else:
                taken = 0
                if ti.static(emit):  # (a deficit too: it is made good where the parcel lands)
                    taken = emit(i, j, k, fl, ex)
                if taken == 0:
                    m += ex  # nobody to take it: it stays here
        massex[i, j, k] = share
        mass[i, j, k] = m
        phi[i, j, k] = ph


@ti.kernel
def surface_3(flag: U8, mass: F32, massex: F32, phi: F32, rho: F32, periodic: ti.template(),
              loop3d: ti.template()):
    """Apply the conversions; mass outside [0, rho] is split among liquid neighbours.

    A fluid cell's mass differs from its density by float32 rounding noise after most
    steps; below ``ROUNDING_EXCESS`` that difference stays in the cell (still counted,
    still conserved), which spares the neighbour count for the bulk of the liquid.
    """
    n = interior(flag)
    if ti.static(loop3d):
        for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
            _surface_3_cell(i, j, k, n, flag, mass, massex, phi, rho, periodic, None)
    else:
        for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
            for k in range(1, n[2] + 1):
                _surface_3_cell(i, j, k, n, flag, mass, massex, phi, rho, periodic, None)


@ti.kernel
def effective_mass(flag: U8, mass: F32, massex: F32, out: ti.types.ndarray(dtype=ti.f32, ndim=3),
                   periodic: ti.template()):
    """Per-cell mass with the excess in flight already in the cells that take it in."""
    n = interior(flag)
    for i, j, k in ti.ndrange(n[0], n[1], n[2]):
        a, b, c = i + 1, j + 1, k + 1
        gathered = 0.0
        if flag[a, b, c] & (L.FLUID | L.INTERFACE):
            for q in ti.static(range(1, 19)):
                x, y, z = nb(a, b, c, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                gathered += massex[x, y, z]
        out[i, j, k] = mass[a, b, c] + gathered


@ti.kernel
def velocity(f: F19, flag: U8, g: ti.f32,
             out: ti.types.ndarray(dtype=ti.f32, ndim=4)):
    """(nx, ny, nz, 3) lattice velocity of fluid/interface cells (0 elsewhere)."""
    n = interior(flag)
    for i, j, k in ti.ndrange(n[0], n[1], n[2]):
        if flag[i + 1, j + 1, k + 1] & (L.FLUID | L.INTERFACE):
            _, u = fluid_velocity(load19(f, i + 1, j + 1, k + 1), g)
            for a in ti.static(range(3)):
                out[i, j, k, a] = u[a]


# ---------------------------------------------------------------------- moving obstacles
@ti.kernel
def absorb_excess(flag: U8, mass: F32, massex: F32, periodic: ti.template()):
    """Liquid cells take in the excess mass handed out by the last surface_3."""
    n = interior(flag)
    for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
        for k in range(1, n[2] + 1):
            if flag[i, j, k] & (L.FLUID | L.INTERFACE):
                gathered = 0.0
                for q in ti.static(range(1, 19)):
                    a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                    gathered += massex[a, b, c]
                mass[i, j, k] = mass[i, j, k] + gathered


@ti.kernel
def classify_cover(occ: ti.types.ndarray(dtype=ti.u8, ndim=3), code: ti.i32, obst: U8, transit: U8, wall_u: V3,
                   rot_t: ti.types.matrix(3, 3, ti.f32), t: ti.types.vector(3, ti.f32),
                   body_origin: ti.types.vector(3, ti.f32), inv_pitch: ti.f32,
                   v: ti.types.vector(3, ti.f32), w: ti.types.vector(3, ti.f32),
                   pivot: ti.types.vector(3, ti.f32)):
    """Where obstacle ``code`` lies now: transit 1 newly covered, 2 uncovered, 3 stays.

    Positions are in padded cell units (cell centre of index i at i + 0.5); the body
    voxel of a cell is the nearest one to the centre carried into the body frame. The
    wall velocity of covered cells is v + w x (x - pivot).
    """
    n = interior(obst)
    dims = ti.Vector([occ.shape[0], occ.shape[1], occ.shape[2]])
    for i, j, k in ti.ndrange((1, n[0] + 1), (1, n[1] + 1), (1, n[2] + 1)):
        x = ti.Vector([ti.cast(i, ti.f32), ti.cast(j, ti.f32), ti.cast(k, ti.f32)]) + 0.5
        pb = rot_t @ (x - t)
        vi = ti.cast(ti.floor((pb - body_origin) * inv_pitch + 0.5), ti.i32)
        covered = False
        if (vi >= 0).all() and (vi < dims).all():
            covered = occ[vi[0], vi[1], vi[2]] != 0
        ob = ti.cast(obst[i, j, k], ti.i32)
        tr = 0
        if covered and ob == OBST_NONE:
            tr = 1
        elif covered and ob == code:
            tr = 3
        elif (not covered) and ob == code:
            tr = 2
        transit[i, j, k] = ti.u8(tr)
        if tr == 1 or tr == 3:
            wall_u[i, j, k] = v + w.cross(x - pivot)


@ti.kernel
def apply_cover(f: F19, code: ti.i32, flag: U8, bulk: U8, obst: U8,
                transit: U8, mass: F32, phi: F32, rho: F32, wall_u: V3, g: ti.f32,
                periodic: ti.template()):
    """Covered cells turn solid and keep their mass (held in the wall); uncovered cells
    reopen as interface (equilibrium of their staying liquid neighbours) or gas."""
    n = interior(flag)
    for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
        for k in range(1, n[2] + 1):
            tr = transit[i, j, k]
            if tr == 1:
                flag[i, j, k] = ti.u8(L.SOLID)
                obst[i, j, k] = ti.u8(code)
                phi[i, j, k] = 0.0
                # neighbours must check their links again (each writes the same 0)
                for q in ti.static(range(1, 19)):
                    a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                    bulk[a, b, c] = ti.u8(0)
            elif tr == 2:
                rs = 0.0
                us = ti.Vector([0.0, 0.0, 0.0])
                cnt = 0
                for q in ti.static(range(1, 19)):
                    a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                    if transit[a, b, c] == 0 and (flag[a, b, c] & (L.FLUID | L.INTERFACE)) != 0:
                        r, un = fluid_velocity(load19(f, a, b, c), g)
                        rs += r
                        us += un
                        cnt += 1
                m = mass[i, j, k]
                obst[i, j, k] = ti.u8(OBST_NONE)
                wall_u[i, j, k] = ti.Vector([0.0, 0.0, 0.0])
                if cnt > 0 or m != 0.0:
                    rho_n, u_n = neighbour_mean(rs, us, cnt)
                    store19(f, i, j, k, feq(rho_n, u_n))
                    rho[i, j, k] = rho_n
                    flag[i, j, k] = ti.u8(L.INTERFACE)
                    phi[i, j, k] = ti.min(ti.max(m / rho_n, 0.0), 1.0)
                else:
                    rho[i, j, k] = 1.0
                    flag[i, j, k] = ti.u8(L.GAS)
                    phi[i, j, k] = 0.0


@ti.kernel
def share_held(code: ti.i32, flag: U8, obst: U8, mass: F32, massex: F32,
               periodic: ti.template()):
    """Mass held in obstacle ``code``'s cells goes out (as massex) to liquid neighbours;
    with none it stays held. All other excess was absorbed before, so massex restarts."""
    n = interior(flag)
    for i, j in ti.ndrange((1, n[0] + 1), (1, n[1] + 1)):
        for k in range(1, n[2] + 1):
            ex = 0.0
            if ti.cast(obst[i, j, k], ti.i32) == code:
                m = mass[i, j, k]
                if m != 0.0:
                    cnt = 0
                    for q in ti.static(range(1, 19)):
                        a, b, c = nb(i, j, k, _C[q][0], _C[q][1], _C[q][2], n, periodic)
                        if flag[a, b, c] & (L.FLUID | L.INTERFACE):
                            cnt += 1
                    if cnt > 0:
                        ex = m / cnt
                        mass[i, j, k] = 0.0
            massex[i, j, k] = ex
