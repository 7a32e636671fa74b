"""The liquids table, ``sim.liquid`` into Units and the render variable ``liquid``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pourgen.config import DatasetConfig, RenderConfig, SimConfig, load_config
from pourgen.errors import UserError
from pourgen.liquids import LIQUIDS, get_liquid, match_liquids
from pourgen.render.variables import apply_overrides, sample_render_variables
from pourgen.sim.pour import PRESETS, frame_units
from pourgen.sim.scene import build_scene
from pourgen.variants import get_variant


def test_table_holds_the_kinds_of_liquid_asked_for():
    assert {"water", "apple_juice", "coffee", "milk", "olive_oil", "honey"} <= set(LIQUIDS)
    for liquid in LIQUIDS.values():
        assert liquid.density_kg_m3 > 500 and liquid.viscosity_m2_s > 0 and liquid.surface_tension_n_m > 0
        assert 1.3 < liquid.ior < 1.6
        assert len(liquid.absorption_per_m) == len(liquid.scattering_per_m) == 3
        assert min(liquid.absorption_per_m + liquid.scattering_per_m) >= 0
        assert len(liquid.source) > 40
    milk, coffee, juice = LIQUIDS["milk"], LIQUIDS["coffee"], LIQUIDS["apple_juice"]
    # milk: turbid, scattering dominates absorption by orders of magnitude in every channel
    assert all(s > 100 * a for s, a in zip(milk.scattering_per_m, milk.absorption_per_m))
    # coffee: dark, absorption dominates; juice: clear, absorbs blue most (a yellow tint)
    assert all(a > 3 * s for s, a in zip(coffee.scattering_per_m, coffee.absorption_per_m))
    assert juice.absorption_per_m[2] > juice.absorption_per_m[1] > juice.absorption_per_m[0]
    assert max(juice.scattering_per_m) < 1.0
    # the viscous ones: oil ~ 90x water, honey ~ 7000x
    assert LIQUIDS["olive_oil"].viscosity_m2_s > 50 * LIQUIDS["water"].viscosity_m2_s
    assert LIQUIDS["honey"].viscosity_m2_s > 50 * LIQUIDS["olive_oil"].viscosity_m2_s


def test_water_is_what_the_solver_always_took():
    water = LIQUIDS["water"]
    assert (water.density_kg_m3, water.viscosity_m2_s, water.surface_tension_n_m) == (998.0, 1e-6, 0.072)


def test_lookups_refuse_unknown_names_in_one_line():
    with pytest.raises(UserError, match="one of water"):
        get_liquid("beer")
    assert match_liquids("*oil*") == ["olive_oil"]
    with pytest.raises(UserError, match="matches no liquid"):
        match_liquids("z*")


def test_sim_liquid_sets_the_physics_and_surface_tension_can_override_it():
    honey = SimConfig(liquid="honey").liquid_properties()
    assert honey == LIQUIDS["honey"]
    assert SimConfig(liquid="honey", surface_tension_n_m=0.0).liquid_properties().surface_tension_n_m == 0.0
    # the liquid's own value written out is the same config as leaving it unset
    assert SimConfig(surface_tension_n_m=0.072) == SimConfig()
    with pytest.raises(UserError, match="sim.liquid"):
        SimConfig(liquid="beer")
    with pytest.raises(UserError, match="-1 for the liquid's"):
        SimConfig(surface_tension_n_m=-0.5)
    assert load_config(DatasetConfig, None, ["sim.liquid=milk"]).sim.liquid == "milk"
    assert DatasetConfig().sim.liquid == "water"


@pytest.fixture(scope="module")
def scene():
    return build_scene(get_variant("cup-bowl-f60-slow"), PRESETS["quick"].dx_m)


def test_units_carry_each_liquid(scene):
    water_units, n = frame_units(scene, PRESETS["quick"], 30)
    for liquid in LIQUIDS.values():
        units, per_frame = frame_units(scene, PRESETS["quick"], 30, liquid.surface_tension_n_m, liquid)
        assert per_frame == n and units.dt_s == water_units.dt_s  # the step is set by the fall speed
        assert units.viscosity_m2_s == liquid.viscosity_m2_s and units.density_kg_m3 == liquid.density_kg_m3
        # tau - 1/2 scales with the viscosity
        ratio = (units.tau - 0.5) / (water_units.tau - 0.5)
        assert ratio == pytest.approx(liquid.viscosity_m2_s / 1e-6, rel=1e-9)
    assert frame_units(scene, PRESETS["quick"], 30)[0] == water_units  # water by default, as before


def test_a_liquid_this_preset_cannot_run_is_refused_naming_a_preset_that_can(scene):
    syrup = dataclasses.replace(LIQUIDS["honey"], name="thick_syrup", viscosity_m2_s=0.2)
    paper = build_scene(get_variant("cup-bowl-f60-slow"), PRESETS["paper"].dx_m)
    with pytest.raises(UserError) as refused:
        frame_units(paper, PRESETS["paper"], 30, syrup.surface_tension_n_m, syrup)
    message = str(refused.value)
    assert "\n" not in message and "thick_syrup" in message and "relaxation time" in message
    assert "sim.preset=quick" in message  # the coarse grid runs it (tau ~ 5.3; 14.5 on the paper grid)
    frame_units(scene, PRESETS["quick"], 30, syrup.surface_tension_n_m, syrup)  # and indeed it does
    tar = dataclasses.replace(syrup, name="tar", viscosity_m2_s=50.0)
    with pytest.raises(UserError, match="no preset runs it"):
        frame_units(scene, PRESETS["quick"], 30, tar.surface_tension_n_m, tar)


def test_render_liquid_sets_the_optics_unless_they_are_set():
    rng = lambda: np.random.default_rng(7)  # noqa: E731
    plain = sample_render_variables(rng(), "all", {})
    assert plain.liquid is None and plain.absorption_per_m == plain.scattering_per_m == (0.0, 0.0, 0.0)
    milk = sample_render_variables(rng(), "all", RenderConfig(liquid="milk").variable_specs())
    assert (milk.ior, milk.absorption_per_m, milk.scattering_per_m) == (
        LIQUIDS["milk"].ior, LIQUIDS["milk"].absorption_per_m, LIQUIDS["milk"].scattering_per_m)
    # every other variable drawn as without the liquid (its draw comes after theirs)
    same = {k: v for k, v in dataclasses.asdict(milk).items() if k not in ("liquid", "ior", "absorption_per_m",
                                                                           "scattering_per_m")}
    assert same == {k: v for k, v in dataclasses.asdict(plain).items() if k in same}
    specs = RenderConfig(liquid="milk", ior=1.5, absorption_per_m=[1, 2, 3]).variable_specs()
    mixed = sample_render_variables(rng(), "all", json.loads(json.dumps(specs)))  # as a job reads them
    assert mixed.ior == 1.5 and mixed.absorption_per_m == (1.0, 2.0, 3.0)
    assert mixed.scattering_per_m == LIQUIDS["milk"].scattering_per_m
    drawn = {sample_render_variables(np.random.default_rng(s), "all",
                                     RenderConfig(liquid="*").variable_specs()).liquid for s in range(60)}
    assert drawn == set(LIQUIDS)
    meta = milk.as_meta()
    assert meta["liquid"] == "milk" and meta["scattering_per_m"] == list(LIQUIDS["milk"].scattering_per_m)
    json.dumps(meta)
    coffee = apply_overrides(plain, {"render.liquid": "coffee"})
    assert coffee.absorption_per_m == LIQUIDS["coffee"].absorption_per_m and coffee.ior == LIQUIDS["coffee"].ior
    grey = apply_overrides(plain, {"liquid": "coffee", "scattering_per_m": 5})
    assert grey.scattering_per_m == (5.0, 5.0, 5.0)


def test_render_optics_refuse_bad_values():
    with pytest.raises(UserError, match="render.liquid"):
        RenderConfig(liquid="beer")
    with pytest.raises(UserError, match=r"\[r, g, b\]"):
        RenderConfig(absorption_per_m=-1)
    with pytest.raises(UserError, match=r"\[r, g, b\]"):
        RenderConfig(scattering_per_m=[[1, 2]])
    assert RenderConfig(absorption_per_m=[[1, 2, 3], 4]).variable_specs()["absorption_per_m"] == {
        "choices": [(1.0, 2.0, 3.0), (4.0, 4.0, 4.0)]}


def test_a_viscous_pour_runs_and_records_its_liquid(tmp_path):
    """A few frames of a pour on a grid coarser than any preset: the solver takes the
    liquid's viscosity (tau in meta.json), the liquid's row is recorded, mass is kept."""
    from pourgen.sim.pour import Preset, simulate_variant

    name = "honey"
    tiny = Preset("tiny", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1, wall_margin_cells=0.4)
    path = simulate_variant("cup-bowl-f60-fast", tmp_path, SimConfig(arch="cpu", duration_s=0.1, liquid=name),
                            preset=tiny, progress=False)
    meta = json.loads((path / "meta.json").read_text())
    liquid = LIQUIDS[name]
    assert meta["config"]["liquid"] == name and meta["liquid"]["viscosity_m2_s"] == liquid.viscosity_m2_s
    units = meta["units"]
    assert units["viscosity_m2_s"] == liquid.viscosity_m2_s and units["density_kg_m3"] == liquid.density_kg_m3
    assert units["surface_tension_n_m"] == liquid.surface_tension_n_m
    assert units["tau"] == pytest.approx(3 * liquid.viscosity_m2_s * units["dt_s"] / units["dx_m"] ** 2 + 0.5)
    assert abs(meta["max_abs_mass_drift"]) < 1e-5


def test_dam_break_front_slows_as_viscosity_rises():
    """Martin & Moyce's column (a = 12 cells) released as water, olive oil and honey: at
    the same time the front of the more viscous liquid has run less far (honey's Reynolds
    number sqrt(g a) a / nu is ~6, water's ~40000), mass kept to 1e-5 in each."""
    import math

    from pourgen.sim.solver import FreeSurfaceLBM
    from pourgen.sim.validate import MARTIN_MOYCE_A_M, dam_break_front
    from pourgen.units import Units

    a, g = MARTIN_MOYCE_A_M, 9.81
    dx = a / 12
    domain = (5.0 * a, 4 * dx, 2.5 * a)
    t_end = 2.0 * math.sqrt(a / (2 * g))  # T = 2: water's front near 2.5 a
    fronts = {}
    for name in ("water", "olive_oil", "honey"):
        liquid = LIQUIDS[name]
        units = Units.from_resolution(domain, int(round(domain[0] / dx)), max_speed_m_s=2.0, gravity_m_s2=g,
                                      viscosity_m2_s=liquid.viscosity_m2_s, density_kg_m3=liquid.density_kg_m3,
                                      surface_tension_n_m=0.0)
        s = FreeSurfaceLBM(units=units, arch="cpu", periodic=(False, True, False))
        s.add_liquid_box((0.0, 0.0, 0.0), (a, domain[1], 2 * a))
        m0 = s.total_mass()
        s.step(units.steps_for(t_end))
        assert abs(s.total_mass() / m0 - 1.0) < 1e-5, name
        fronts[name] = dam_break_front(s.fill_fraction(), units.dx_m) / a
    assert fronts["water"] > 1.8  # the inviscid front (Martin & Moyce: Z ~ 2.2 at T = 2)
    assert fronts["water"] >= fronts["olive_oil"] > fronts["honey"]
    assert fronts["honey"] < fronts["water"] - 0.3
