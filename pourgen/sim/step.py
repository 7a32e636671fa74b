"""The free-surface step as three kernels over the active tiles (:mod:`pourgen.sim.tiles`).

The dense step launches about nine kernels a step (the five curvature passes, the
stream-collide and three surface passes), each taking every field as an argument; on the
CPU the Python side of a launch (argument extraction and checks) costs about as much as
a quick pour's native work. Here three kernels hold the passes as top-level loops (taichi
runs those one after another, each in parallel), their fields bound when they are built,
so a step is three launches with a few scalar arguments. Each pass runs the dense
kernels' own cell functions over the cells of the active tiles, so the two steps agree
bit for bit.
"""

import taichi as ti

from pourgen.sim import curvature as C
from pourgen.sim import kernels as K
from pourgen.sim import lattice as L
from pourgen.sim import parcels as P
from pourgen.sim import tiles as T


def build_free_surface_step(fields, fsrc, fdst, *, periodic: tuple, les: bool, tension: bool,
                            loop3d: bool, parcels: bool = False, dense: bool = False):
    """The kernels of one free-surface step over the active tiles of ``fields`` (a solver's
    field set, with ``tiles``), from the distributions ``fsrc`` into ``fdst``, as
    :meth:`FreeSurfaceLBM.step` does densely; the last leaves the next step's active tiles
    listed. Returns ``step(step_no, sid, tau0, les_c, g, sigma)`` that launches them: the
    curvature passes (with ``tension``; ``sid`` their stamp,
    :meth:`curvature.Scratch.stamp_id`), the stream-collide, and the three surface passes
    with the tile list's rebuild; the scalars as :func:`kernels.stream_collide`. With
    ``parcels`` (``fields.parcels`` a :class:`parcels.ParcelSet`) the last kernel also
    marks the stream cells, stages the births in the third surface pass, and admits, flies
    and lands the parcels (:mod:`pourgen.sim.parcels`) before the rebuild. With ``dense``
    the same passes sweep every interior cell, in the dense kernels' loop order, and no
    tile list is kept (the solver lists the tiles again before it reads them,
    :meth:`FreeSurfaceLBM._retile`): for a grid most of whose tiles are active.

    Three kernels, not one: taichi's IR optimisation of a kernel grows faster than its
    size, and the whole step in one kernel took minutes to build."""
    flag, bulk, mass, massex = fields.flag, fields.bulk, fields.mass, fields.massex
    phi, rho, wall_u, bad, curv = fields.phi, fields.rho, fields.wall_u, fields.bad, fields.curv
    ts = fields.tiles
    mark, tiles, count, size = ts.mark, ts.tiles, ts.count, ts.size
    iprm, fprm = fields.iparams, fields.fparams
    ps = fields.parcels
    periodic = tuple(bool(p) for p in periodic)

    @ti.func
    def each(fn: ti.template(), n):
        """A pass over the active tiles' cells, or over every cell with ``dense``."""
        if ti.static(dense):
            T.each_interior_cell(fn, n, loop3d)
        else:
            T.each_active_cell(fn, n, mark, tiles, count, size, loop3d)

    @ti.func
    def stream_collide(i, j, k):
        K._stream_collide_cell(i, j, k, K.interior(flag), fsrc, fdst, flag, bulk, mass, massex, phi,
                               rho, wall_u, bad, iprm[0], fprm[0], fprm[1], fprm[2], les, True,
                               periodic, curv, fprm[3], tension, parcels)

    @ti.func
    def surface_1(i, j, k):
        K._surface_1_cell(i, j, k, K.interior(flag), flag, periodic)

    @ti.func
    def surface_2(i, j, k):
        K._surface_2_cell(i, j, k, K.interior(flag), fdst, flag, rho, fprm[2], periodic)

    @ti.func
    def emit(i, j, k, fl, m):
        return P.stage_birth(ps, i, j, k, fl, m, fdst, fprm[2])

    births = emit if parcels else None

    @ti.func
    def surface_3(i, j, k):
        n = K.interior(flag)
        K._surface_3_cell(i, j, k, n, flag, mass, massex, phi, rho, periodic, births)
        if ti.static(not dense):
            if T.occupied(flag[i, j, k], mass[i, j, k]):
                T.mark_around(i, j, k, n, mark, size, periodic)

    @ti.func
    def mark_stream(i, j, k):
        P.mark_stream_cell(i, j, k, K.interior(flag), flag, mass, phi, fdst, fprm[2], ps, periodic)

    # the curvature passes read no distributions: one kernel serves both buffers
    key = ("curvature", periodic, loop3d, dense)
    if tension and key not in fields.step_kernels:
        fields.step_kernels[key] = _curvature_kernel(fields, periodic, loop3d, dense)
    curvature = fields.step_kernels.get(key)

    @ti.kernel
    def collide(step_no: ti.i32, tau0: ti.f32, les_c: ti.f32, g: ti.f32, sigma: ti.f32):
        iprm[0] = step_no
        fprm[0] = tau0
        fprm[1] = les_c
        fprm[2] = g
        fprm[3] = sigma
        each(stream_collide, K.interior(flag))

    @ti.kernel
    def convert():
        n = K.interior(flag)
        if ti.static(parcels):
            each(mark_stream, n)
        each(surface_1, n)
        each(surface_2, n)
        each(surface_3, n)
        if ti.static(parcels):
            P.admit_births(ps, iprm[0], mass, mark, size, periodic)
            P.pull_threads(ps, fprm[3], (fprm[0] - 0.5) / 3.0)
            P.fly(ps, flag, fprm[2], periodic)
            P.deposit(ps, fdst, flag, bulk, mass, massex, phi, rho, mark, size, periodic)
        if ti.static(not dense):
            T.rebuild_list(mark, tiles, count)

    def step(step_no: int, sid: int, tau0: float, les_c: float, g: float, sigma: float) -> None:
        if tension:
            curvature(sid)
        collide(step_no, tau0, les_c, g, sigma)
        convert()

    return step


