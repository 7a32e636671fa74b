"""Parcels: liquid the grid cannot hold flies on ballistically and lands, keeping its mass."""

import math

import numpy as np
import pytest

from pourgen.errors import UserError
from pourgen.units import Units

solver = pytest.importorskip("pourgen.sim.solver")
from pourgen.sim import lattice as L  # noqa: E402
from pourgen.sim.parcels import ParcelSet  # noqa: E402
from tests.sim.test_moving import CELLS, DOMAIN, tipping_cup  # noqa: E402

ROOM = 256  # parcels: one field set (and one kernel build) for every test here
POOL_M = 0.02  # 4 cells of still water on the floor


def _units():
    return Units.from_resolution(DOMAIN, CELLS, max_speed_m_s=1.0)


def _pool_and_drops(drops, room=ROOM):
    """The tipping cup's grid with a still pool on its floor and one-cell drops at rest
    at the (i, j, k) cells ``drops``."""
    s = solver.FreeSurfaceLBM(_units(), arch="cpu", parcels=room)
    s.add_liquid_box((0.0, 0.0, 0.0), (DOMAIN[0], DOMAIN[1], POOL_M))
    mask = np.zeros(s.shape, dtype=bool)
    for c in drops:
        mask[c] = True
    s.add_liquid_mask(mask)
    return s


def _drop_lattice(levels):
    """Drops three cells apart (each its own parcel: no two within parcels.CHAIN_REACH)
    on the planes ``levels``: 36 a plane."""
    nx, ny = CELLS, CELLS // 2
    return [(i, j, k) for k in levels for i in range(1, nx - 1, 3) for j in range(1, ny - 1, 3)]


def _issued(s):
    return int(s.state_dict()["parcels/counts"][ParcelSet.NEXT_ID])


def test_a_drop_falls_as_a_parcel_on_the_parabola_and_lands_in_the_pool():
    """A drop a cell across high above still water has no liquid to move with on the grid
    (it used to hang there as gas-cell mass): it becomes one parcel, falls as a body
    released from rest does (the exact step of constant acceleration), and gives its mass
    back to the pool, all to float32 rounding; the resolved pool makes no parcels."""
    cell = (14, 7, 15)
    s = _pool_and_drops([cell])
    units = s.units
    m0 = s.total_mass()
    s.step(1)
    p = s.parcels()
    assert len(p["id"]) == 1 and _issued(s) == 1
    assert p["volume_m3"][0] == pytest.approx(units.dx_m**3, rel=2e-3)  # the drop's mass, whole
    centre_z = (cell[2] + 0.5) * units.dx_m
    z1, w1 = p["position_m"][0, 2], p["velocity_m_s"][0, 2]
    g = 9.81
    for n in range(10, 200, 10):
        s.step(10)
        p = s.parcels()
        if not len(p["id"]):
            break
        t = n * units.dt_s
        assert p["position_m"][0, 2] == pytest.approx(z1 + w1 * t - 0.5 * g * t * t, abs=1e-3 * units.dx_m)
        assert np.allclose(p["position_m"][0, :2], (np.array(cell[:2]) + 0.5) * units.dx_m, atol=1e-6)
    fall_s = math.sqrt(2 * (centre_z - POOL_M) / g)
    s.step(units.steps_for(fall_s + 0.05) - s.steps)
    assert len(s.parcels()["id"]) == 0, "landed"
    assert _issued(s) == 1, "the still pool made no parcels"
    assert abs(s.total_mass() - m0) / m0 < 1e-6
    above = (np.arange(s.shape[2]) + 0.5) * units.dx_m > POOL_M + 2 * units.dx_m
    assert s.mass_field()[:, :, above].sum() == 0.0, "no mass left in the air"


