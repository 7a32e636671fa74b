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


def _thread_pair(s, gap_cells, growth=0.0):
    """Two parcels of a cell's mass each, at rest, ``gap_cells`` apart along x at the same
    height high above the pool, the second born after the first (one thread)."""
    st = s.state_dict()
    z = s.shape[2] - 4.0
    st["parcels/pos"] = np.array([[8.5, 7.5, z], [8.5 + gap_cells, 7.5, z]], dtype=np.float32)
    st["parcels/vel"] = np.zeros((2, 3), np.float32)
    st["parcels/mass"] = np.ones(2, np.float32)
    st["parcels/pid"] = np.array([0, 1], np.int32)
    st["parcels/prev"] = np.array([-1, 0], np.int32)
    st["parcels/born"] = np.zeros(2, np.int32)
    st["parcels/growth"] = np.array([0.0, growth], np.float32)
    counts = st["parcels/counts"].copy()
    counts[ParcelSet.IN_USE], counts[ParcelSet.NEXT_ID] = 2, 2
    st["parcels/counts"] = counts
    s.load_state_dict(st)


def test_a_thread_between_parcels_pulls_them_together_and_grows_to_breakup():
    """Two parcels joined by a thread: the thread's tension pi r sigma (r from continuity)
    pulls them together, equal and opposite, so their mass centre falls freely; its
    Rayleigh-Plateau mode grows at omega(r) a step; a broken thread pulls no more."""
    s = _pool_and_drops([])
    sigma, nu = s.units.surface_tension_lattice, (s.units.tau - 0.5) / 3.0
    gap = 4.0
    _thread_pair(s, gap)
    steps = 40
    s.step(steps)
    st = s.state_dict()
    pos, growth = st["parcels/pos"].astype(np.float64), st["parcels/growth"]
    assert len(pos) == 2
    # the mass centre: no sideways motion, and the same height for both (a free fall)
    assert np.mean(pos[:, 0]) == pytest.approx(8.5 + gap / 2, abs=1e-4)
    assert pos[0, 2] == pytest.approx(pos[1, 2], abs=1e-5)
    # reference: the same step in float64 (tension, Trouton viscosity, growth)
    x, v, grown = np.array([0.0, gap]), np.zeros(2), 0.0
    for _ in range(steps):
        length = x[1] - x[0]
        r = math.sqrt(1.0 / (math.pi * length))
        grown += math.sqrt(sigma / r**3) / (math.sqrt(8.0) + 6.0 * nu / math.sqrt(sigma * r))
        pull = math.pi * r * sigma + min(3.0 * nu * math.pi * r * r / length, 0.25) * (v[1] - v[0])
        a = np.array([pull, -pull])
        x, v = x + v + 0.5 * a, v + a
    assert pos[1, 0] - pos[0, 0] == pytest.approx(x[1] - x[0], abs=1e-4)
    assert gap - (pos[1, 0] - pos[0, 0]) > 0.01, "pulled together"
    assert growth[1] == pytest.approx(grown, rel=1e-4)

    s = _pool_and_drops([])
    _thread_pair(s, gap, growth=7.0)  # (parcel_mesh.BREAKUP_GROWTHS)
    s.step(steps)
    pos = s.state_dict()["parcels/pos"]
    assert pos[1, 0] - pos[0, 0] == pytest.approx(gap, abs=1e-6), "a broken thread does not pull"
