"""The free-surface LBM on small grids: still water, mass, determinism, resume, blow-up."""

import numpy as np
import pytest

from pourgen.errors import UserError
from pourgen.units import Units

solver = pytest.importorskip("pourgen.sim.solver")
import taichi as ti  # noqa: E402  (installed with the solver)

from pourgen.sim import kernels as K  # noqa: E402
from pourgen.sim import lattice as L  # noqa: E402

TANK = (0.1, 0.05, 0.1)  # m
DEPTH = 0.05


def _tank(cells=24):
    units = Units.from_resolution(TANK, cells, max_speed_m_s=0.5)
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    s.add_liquid_box((0.0, 0.0, 0.0), (TANK[0], TANK[1], DEPTH))
    return s


def _collapse(cells=24):
    """A column collapsing into a tank: splashing, many interface conversions."""
    units = Units.from_resolution((0.1, 0.03, 0.08), cells, max_speed_m_s=1.0)
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    s.add_liquid_box((0.0, 0.0, 0.0), (0.03, 0.03, 0.06))
    s.add_liquid_box((0.0, 0.0, 0.0), (0.1, 0.03, 0.01))
    return s


@pytest.fixture(scope="module")
def still_run():
    """A half-full tank at rest, stepped 0.2 s; records speed, surface and mass."""
    s = _tank()
    h0 = s.fill_fraction().sum(axis=2).mean() * s.units.dx_m
    m0 = s.total_mass()
    speeds, drifts, masses = [], [], []
    for _ in range(10):
        s.step(s.units.steps_for(0.02))
        speeds.append(float(np.linalg.norm(s.velocity_m_s(), axis=-1).max()))
        drifts.append(float(s.fill_fraction().sum(axis=2).mean() * s.units.dx_m - h0))
        masses.append(s.total_mass())
    return s, m0, np.array(speeds), np.array(drifts), np.array(masses)


def test_still_water_stays_still(still_run):
    """Hydrostatic start, so only spurious surface currents remain: they stay under
    1 cm/s (0.7 % of the speed scale, 1.4 m/s at this grid) and the mean surface height
    moves by less than a tenth of a cell."""
    s, _, speeds, drifts, _ = still_run
    assert s.time_s == pytest.approx(0.2, rel=0.01)
    assert speeds.max() < 0.01
    assert np.abs(drifts).max() < 0.1 * s.units.dx_m


def test_still_water_conserves_mass(still_run):
    """Mass moves only as the difference of the two distributions on a link, and excess
    mass is handed to neighbours, never dropped: conservation is exact up to float32
    rounding (~1e-7 relative per cell update, random sign), so 1e-6 relative over the
    run is a tight bound that a real leak (one cell's worth is 3e-4 here) would break."""
    _, m0, _, _, masses = still_run
    assert np.abs(masses - m0).max() / m0 < 1e-6