def _run(s, steps, every=25):
    for _ in range(steps // every):
        s.step(every)


def test_parcel_runs_are_bit_identical_and_resume_bit_identically():
    """72 drops, in two layers, fall into the pool column by column: two runs give the
    same fields and parcels bit for bit, and a run stopped mid-flight and resumed from its
    state gives them too."""
    drops = _drop_lattice([12, 15])
    a = _pool_and_drops(drops)
    _run(a, 150)
    assert len(a.parcels()["id"]) == len(drops), "all in flight mid-way"
    half = a.state_dict()
    _run(a, 150)
    end_a = a.state_dict()
    assert len(a.parcels()["id"]) == 0 and end_a["parcels/counts"][ParcelSet.NEXT_ID] == len(drops)

    b = _pool_and_drops(drops)
    _run(b, 300)
    end_b = b.state_dict()
    del b
    c = _pool_and_drops([])
    c.load_state_dict(half)
    _run(c, 150)
    end_c = c.state_dict()
    for key, want in end_a.items():
        assert np.array_equal(end_b[key], want), key
        assert np.array_equal(end_c[key], want), key


def test_a_full_parcel_store_says_so_and_keeps_the_mass():
    drops = _drop_lattice([12])  # 36 drops, room for 16
    s = _pool_and_drops(drops, room=16)
    m0 = s.total_mass()
    with pytest.raises(UserError, match=r"parcel store full \(16 parcels\).*sim.parcel_capacity"):
        s.step(1)
    assert abs(s.total_mass() - m0) / m0 < 1e-6


def test_parcels_need_the_tiled_step():
    with pytest.raises(UserError, match="parcels need"):
        solver.FreeSurfaceLBM(_units(), arch="cpu", tile=0, parcels=16)
    with pytest.raises(UserError, match="parcel capacity"):
        solver.FreeSurfaceLBM(_units(), arch="cpu", parcels=-1)


def _mid_air(s):
    """Cells holding liquid mass that the grid cannot move: gas cells with mass, and
    interface cells with no liquid neighbour and no wall to rest on."""
    st = s.state_dict()
    flag, mass = st["flag"], st["mass"]
    inner = (slice(1, -1),) * 3
    gas_mass = (flag[inner] == L.GAS) & (mass[inner] != 0)
    liquid = (flag & (L.FLUID | L.INTERFACE)) != 0
    solid = (flag & L.SOLID) != 0
    near_liquid = np.zeros(flag.shape, dtype=bool)
    near_solid = np.zeros(flag.shape, dtype=bool)
    for c in L.C[1:]:
        near_liquid |= np.roll(liquid, shift=tuple(-np.array(c)), axis=(0, 1, 2))
        near_solid |= np.roll(solid, shift=tuple(-np.array(c)), axis=(0, 1, 2))
    lone = (flag == L.INTERFACE) & ~near_liquid & ~near_solid
    return int(gas_mass.sum() + lone[inner].sum())


def test_no_liquid_hangs_in_mid_air_when_a_cup_pours():
    """The tipping cup pours a stream that breaks up on this coarse grid. Without parcels
    drops cut off from the rest turn into gas-cell mass that hangs where it was; with them
    no cell ever holds liquid the grid cannot move, and the total mass (grid and parcels)
    stays within 1e-5."""
    rate = math.radians(90) / 0.6

    def pour(parcels, stop_when_hanging):
        s, pose = tipping_cup(parcels=parcels)
        m0 = s.total_mass()
        quarter = max(s.units.steps_for(1 / 30) // 4, 1)
        worst = 0
        for _ in range(27):  # 0.9 s at 30 frames a second, the cup moved 4 times a frame
            for _ in range(4):
                s.step(quarter)
                s.set_obstacle_pose("cup", pose(min(rate * s.time_s, math.radians(90))))
            worst = max(worst, _mid_air(s))
            if stop_when_hanging and worst:
                break
        return worst, abs(s.total_mass() - m0) / m0, s

    hanging, _, _ = pour(0, stop_when_hanging=True)
    assert hanging > 0, "the check finds liquid hanging in the air without parcels"
    hanging, drift, s = pour(ROOM, stop_when_hanging=False)
    assert hanging == 0
    assert drift < 1e-5
    assert _issued(s) > 0, "the stream made parcels"
