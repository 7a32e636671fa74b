"""The inflow: a nozzle feeds liquid at a fixed speed, and the mass check counts it."""

import math

import numpy as np
import pytest

from pourgen.errors import UserError
from pourgen.sim.inflow import WALL_CELLS, nozzle_cells

DX = 0.0025


def test_the_nozzle_is_a_disc_across_its_axis_with_a_cap_upstream_and_a_ring():
    shape = (24, 24, 40)
    disc, solid = nozzle_cells(shape, (0.0, 0.0, 0.0), DX, (0.03, 0.03, 0.09), 0.005, (0, 0, -0.5))
    planes = np.flatnonzero(disc.any(axis=(0, 1)))
    assert planes.tolist() == [36, 37]  # the plane holding z = 0.09 m (the exit) and the one above
    assert (disc[:, :, 36] == disc[:, :, 37]).all()
    assert disc[:, :, 36].sum() == pytest.approx(math.pi * (0.005 / DX) ** 2, rel=0.25)
    assert not (disc & solid).any()
    # the cap lies upstream (above a downward nozzle), the ring beside both layers
    assert solid[:, :, 38].sum() >= disc[:, :, 36].sum() and not solid[:, :, 35].any()
    for k in (36, 37):
        ii, jj = np.nonzero(solid[:, :, k])
        r = np.hypot(ii + 0.5 - 12, jj + 0.5 - 12)
        assert r.min() > 0.005 / DX and r.max() <= 0.005 / DX + WALL_CELLS
    # along x: the disc is two planes of constant i, the cap before them
    disc, solid = nozzle_cells(shape, (0.0, 0.0, 0.0), DX, (0.01, 0.03, 0.05), 0.004, (0.5, 0, 0))
    assert np.flatnonzero(disc.any(axis=(1, 2))).tolist() == [3, 4]
    assert solid[2].any() and not solid[5].any()


@pytest.mark.parametrize("centre, radius, velocity, message", [
    ((0.03, 0.03, 0.05), 0.005, (0.3, 0.0, -0.4), "along one axis"),
    ((0.03, 0.03, 0.05), 0.005, (0.0, 0.0, 0.0), "along one axis"),
    ((0.03, 0.03, 0.05), 0.0, (0.0, 0.0, -0.5), "radius must be > 0"),
    ((0.03, 0.03, 0.0995), 0.005, (0.0, 0.0, -0.5), "outside the domain"),
    ((0.03, 0.03, 0.05), 0.0005, (0.0, 0.0, -0.5), "covers no cell centre"),
])
def test_an_impossible_nozzle_is_refused_in_one_line(centre, radius, velocity, message):
    with pytest.raises(UserError, match=message):
        nozzle_cells((24, 24, 40), (0.0, 0.0, 0.0), DX, centre, radius, velocity)


solver = pytest.importorskip("pourgen.sim.solver")


def test_a_jet_falls_from_the_nozzle_with_the_mass_it_was_fed():
    """A downward nozzle in a closed box: the mass fed is the flow rate (disc area x
    speed) times the time, the liquid reaches the floor, and the total mass is the start
    plus what was fed to float32 rounding."""
    from pourgen.units import Units

    units = Units.from_resolution((0.06, 0.06, 0.1), 40, max_speed_m_s=1.5, free_fall_height_m=0.0)
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    v0 = 0.5
    s.add_inflow((0.03, 0.03, 0.09), 0.005, (0.0, 0.0, -v0))
    disc, _ = nozzle_cells(s.shape, s.origin_m, units.dx_m, (0.03, 0.03, 0.09), 0.005, (0, 0, -v0))
    exit_cells = disc.sum() // 2  # the exit's layer of the two
    m0 = s.total_mass()
    assert m0 == 0.0
    t = 0.2
    s.step(units.steps_for(t))
    fed = s.inflow_mass()
    # per step a full disc leaves at u0 = v0 dt / dx cells a step
    expected = exit_cells * units.to_lattice_velocity(v0) * s.steps
    assert fed == pytest.approx(expected, rel=0.15)
    assert abs(s.total_mass() - fed) / fed < 1e-5
    # what left the nozzle over the first t - t_fall (0.094 s to fall 8.75 cm) has landed:
    # about half; the floor's centimetre holds a share of it (the rest splashes up)
    fill = s.fill_fraction()
    t_fall = (-v0 + math.sqrt(v0**2 + 2 * 9.81 * 0.0875)) / 9.81
    landed = fed * (t - t_fall) / t
    assert 0.15 * landed < fill[:, :, :4].sum() < landed
