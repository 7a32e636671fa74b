"""Interface curvature from the fill field, at walls: a neutral (90 degree) contact.

A wall mirrors the liquid: a flat surface meeting walls stays flat (no curvature at the
contact line, the box's edges included), and a sphere cut in half by a wall has the
curvature of the whole sphere at the wall as well as away from it.
"""

import numpy as np
import pytest

solver = pytest.importorskip("pourgen.sim.solver")
import taichi as ti  # noqa: E402  (installed with the solver)

from pourgen.sim import curvature as C  # noqa: E402
from pourgen.sim import lattice as L  # noqa: E402
from pourgen.sim.validate import _sphere_fill  # noqa: E402

N = 20  # interior cells per axis


_FIELDS = []


def _fields():
    """One set of padded fields for every case (taichi compiles the passes per field)."""
    if not _FIELDS:
        shape = (N + 2,) * 3
        fb = ti.FieldsBuilder()
        fields = (ti.field(ti.u8), ti.field(ti.f32), ti.Vector.field(3, ti.f32), ti.field(ti.f32))
        for f in fields:
            fb.dense(ti.ijk, shape).place(f)
        scratch = C.Scratch(fb, shape)
        fb.finalize()
        _FIELDS.extend((*fields, scratch))
    return _FIELDS


def _curvature(fill: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """kappa (1/cell) and the interface mask of a closed box holding ``fill`` (N, N, N):
    the solver's classification (interface: partly full, or full beside gas), its
    padding solid, the curvature passes as one step runs them."""
    solver.ensure_taichi("cpu")
    solid = np.zeros(fill.shape, dtype=bool)
    liquid = fill > 0
    gas = ~liquid
    fluid = liquid & (fill >= 1.0) & ~L.neighbour_any(gas, (False, False, False))
    interface = liquid & ~fluid
    flags = np.full(fill.shape, L.GAS, dtype=np.uint8)
    flags[fluid] = L.FLUID
    flags[interface] = L.INTERFACE
    flags[solid] = L.SOLID
    flag, phi, normal, curv, scratch = _fields()
    flag.from_numpy(np.pad(flags, 1, constant_values=L.SOLID))
    phi.from_numpy(np.pad(np.where(fluid, 1.0, fill), 1).astype(np.float32))
    C.interface_curvature(flag, phi, normal, curv, scratch, (False, False, False), False)
    return curv.to_numpy()[1:-1, 1:-1, 1:-1], interface


def test_a_flat_surface_meeting_the_walls_has_no_curvature():
    """Still water whose surface lies just under a cell face (its top layer 99 % full, as
    a tank at rest settles): the wall's cells mirror the liquid in front of them, so the
    level surface stays level at the walls and where two walls meet. (Before, a solid
    cell whose nearest open cell lay diagonally took the centre's fill: at the box's
    vertical edges the surface looked concave, kappa -0.036 per cell, which pulled still
    water up the corners at 2.4 cm/s.)"""
    fill = np.zeros((N, N, N))
    fill[:, :, :8] = 1.0
    fill[:, :, 8] = 0.99
    kappa, interface = _curvature(fill)
    assert interface.sum() == N * N and interface[:, :, 8].all()
    assert np.abs(kappa[interface]).max() < 1e-4


def test_a_half_sphere_against_a_wall_has_the_whole_sphere_s_curvature():
    """A sphere of 7 cells radius centred on the wall face x = 0 (and a quarter of one
    on the edge x = y = 0): mirrored by the wall it is a whole sphere, so kappa is
    2 / R at the contact line as away from it (the same 10 % as in the open; a wall
    that reflected the fill but copied the normals instead of reflecting them lost a
    third of it next to the wall)."""
    radius = 7.0
    for centre in ((0.0, N / 2, N / 2), (0.0, 0.0, N / 2)):
        fill = _sphere_fill((N, N, N), np.array(centre), radius)
        kappa, interface = _curvature(fill)
        at_wall = interface.copy()
        at_wall[1:] = False
        away = interface.copy()
        away[:4] = False
        if centre[1] == 0.0:
            away[:, :4] = False
        for where in (at_wall, away):
            assert where.sum() >= 12
            assert kappa[where].mean() == pytest.approx(2.0 / radius, rel=0.1), (centre, where.sum())