def test_liquid_box_volume_and_readouts():
    s = _tank()
    dx = s.units.dx_m
    fill = s.fill_fraction()
    assert fill.dtype == np.float32 and fill.shape == s.shape
    assert fill.min() >= 0.0 and fill.max() <= 1.0
    # the box's geometric volume, exactly (it ends on cell faces here)
    assert fill.sum(dtype=np.float64) * dx**3 == pytest.approx(TANK[0] * TANK[1] * DEPTH,
                                                               rel=1e-6)
    # mass-based volume: at reference density, so the hydrostatic compression adds
    # 3 g H / 2 (lattice) on average
    vol = s.liquid_volume_m3()
    expected = TANK[0] * TANK[1] * DEPTH * (1 + 1.5 * s.units.gravity_lattice * DEPTH / dx)
    assert vol == pytest.approx(expected, rel=1e-3)
    lower = np.zeros(s.shape, dtype=bool)
    lower[:, :, : s.shape[2] // 4] = True
    assert s.liquid_volume_in_mask(lower) + s.liquid_volume_in_mask(~lower) == pytest.approx(vol)
    types = s.cell_types()
    assert set(np.unique(types)) == {L.CELL_FLUID, L.CELL_INTERFACE, L.CELL_GAS}
    assert s.velocity_m_s().shape == s.shape + (3,)


def test_partial_box_cells_get_their_covered_fraction():
    units = Units.from_resolution((0.1, 0.1, 0.1), 16, max_speed_m_s=0.5)
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    s.add_liquid_box((0.0, 0.0, 0.0), (0.1, 0.1, 0.0333))
    dx = units.dx_m
    assert s.fill_fraction().sum(dtype=np.float64) * dx**3 == pytest.approx(0.1 * 0.1 * 0.0333,
                                                                             rel=1e-5)
    s.step(1)
    with pytest.raises(UserError, match="before the first step"):
        s.add_liquid_box((0, 0, 0), (0.01, 0.01, 0.01))


def test_collapse_conserves_mass_and_moves():
    """A collapsing column converts hundreds of cells a step; total mass stays within
    1e-5 relative (float32 rounding over ~10^6 cell updates with conversions)."""
    s = _collapse()
    m0 = s.total_mass()
    s.step(300)
    assert abs(s.total_mass() - m0) / m0 < 1e-5
    fill = s.fill_fraction()
    # the column has spread: liquid far from the wall along the floor
    assert fill[s.shape[0] // 2:, :, 0].mean() > 0.5


def test_cpu_runs_are_bit_identical():
    a, b = _collapse(), _collapse()
    a.step(150)
    b.step(150)
    da, db = a.state_dict(), b.state_dict()
    for key in ("f", "flag", "mass", "massex", "phi", "rho"):
        assert np.array_equal(da[key], db[key]), key


def test_state_dict_resume_is_bit_identical():
    a = _collapse()
    a.step(80)
    saved = {k: np.copy(v) for k, v in a.state_dict().items()}
    a.step(70)
    b = _collapse()
    b.load_state_dict(saved)
    assert b.steps == 80
    b.step(70)
    da, db = a.state_dict(), b.state_dict()
    for key in da:
        assert np.array_equal(da[key], db[key]), key
    assert b.time_s == a.time_s
    del saved["bulk"]
    with pytest.raises(UserError, match="lacks bulk"):
        b.load_state_dict(saved)


def test_blow_up_names_the_step():
    s = _tank(16)
    s.step(3)
    d = s.state_dict()
    d["f"][8, 8, 4, :] = np.nan
    s.load_state_dict(d)
    with pytest.raises(solver.SimulationBlowUp, match="at step 4"):
        s.step(5)


def test_unknown_arch_and_bad_inputs_are_user_errors():
    units = Units.from_resolution((0.1, 0.1, 0.1), 16, max_speed_m_s=0.5)
    with pytest.raises(UserError, match="arch"):
        solver.FreeSurfaceLBM(units, arch="tpu")
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    with pytest.raises(UserError, match="lo < hi"):
        s.add_liquid_box((0.05, 0, 0), (0.01, 0.1, 0.1))
    with pytest.raises(UserError, match="shape"):
        s.add_liquid_mask(np.ones((3, 3, 3), dtype=bool))
    with pytest.raises(UserError, match="no moving obstacle"):
        s.set_obstacle_pose("cup", np.eye(4))


@ti.kernel
def _eddy_tau(f: ti.types.ndarray(dtype=ti.f32, ndim=4), g: ti.f32, tau0: ti.f32,
              les_c: ti.f32, force_correction: ti.f32,
              out: ti.types.ndarray(dtype=ti.f32, ndim=3)):
    """The collision's relaxation time per interior cell of padded distributions ``f``
    (X, Y, Z, 19), with the density and velocity the stream-collide step derives; the
    Guo correction scaled by ``force_correction`` (1: as the solver, 0: left out)."""
    for i, j, k in out:
        fin = ti.Vector.zero(ti.f32, 19)
        for q in ti.static(range(19)):
            fin[q] = f[i + 1, j + 1, k + 1, q]
        P, D = K.pair_sums(fin)
        rho, jm = K.pair_moments(fin[0], P, D)
        u = jm / rho + ti.Vector([0.0, 0.0, -0.5 * g])
        out[i, j, k] = K.eddy_tau(P, rho, 1.0 / rho, u, -force_correction * rho * g, tau0,
                                  les_c)


def test_eddy_viscosity_vanishes_in_uniform_acceleration():
    """A periodic box of liquid falls freely under gravity: it accelerates uniformly, with
    no strain anywhere, so the Smagorinsky eddy viscosity must vanish (tau = tau0). The
    non-equilibrium momentum flux of Guo-forced distributions carries -(F u + u F) / 2
    besides the strain; the eddy viscosity estimated without that correction is
    ~1e-5 in tau here (at lattice speed 0.1 under g = 1e-3), 50 times the corrected one
    (float32 rounding of second moments ~1/3)."""
    units = Units(dx_m=1e-3, dt_s=1e-3, shape=(8, 8, 8), viscosity_m2_s=1e-4 / 3.0,
                         gravity_m_s2=1.0)
    assert units.gravity_lattice == pytest.approx(1e-3) and units.tau == pytest.approx(0.6)
    s = solver.FreeSurfaceLBM(units, arch="cpu", free_surface=False,
                              periodic=(True, True, True), smagorinsky=0.1)
    s.step(100)
    f = np.ascontiguousarray(s.state_dict()["f"])
    uz = units.to_lattice_velocity(s.velocity_m_s()[..., 2])
    assert uz == pytest.approx(-99.5e-3, rel=1e-4)  # g t, uniform (t = 99.5: Guo's half step)
    les_c = 18.0 * 0.1**2
    tau = np.zeros(units.shape, dtype=np.float32)
    _eddy_tau(f, units.gravity_lattice, units.tau, les_c, 1.0, tau)
    assert np.abs(tau - units.tau).max() < 2e-7
    _eddy_tau(f, units.gravity_lattice, units.tau, les_c, 0.0, tau)
    assert (tau - units.tau).min() > 5e-6
