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
