"""Validation cases at --size small: files on disk and physics against references."""

import csv
import json

import pytest

from pourgen.errors import UserError

validate = pytest.importorskip("pourgen.sim.validate")
pytest.importorskip("pourgen.sim.solver")


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_dam_break_front_follows_martin_moyce(tmp_path):
    """At a = 12 cells the front stays within 10 % of Martin & Moyce on average and 15 %
    at every tabulated point (measured with surface tension: 4.4 % mean, 7.7 % max); the
    experiment's own scatter between repeats is several per cent, and its gate release
    delays the early points."""
    fig = validate.run_case("dam-break", tmp_path, size="small", arch="cpu")
    rows = _rows(tmp_path / "front.csv")
    assert list(rows[0]) == ["t_s", "front_m"]
    meta = json.loads((tmp_path / "meta.json").read_text())
    a = meta["column_width_m"]
    assert meta["column_height_m"] == pytest.approx(2 * a)
    assert meta["gravity_m_s2"] == pytest.approx(9.81)
    assert float(rows[0]["front_m"]) == pytest.approx(a, rel=0.02)
    fronts = [float(r["front_m"]) for r in rows]
    assert fronts[-1] > 3.5 * a
    assert fig["front_mean_abs_rel_error"] < 0.10
    assert fig["front_max_abs_rel_error"] < 0.15
    assert fig["max_abs_mass_drift"] < 1e-5
    assert (tmp_path / "front.png").stat().st_size > 10_000


def test_poiseuille_profile_matches_analytic(tmp_path):
    """Halfway bounce-back walls with TRT: the parabola to within 1 % (measured 0.17 %)."""
    fig = validate.run_case("poiseuille", tmp_path, size="small", arch="cpu")
    assert fig["profile_rel_l2_error"] < 0.01
    assert fig["u_max_m_s"] == pytest.approx(fig["u_max_analytic_m_s"], rel=0.01)
    assert len(_rows(tmp_path / "poiseuille.csv")) == 16
    assert (tmp_path / "poiseuille.png").exists()


@pytest.mark.slow
def test_sloshing_period_and_mass(tmp_path):
    """The first period within 10 % of linear theory with surface tension (measured +1.7 %
    at 32 cells, -0.2 % at 64), mass exact to float32 rounding."""
    fig = validate.run_case("sloshing", tmp_path, size="small", arch="cpu")
    assert abs(fig["period_rel_error"]) < 0.10
    assert fig["max_abs_mass_drift"] < 1e-5
    assert len(_rows(tmp_path / "sloshing.csv")) == 121


def test_still_water_with_surface_tension_stays_still(tmp_path):
    """A half-full tank at rest with water's surface tension (the contact line along four
    walls and four vertical edges) stays under 1 cm/s for 0.5 s. With the earlier wall
    treatment the tank's edges read as concave corners and pulled the water up them:
    2.35 cm/s after 0.2 s; with the walls as mirrors it moves as without surface tension
    (2.3 mm/s)."""
    fig = validate.run_case("still-water", tmp_path, size="small", arch="cpu")
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["units"]["surface_tension_n_m"] == pytest.approx(0.072)
    assert fig["max_speed_m_s"] < 0.01
    assert fig["max_abs_mass_drift"] < 1e-6
    assert (tmp_path / "still_water.png").exists()
    assert list(_rows(tmp_path / "still_water.csv")[0]) == [
        "t_s", "max_speed_m_s", "surface_drift_m", "mass_drift"]


def test_laplace_pressure_of_a_drop(tmp_path):
    """A drop of 8 cells radius at rest, no gravity: the jump inside minus outside within
    10 % of 2 sigma / R (measured +0.13 %), spurious currents (measured 1.6 mm/s) small
    against the capillary speed sqrt(sigma / (rho R)) = 0.27 m/s, mass to float32 rounding."""
    fig = validate.run_case("laplace", tmp_path, size="small", arch="cpu")
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["surface_tension_n_m"] == pytest.approx(0.072)
    assert meta["radius_m"] == pytest.approx(1e-3, rel=0.01)
    assert meta["radius_m"] / meta["units"]["dx_m"] >= 7.9
    laplace = 2 * meta["surface_tension_n_m"] / meta["radius_m"]
    assert meta["pressure_jump_pa"] == pytest.approx(laplace, rel=0.10)
    assert fig["pressure_rel_error"] == pytest.approx(meta["pressure_jump_pa"] / laplace - 1)
    assert 0 < meta["max_speed_m_s"] < 0.03
    assert fig["max_abs_mass_drift"] < 1e-5
    rows = _rows(tmp_path / "laplace.csv")
    assert list(rows[0]) == ["t_s", "pressure_jump_pa", "max_speed_m_s", "equivalent_radius_m",
                             "mass_drift"]
    assert (tmp_path / "laplace.png").stat().st_size > 10_000


def test_capillary_wave_frequency(tmp_path):
    """A standing capillary-gravity wave (lambda = 64 cells, 2.25 periods): its frequency
    within 10 % of omega^2 = (g k + sigma k^3 / rho) tanh(k h) (measured -3.6 %), and far
    from the gravity-only frequency (half of it): surface tension sets it."""
    fig = validate.run_case("capillary-wave", tmp_path, size="small", arch="cpu")
    assert abs(fig["omega_rel_error"]) < 0.10
    assert fig["omega_gravity_only_rad_s"] < 0.6 * fig["omega_theory_rad_s"]
    assert fig["max_abs_mass_drift"] < 1e-5
    assert fig["damping_1_s"] > 0
    assert len(_rows(tmp_path / "capillary_wave.csv")) == 112


def test_unknown_case_lists_the_cases(tmp_path):
    with pytest.raises(UserError, match="still-water, sloshing, dam-break, poiseuille, laplace, "
                                        "capillary-wave"):
        validate.run_case("tsunami", tmp_path)
    with pytest.raises(UserError, match="small, full"):
        validate.run_case("dam-break", tmp_path, size="huge")


def test_a_falling_jet_of_parcels_stays_one_piece():
    """Water fed through a nozzle (r0 = 1.6 cells) falls 10 cm: on the grid alone it breaks
    into pieces (12 at this size), as parcels it stays one piece over the 10 cm, with the
    mass fed in kept to 1e-5. Its radius is within 30 % of continuity (19 % measured: the
    stream starts at about 0.7 v0, docs/validation.md)."""
    from pourgen.sim import falling_jet

    fig = falling_jet.vertical("small", True, "cpu")
    assert fig["pieces_median"] == 1
    assert fig["mass_drift"] < 1e-5
    assert fig["radius_max_abs_rel_error"] < 0.3
    assert (fig["radius_m"] > 0).all(), "liquid at every height of the 10 cm"
