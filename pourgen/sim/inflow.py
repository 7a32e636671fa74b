"""An inflow: a nozzle that feeds liquid into the domain at a fixed speed (a tap, a jet).

The nozzle is a disc of cells across one lattice axis (the direction the liquid leaves
in), two cells deep, with a solid cap upstream of it and a solid ring around it
(:func:`nozzle_cells`). Two deep, because a step streams before the surface passes read
the cells' velocities: a single layer under the cap holds, after the stream, the
populations that came off the cap (bounced back, at rest on the nozzle's axis) and reads
as liquid at rest, which the stream leaving beside it would take for its own speed
(its parcels' birth velocity). The outer layer's populations come from the layer
upstream, at the nozzle's velocity. Before every step each disc cell is made full
liquid moving at the nozzle's velocity: mass and density 1 (the atmosphere's), the equilibrium
distributions of that velocity, an interface cell where it was gas or interface (so it
may face gas) and a fluid cell where it was fluid. The mass this adds is returned by
the kernel and summed by the solver, which checks its mass against the start plus what
flowed in (:meth:`pourgen.sim.solver.FreeSurfaceLBM.add_inflow`).

The cells are forced one after another in a fixed order, so a run is bit-identical run
to run; the forced mass is summed in float64.
"""

import numpy as np
import taichi as ti

from pourgen.errors import UserError
from pourgen.sim import kernels as K
from pourgen.sim import lattice as L
from pourgen.sim import tiles as T

#: the nozzle's solid ring, cells beyond the disc's radius
WALL_CELLS = 1.5
#: the disc's depth in cells: the exit and the layer upstream of it
LAYERS = 2


def nozzle_cells(shape: tuple, origin_m, dx_m: float, centre_m, radius_m: float,
                 velocity_m_s) -> tuple[np.ndarray, np.ndarray]:
    """The nozzle on a grid of ``shape`` cells (cell (i, j, k) centred at origin +
    (i + 1/2) dx): (disc, solid), two (X, Y, Z) bool masks. The velocity must lie along
    one lattice axis; the disc is the cells of the plane through ``centre_m`` across it
    (the exit) and of the plane upstream of it whose centres lie within ``radius_m`` of
    the axis, the solid the ring around both (out to WALL_CELLS cells further) and the
    cap upstream of them."""
    v = np.asarray(velocity_m_s, dtype=np.float64).reshape(3)
    axis = int(np.argmax(np.abs(v)))
    if not np.any(v) or np.count_nonzero(v) != 1:
        raise UserError(f"an inflow's velocity must lie along one axis, got {tuple(v)} m/s")
    if not radius_m > 0:
        raise UserError(f"an inflow's radius must be > 0 m, got {radius_m}")
    shape = tuple(int(n) for n in shape)
    c = (np.asarray(centre_m, dtype=np.float64) - np.asarray(origin_m, dtype=np.float64)) / dx_m
    plane = int(np.floor(c[axis]))
    step = int(np.sign(v[axis]))
    inner, cap = plane - step, plane - 2 * step
    if not (0 <= plane < shape[axis] and 0 <= cap < shape[axis]):
        raise UserError(f"an inflow at {tuple(np.round(centre_m, 4))} m lies outside the domain "
                        "(or on its edge, with no room for its cap)")
    idx = np.indices(shape, dtype=np.float64) + 0.5
    across = [a for a in range(3) if a != axis]
    r = np.sqrt((idx[across[0]] - c[across[0]]) ** 2 + (idx[across[1]] - c[across[1]]) ** 2)
    at = np.arange(shape[axis])

    def planes(*which):
        return np.moveaxis(np.broadcast_to(np.isin(at, which), (shape[across[0]], shape[across[1]], shape[axis])),
                           2, axis)

    layers, behind = planes(plane, inner), planes(cap)  # (LAYERS of them)
    inside = r <= radius_m / dx_m
    ring = r <= radius_m / dx_m + WALL_CELLS
    disc = layers & inside
    if not disc.any():
        raise UserError(f"an inflow of radius {radius_m} m covers no cell centre at this resolution "
                        f"({dx_m:g} m cells)")
    return disc, (layers & ring & ~inside) | (behind & ring)


@ti.kernel
def apply_inflow(f: ti.template(), flag: ti.template(), bulk: ti.template(), mass: ti.template(),
                 phi: ti.template(), rho: ti.template(), cells: ti.types.ndarray(dtype=ti.i32, ndim=1),
                 u: ti.types.vector(3, ti.f32), mark: ti.template(), size: ti.template(),
                 periodic: ti.template(), tiled: ti.template()) -> ti.f64:
    """Make the nozzle's cells (padded linear indices ``cells``) full liquid at lattice
    velocity ``u``; returns the mass added (float64, summed in order)."""
    shape = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = shape - 2
    added = ti.f64(0.0)
    for _ in range(1):  # one thread: the cells in order
        for t in range(cells.shape[0]):
            lin = cells[t]
            i, j, k = lin // (shape[1] * shape[2]), (lin // shape[2]) % shape[1], lin % shape[2]
            fl = flag[i, j, k]
            added += ti.cast(1.0, ti.f64) - ti.cast(mass[i, j, k], ti.f64)
            if fl != L.FLUID:
                flag[i, j, k] = ti.u8(L.INTERFACE)
            mass[i, j, k] = 1.0
            phi[i, j, k] = 1.0
            rho[i, j, k] = 1.0
            bulk[i, j, k] = ti.u8(0)
            K.store19(f, i, j, k, K.feq(1.0, u))
            if ti.static(tiled):
                T.mark_around(i, j, k, n, mark, size, periodic)
    return added
