"""A user's own containers: ``[sim] pourer_mesh`` / ``target_mesh`` through a dataset
config, from an OBJ cup written here, to a real pour and a rendered frame; the meshes
that cannot be containers refused in one line (exit 2) before anything is written."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from pourgen.config import DatasetConfig, SimConfig, load_config
from pourgen.errors import UserError
from pourgen.geometry import load_container
from pourgen.pipeline.plan import plan_jobs
from pourgen.records import VISIBLE_POURER, VISIBLE_TARGET, DatasetIndex, RenderRecord, SimulationRecord
from pourgen.variants import pour_id, select_variants

# a beaker: 7.2 cm across, 9 cm tall, 8 mm walls, a 1 cm floor; inside 5.6 cm x 8 cm
RADIUS_M, HEIGHT_M, WALL_M, FLOOR_M = 0.036, 0.09, 0.008, 0.01
INNER_M3 = np.pi * (RADIUS_M - WALL_M) ** 2 * (HEIGHT_M - FLOOR_M)


def revolved(profile_rz: list[tuple[float, float]], scale: float = 1.0) -> trimesh.Trimesh:
    """The (r, z) polyline turned about the z axis, in metres times ``scale``."""
    return trimesh.creation.revolve(np.asarray(profile_rz, dtype=np.float64) * scale, sections=48)


def beaker_profile() -> list[tuple[float, float]]:
    """The beaker's solid in section: from the axis under the floor, round the outside,
    over the rim and down the inside to the axis on the floor (a closed solid)."""
    r, h, w, b = RADIUS_M, HEIGHT_M, WALL_M, FLOOR_M
    return [(0.0, 0.0), (r, 0.0), (r, h), (r - w, h), (r - w, b), (0.0, b)]


@pytest.fixture
def beaker(tmp_path):
    path = tmp_path / "meshes" / "beaker.obj"
    path.parent.mkdir()
    mesh = revolved(beaker_profile())
    mesh.apply_translation([0.2, -0.1, 0.3])  # anywhere: the loader stands it on its base
    mesh.export(path)
    return path


def test_the_obj_beaker_is_a_container_of_its_inner_volume(beaker):
    c = load_container(beaker, "pourer")
    assert c.kind == "beaker" and c.mesh.is_watertight
    assert np.allclose(c.mesh.bounds, [[-RADIUS_M, -RADIUS_M, 0.0], [RADIUS_M, RADIUS_M, HEIGHT_M]], atol=1e-9)
    assert c.inner_volume_m3 == pytest.approx(INNER_M3, rel=0.02)  # 48 facets and ~1 mm voxels
    assert c.cavity.floor_z_m == pytest.approx(FLOOR_M, abs=1e-3)
    assert c.lip_m == pytest.approx([RADIUS_M, 0.0, HEIGHT_M])
    z = c.fill_level_z_m(0.6)  # the fill: 60 % of the inner volume below the level
    assert c.cavity.volume_below(z) == pytest.approx(0.6 * c.inner_volume_m3, rel=1e-9)
    assert z == pytest.approx(FLOOR_M + 0.6 * (HEIGHT_M - FLOOR_M), abs=1.5e-3)


def test_a_mug_mesh_is_centred_on_its_opening_not_its_bounds(tmp_path):
    """The handle widens the bounding box to -x; the origin stays under the opening."""
    mug = load_container("mug", "target")
    mug.mesh.export(tmp_path / "jug.stl")
    jug = load_container(tmp_path / "jug.stl", "target")
    assert np.allclose(jug.mesh.bounds, mug.mesh.bounds, atol=jug.cavity.pitch_m / 2)
    assert jug.inner_volume_m3 == pytest.approx(mug.inner_volume_m3, rel=0.03)


def test_a_sealed_hollow_is_not_cavity_but_the_open_one_beside_it_is(tmp_path):
    """A double-walled beaker: the gap closed inside its wall holds nothing poured."""
    r, h, w, b = RADIUS_M, HEIGHT_M, WALL_M, FLOOR_M
    outer = revolved(beaker_profile())
    gap = revolved([(0.0, 0.004), (r - 0.003, 0.004), (r - 0.003, h - 0.004), (r - w + 0.003, h - 0.004),
                    (r - w + 0.003, b - 0.003), (0.0, b - 0.003)])
    gap.invert()  # a void inside the solid: faces pointing in
    path = tmp_path / "thermos.ply"
    trimesh.util.concatenate([outer, gap]).export(path)
    c = load_container(path, "pourer")
    assert c.inner_volume_m3 == pytest.approx(INNER_M3, rel=0.03)
    assert c.cavity.sealed_m3 == pytest.approx(-gap.volume, rel=0.15)


def test_the_plan_names_records_after_the_mesh_and_pours_once(beaker):
    config = DatasetConfig(variants=("cup-bowl-f60-slow", "bottle-bowl-f60-slow", "mug-bowl-f60-slow"),
                           sim=SimConfig(pourer_mesh=str(beaker)))
    simulations = [j for j in plan_jobs(config) if j.kind == "simulate"]
    assert [j.record for j in simulations] == ["sims/beaker-bowl-f60-slow"]  # cup, bottle, mug: one pour
    renders = [j for j in plan_jobs(config) if j.kind == "render"]
    assert {j.params["sim_dir"] for j in renders} == {"sims/beaker-bowl-f60-slow"}
    (variant,) = select_variants(["bottle-fruit-bowl-f30-fast"])
    assert pour_id(variant, "x/My Jug.glb", "dish.stl") == "My_Jug-dish-f30-fast"
    assert pour_id(variant) == variant.id


def test_mesh_paths_are_taken_from_the_config_file(beaker, tmp_path):
    path = tmp_path / "ds.toml"
    path.write_text('[sim]\npourer_mesh = "meshes/beaker.obj"\npourer_mesh_scale = 0.5\n')
    config = load_config(DatasetConfig, path)
    assert config.sim.pourer_mesh == str(beaker) and config.sim.pourer_mesh_scale == 0.5
    with pytest.raises(UserError, match=r"sim.target_mesh = '.+': expected a mesh file \(.obj") as refused:
        load_config(DatasetConfig, path, ["sim.target_mesh=bowl.fbx"])
    assert repr(str(Path.cwd() / "bowl.fbx")) in str(refused.value)  # --set: from the current folder
    with pytest.raises(UserError, match="sim.pourer_mesh makes new pours: it does not go with sim.from"):
        load_config(DatasetConfig, path, ["sim.from=other_dataset"])


def test_a_cavity_the_grid_cannot_fill_and_a_scene_past_the_grid_are_refused(tmp_path):
    """Both only show at the preset's grid, when the pour starts (nothing is written)."""
    from pourgen.sim.pour import PRESETS, Preset, simulate_variant

    thimble = tmp_path / "thimble.obj"  # 2.4 cm across, a cavity 1.6 cm wide: under a 12.8 mm cell
    revolved([(0.0, 0.0), (0.012, 0.0), (0.012, 0.024), (0.008, 0.024), (0.008, 0.004), (0.0, 0.004)]).export(thimble)
    coarse = Preset("coarse", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1, wall_margin_cells=0.4)
    with pytest.raises(UserError, match=r"thimble filled to 30% holds no whole cell of 12.8 mm at preset 'coarse'"):
        simulate_variant("cup-bowl-f30-fast", tmp_path / "a", SimConfig(arch="cpu", pourer_mesh=str(thimble)),
                         preset=coarse, progress=False)
    vat = tmp_path / "vat.stl"  # 0.58 m across, 0.72 m tall: fits alone, not poured from over another
    revolved(beaker_profile(), scale=8.0).export(vat)
    config = SimConfig(arch="cpu", pourer_mesh=str(vat), pourer_mesh_scale=0.8, target_mesh=str(vat),
                       target_mesh_scale=0.8)
    with pytest.raises(UserError, match=r"vat over vat at preset 'paper' needs a grid of \d+x\d+x\d+ cells, "
                                        r"over the 67 M a pour may have: the meshes are too big for the domain"):
        simulate_variant("cup-bowl-f30-fast", tmp_path / "b", config, preset=PRESETS["paper"], progress=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


DATASET = """
name = "own-meshes"
seed = 3
variants = ["cup-bowl-f60-slow"]
[sim]
preset = "test"
duration_s = 0.2
fps = 10
checkpoint_every = 0
pourer_mesh = "meshes/beaker.obj"
[render]
width = 96
height = 72
renders_per_sim = 1
negative_share = 0.0
viewpoints = "high"
frame_stride = 1
"""


def _frames(record: RenderRecord, kind: str) -> list[np.ndarray]:
    return [cv2.imread(str(record.frame_path(kind, k)), cv2.IMREAD_UNCHANGED) for k in range(record.frames)]


@pytest.mark.slow
def test_a_dataset_pours_from_the_obj_beaker_and_renders_it(beaker, tmp_path, run_cli):
    """A real pour (test preset, 0.2 s) from the OBJ beaker into the built-in bowl, made by
    `pourgen generate` from a dataset config, and its frames rendered; the OBJ changed in
    place is not the pour recorded; re-rendered with the OBJ gone, from the record alone,
    the frames come out the same."""
    config = tmp_path / "own.toml"
    config.write_text(DATASET)
    out = tmp_path / "ds"
    result = run_cli("generate", config, "-o", out, "--executor", "inline")
    assert result.returncode == 0, result.stdout + result.stderr

    rec = SimulationRecord.open(out / "sims" / "beaker-bowl-f60-slow")
    meta = rec.meta
    variant = meta["variant"]
    assert (variant["pourer"], variant["target"]) == ("beaker", "bowl")
    assert variant["pourer_source"] == str(beaker) and variant["pourer_scale"] == 1.0
    assert variant["pourer_sha256"] == hashlib.sha256(beaker.read_bytes()).hexdigest()
    assert meta["config"]["pourer_mesh"] == str(beaker)
    assert meta["pourer_inner_volume_m3"] == pytest.approx(INNER_M3, rel=0.02)
    assert meta["nominal_fill_volume_m3"] == pytest.approx(0.6 * meta["pourer_inner_volume_m3"])
    # the liquid is whole cells of 6.4 mm: 60 % of the cavity the grid resolves
    assert meta["initial_volume_m3"] == pytest.approx(meta["nominal_fill_volume_m3"], rel=0.35)
    written = trimesh.load(rec.container_path("pourer"))
    assert written.is_watertight and written.volume == pytest.approx(revolved(beaker_profile()).volume, rel=1e-6)
    for row in rec.volumes():
        total = row["pourer_m3"] + row["target_m3"] + row["flight_m3"] + row["spilled_m3"]
        assert total == pytest.approx(meta["initial_volume_m3"], rel=1e-3)
    assert rec.volumes()[-1]["pourer_m3"] > 0.9 * meta["initial_volume_m3"]  # 0.2 s: barely tilted

    (entry,) = DatasetIndex(out).entries()
    record = RenderRecord.open(out / entry["path"])
    assert record.frames == 2
    labels = _frames(record, "labels")
    assert all((f[..., 3] == VISIBLE_POURER).sum() > 50 for f in labels)  # the beaker, drawn
    assert all((f[..., 3] == VISIBLE_TARGET).sum() > 50 for f in labels)

    with open(beaker, "a") as f:  # the same path, other bytes: not the pour recorded
        f.write("# edited\n")
    result = run_cli("simulate", "cup-bowl-f60-slow", "-o", out / "sims", "--preset", "test", "--duration", "0.2",
                     "--set", "sim.fps=10", "--set", f"sim.pourer_mesh={beaker}")
    assert result.returncode == 2 and "holds a simulation with variant.pourer_sha256" in result.stderr, result.stderr

    shutil.move(beaker, tmp_path / "elsewhere.obj")
    again = tmp_path / "again"
    result = run_cli("render", rec.path, "-o", again, "-n", "1", "--seed", "3", "--width", "96", "--height", "72",
                     "--negative-share", "0", "--viewpoints", "high", "--executor", "inline")
    assert result.returncode == 0, result.stdout + result.stderr
    (entry_again,) = DatasetIndex(again).entries()
    redrawn = RenderRecord.open(again / entry_again["path"])
    for a, b in zip(_frames(record, "rgb"), _frames(redrawn, "rgb")):
        assert np.array_equal(a, b)


def _refusal_meshes(folder):
    """name -> (a mesh file that cannot be a container, the reason its refusal gives)."""
    folder.mkdir()
    r, h, w = RADIUS_M, HEIGHT_M, WALL_M
    sheet = revolved([(0.0, 0.0), (r, 0.0), (r, h)])  # a cup of one sheet of faces: open, no volume
    pipe = revolved([(r - w, 0.0), (r, 0.0), (r, h), (r - w, h), (r - w, 0.0)])  # open at both ends
    box, void = trimesh.creation.box(extents=(0.08,) * 3), trimesh.creation.box(extents=(0.06,) * 3)
    void.invert()
    meshes = {
        "sheet.obj": (sheet, "is not watertight: a container is a closed solid whose walls have a thickness"),
        "pipe.stl": (pipe, "holds no liquid standing upright: no opening at its top leads into a hollow"),
        "closed.ply": (trimesh.util.concatenate([box, void]),
                       "is a closed body: its hollow (216 mL) has no opening at the top"),
        "vat.obj": (revolved(beaker_profile(), scale=8.0), "is 0.72 m across at scale 1: too big for the pour's "
                    "domain (containers are at most 0.6 m"),
    }
    for name, (mesh, _) in meshes.items():
        mesh.export(folder / name)
    (folder / "garbled.stl").write_bytes(b"solid x\nfacet nonsense\n" * 4)
    return {**{name: reason for name, (_, reason) in meshes.items()},
            "garbled.stl": "cannot read mesh", "missing.obj": "does not exist"}


REFUSED = ("sheet.obj", "pipe.stl", "closed.ply", "vat.obj", "garbled.stl", "missing.obj")


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    folder = tmp_path_factory.mktemp("refused") / "meshes"
    return folder, _refusal_meshes(folder)


@pytest.mark.parametrize("name", REFUSED)
def test_a_mesh_that_cannot_be_a_container_is_refused_in_one_line(name, refusals, tmp_path, run_cli):
    folder, reasons = refusals
    role = "target" if name == "pipe.stl" else "pourer"
    config = tmp_path / "bad.toml"
    config.write_text(f'variants = ["cup-bowl-f30-fast"]\n[sim]\npreset = "test"\n{role}_mesh = "{folder / name}"\n')
    out = tmp_path / "ds"
    result = run_cli("generate", config, "-o", out, "--executor", "inline")
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"pourgen: error: sim.{role}_mesh: ")
    assert str(folder / name) in lines[0] and reasons[name] in lines[0], lines[0]
    assert not out.exists()  # refused before anything is written


def test_pourgen_simulate_takes_the_mesh_by_set_and_refuses_it_alike(refusals, tmp_path, run_cli):
    folder, reasons = refusals
    result = run_cli("simulate", "cup-bowl-f30-fast", "-o", tmp_path / "sims", "--preset", "test",
                     "--set", f"sim.pourer_mesh={folder / 'closed.ply'}")
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.strip().splitlines() == [f"pourgen: error: mesh {folder / 'closed.ply'} "
                                                  f"{reasons['closed.ply']}, so it cannot be filled or poured from"]
    assert not (tmp_path / "sims").exists()
