"""Units: SI <-> lattice conversion, and refusal of unstable settings."""

import math

import pytest

from pourgen.errors import UserError
from pourgen.units import Units


def test_from_resolution_chooses_dx_and_dt():
    u = Units.from_resolution((0.2, 0.1, 0.05), 64, max_speed_m_s=2.0, free_fall_height_m=0.0)
    assert u.dx_m == pytest.approx(0.2 / 64)
    assert u.shape == (64, 32, 16)
    # the speed scale maps to the lattice limit
    assert u.to_lattice_velocity(2.0) == pytest.approx(0.1)
    assert u.to_si_velocity(u.to_lattice_velocity(0.7)) == pytest.approx(0.7)
    assert u.gravity_lattice == pytest.approx(9.81 * u.dt_s**2 / u.dx_m)
    assert u.to_si_length(u.to_lattice_length(0.07)) == pytest.approx(0.07)
    assert u.to_si_time(u.steps_for(0.5)) == pytest.approx(0.5, abs=u.dt_s)
    assert u.to_si_volume(1.0) == pytest.approx(u.dx_m**3)
    assert u.to_lattice_angular_velocity(2.0) == pytest.approx(2.0 * u.dt_s)
    assert u.tau == pytest.approx(0.5 + 3 * 1e-6 * u.dt_s / u.dx_m**2)
    text = u.describe()
    assert "1 cell = 3.12 mm" in text and "1 step = " in text and "tau = " in text


def test_free_fall_over_the_domain_sets_the_speed_scale():
    """Liquid falling through the domain height reaches sqrt(2 g h) whatever was expected."""
    u = Units.from_resolution((0.1, 0.1, 0.2), 32, max_speed_m_s=0.1)
    assert u.speed_scale_m_s == pytest.approx(math.sqrt(2 * 9.81 * 0.2))
    assert u.to_lattice_velocity(u.speed_scale_m_s) == pytest.approx(0.1)


@pytest.mark.parametrize("kwargs, words", [
    ({"lattice_speed_limit": 0.5}, "lattice speed limit"),
    ({"cells_longest": 4}, "too coarse"),
    ({"viscosity_m2_s": 1e-12}, "too close to 0.5"),
    ({"viscosity_m2_s": 1.0}, "too viscous"),
    ({"max_speed_m_s": 0.0}, "max_speed_m_s"),
    ({"gravity_m_s2": 2e4, "max_speed_m_s": 1e-3, "free_fall_height_m": 0.0}, "hydrostatic"),
])
def test_unstable_settings_are_refused_saying_why(kwargs, words):
    args = {"domain_m": (0.1, 0.1, 0.1), "cells_longest": 32, "max_speed_m_s": 1.0}
    args.update(kwargs)
    with pytest.raises(UserError, match=words):
        Units.from_resolution(**args)


def test_as_dict_is_plain():
    u = Units.from_resolution((0.1, 0.1, 0.1), 16, max_speed_m_s=1.0)
    d = u.as_dict()
    assert d["shape"] == [16, 16, 16] and d["dx_m"] == u.dx_m and d["tau"] == u.tau


def test_surface_tension_in_lattice_units():
    """sigma dt^2 / (rho dx^3): mass in units of rho dx^3, so a lattice pressure times
    rho dx^2 / dt^2 is pascals; water's 0.072 N/m unless set (0 turns it off)."""
    u = Units.from_resolution((0.01, 0.01, 0.01), 32, max_speed_m_s=1.0, free_fall_height_m=0.0)
    assert u.surface_tension_n_m == 0.072 and u.density_kg_m3 == 998.0
    assert u.surface_tension_lattice == pytest.approx(0.072 * u.dt_s**2 / (998.0 * u.dx_m**3))
    # the Laplace jump of a drop of R cells, in lattice pressure, is 2 sigma_lattice / R
    r_cells = 8.0
    jump_pa = u.to_si_pressure(2 * u.surface_tension_lattice / r_cells)
    assert jump_pa == pytest.approx(2 * 0.072 / u.to_si_length(r_cells))
    d = u.as_dict()
    assert d["surface_tension_n_m"] == 0.072 and d["surface_tension_lattice"] > 0
    off = Units.from_resolution((0.01, 0.01, 0.01), 32, max_speed_m_s=1.0,
                                free_fall_height_m=0.0, surface_tension_n_m=0.0)
    assert off.surface_tension_lattice == 0.0 and off.capillary_dt_limit_s == math.inf


def test_capillary_time_step_limit_is_enforced():
    """dt < sqrt(rho dx^3 / (2 pi sigma)) (Brackbill et al. 1992): 0.1 mm cells at a
    speed scale of 1 cm/s (no gravity) take 1 ms steps, over the 0.047 ms limit for water."""
    args = {"domain_m": (0.0032, 0.0032, 0.0032), "cells_longest": 32, "max_speed_m_s": 0.01,
            "free_fall_height_m": 0.0, "gravity_m_s2": 0.0}
    with pytest.raises(UserError, match=r"capillary limit sqrt\(rho dx\^3 / \(2 pi sigma\)\)") as err:
        Units.from_resolution(**args)
    message = str(err.value)
    assert "\n" not in message and "raise max_speed_m_s" in message and "surface tension" in message
    limit = math.sqrt(998.0 * 1e-4**3 / (2 * math.pi * 0.072))
    assert f"{limit:.3g} s" in message
    # the same grid without surface tension, or with steps under the limit, is accepted
    Units.from_resolution(**args, surface_tension_n_m=0.0)
    ok = Units.from_resolution(**dict(args, max_speed_m_s=0.5))
    assert ok.dt_s < ok.capillary_dt_limit_s


def test_negative_surface_tension_is_refused():
    with pytest.raises(UserError, match="surface tension must be >= 0"):
        Units.from_resolution((0.1, 0.1, 0.1), 16, max_speed_m_s=1.0, surface_tension_n_m=-0.01)