def _curvature_kernel(fields, periodic: tuple, loop3d: bool, dense: bool = False):
    """The five curvature passes (:func:`curvature.interface_curvature`) as one kernel
    ``curvature(sid)``, the interface cells collected from the active tiles only (from
    every cell with ``dense``)."""
    flag, phi, normal, curv, sc = fields.flag, fields.phi, fields.normal, fields.curv, fields.scratch
    ts = fields.tiles
    mark, tiles, count, size = ts.mark, ts.tiles, ts.count, ts.size

    @ti.func
    def collect(i, j, k):
        C.collect_at(i, j, k, flag, sc.cells, sc.count)

    @ti.kernel
    def curvature(sid: ti.i32):
        n = K.interior(flag)
        sc.count[0] = 0
        if ti.static(dense):
            T.each_interior_cell(collect, n, loop3d)
        else:
            T.each_active_cell(collect, n, mark, tiles, count, size, loop3d)
        sc.count[1] = 0
        for t in range(sc.count[0]):
            C.mark_near_at(t, flag, sc.cells, sc.near, sc.count, sc.stamp, sid, periodic)
        for t in range(sc.count[1]):
            C.smooth_at(t, flag, phi, sc.near, curv, periodic)
        for t in range(sc.count[1]):
            C.normal_at(t, flag, phi, sc.near, curv, sc.stamp, sid, normal, periodic)
        for t in range(sc.count[0]):
            C.curvature_at(t, flag, sc.cells, normal, curv, periodic)

    return curvature


@ti.kernel
def effective_mass_tiled(flag: ti.template(), mass: ti.template(), massex: ti.template(),
                         mark: ti.template(), tiles: ti.template(), count: ti.template(),
                         size: ti.template(), periodic: ti.template(),
                         out: ti.types.ndarray(dtype=ti.f32, ndim=3)):
    """:func:`kernels.effective_mass` at the active tiles' cells only (``out`` zero
    elsewhere before the call: no mass lies outside them)."""
    n = K.interior(flag)
    vol = ti.static(size * size * size)
    for t in range(count[0]):
        o = T.tile_origin(tiles[t], mark, size)
        for c in range(vol):
            i, j, k, inside = T.tile_cell(o, c, n, size)
            if inside:
                gathered = 0.0
                if flag[i, j, k] & (L.FLUID | L.INTERFACE):
                    for q in ti.static(range(1, 19)):
                        x, y, z = K.nb(i, j, k, K._C[q][0], K._C[q][1], K._C[q][2], n, periodic)
                        gathered += massex[x, y, z]
                out[i - 1, j - 1, k - 1] = mass[i, j, k] + gathered
