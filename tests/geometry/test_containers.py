"""The procedural containers: closed, real-sized meshes whose cavities are what they claim."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pourgen.errors import UserError
from pourgen.geometry import BUILDERS, load_container
from pourgen.geometry.cavity import VoxelCavity, solid_voxels

POURERS = ("cup", "bottle", "mug")
TARGETS = ("bowl", "dog-dish", "fruit-bowl")


@pytest.mark.parametrize("kind", list(BUILDERS))
def test_mesh_is_closed_real_sized_and_in_body_frame(kind):
    c = load_container(kind, "pourer" if kind in POURERS else "target")
    m = c.mesh
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    lo, hi = m.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-12)  # stands on its base
    assert np.allclose(c.cavity.floor_z_m > 0, True)
    assert 0.05 <= hi[2] <= 0.25 and 0.07 <= max(m.extents[:2]) <= 0.25  # metres, household sizes
    # the lip the pourer turns about is on the +x side at the top
    assert c.lip_m[0] > 0 and c.lip_m[1] == 0 and c.lip_m[2] > 0.9 * hi[2]


def test_cup_cavity_is_the_analytic_cylinder():
    c = load_container("cup", "pourer")
    r, floor, lip = 0.032, 0.010, c.cavity.lip_z_m
    assert c.inner_radius_m == pytest.approx(r)
    assert c.cavity.volume_below(lip) == pytest.approx(np.pi * r * r * (lip - floor), rel=1e-12)
    # 60 % full: the level is where the cylinder holds 0.6 of the whole cavity
    z = c.fill_level_z_m(0.6)
    assert np.pi * r * r * (z - floor) == pytest.approx(0.6 * c.inner_volume_m3, rel=1e-9)


def test_cavity_plus_solid_fills_the_convex_hull_of_the_cup():
    # The cup is convex: its hull is the solid plus the cavity up to the crest, minus the
    # faceting difference between the 96-gon mesh and the circular cavity (0.07 %).
    c = load_container("cup", "pourer")
    hull = c.mesh.convex_hull.volume
    assert hull - c.mesh.volume == pytest.approx(c.inner_volume_m3, rel=0.003)


@pytest.mark.parametrize("kind", list(BUILDERS))
def test_voxel_filled_cavity_matches_closed_form(kind):
    """Fill each mesh with voxel 'water' that cannot drain; compare with the closed form."""
    c = load_container(kind, "pourer" if kind in POURERS else "target")
    vox = VoxelCavity.from_mesh(c.mesh, cells_longest=96)
    lip = c.cavity.lip_z_m
    # below the lip's rounding the voxel count converges to the analytic volume (2 %)
    assert vox.volume_below(lip) == pytest.approx(c.cavity.volume_below(lip), rel=0.02)
    # the rounding itself is under a cell thick near the crest and may partly leak
    assert vox.volume_m3 == pytest.approx(c.inner_volume_m3, rel=0.05)
    # pointwise: random points agree except within a cell of the wall
    rng = np.random.default_rng(0)
    lo, hi = c.mesh.bounds
    pts = rng.uniform(lo, hi, size=(20000, 3))
    agree = vox.contains(pts) == c.cavity.contains(pts)
    assert agree.mean() > 0.97


def test_mug_handle_adds_solid_but_no_cavity():
    mug = load_container("mug", "pourer")
    bodies = mug.mesh.split(only_watertight=True)
    assert len(bodies) == 2  # body and handle: closed shells that touch without overlap
    assert sum(b.volume for b in bodies) == pytest.approx(mug.mesh.volume, rel=1e-9)
    vox = VoxelCavity.from_mesh(mug.mesh)
    assert vox.volume_m3 == pytest.approx(mug.inner_volume_m3, rel=0.03)  # the handle's gap drains
    assert mug.mesh.bounds[0][0] < -0.06  # the handle is on the -x side, away from the pour


def test_fill_levels_are_monotone_and_exact():
    for kind in POURERS:
        c = load_container(kind, "pourer")
        levels = [c.fill_level_z_m(f) for f in (0.3, 0.6, 0.9)]
        assert levels == sorted(levels)
        for f, z in zip((0.3, 0.6, 0.9), levels):
            assert c.cavity.volume_below(z) == pytest.approx(f * c.inner_volume_m3, rel=1e-9)


def test_solid_voxels_of_a_box_are_exact():
    box = trimesh.creation.box(extents=(0.04, 0.02, 0.03))
    pitch = 0.001
    origin = np.array([-0.03, -0.02, -0.025])
    solid = solid_voxels(box, origin, pitch, (60, 40, 50))
    assert solid.sum() == 40 * 20 * 30


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".glb"])
def test_user_mesh_files_load_for_either_role(tmp_path, suffix):
    cup = load_container("cup", "pourer")
    mesh = cup.mesh.copy()
    mesh.apply_translation([0.3, -0.2, 0.05])  # off-centre: the loader re-centres on the base
    if suffix == ".glb":  # glTF is y-up
        mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    path = tmp_path / f"tumbler{suffix}"
    mesh.export(path)
    for role in ("pourer", "target"):
        c = load_container(path, role)
        assert c.role == role and c.kind == "tumbler"
        assert c.mesh.is_watertight
        assert np.allclose(c.mesh.bounds, cup.mesh.bounds, atol=1e-6)
        assert c.inner_volume_m3 == pytest.approx(cup.inner_volume_m3, rel=0.05)
        assert c.lip_m == pytest.approx(cup.lip_m, abs=2e-3)
        z = c.fill_level_z_m(0.6)
        assert z == pytest.approx(cup.fill_level_z_m(0.6), abs=2e-3)


def test_user_mesh_in_millimetres_needs_a_scale(tmp_path):
    mesh = load_container("cup", "pourer").mesh.copy()
    mesh.apply_scale(1000.0)
    path = tmp_path / "cup_mm.stl"
    mesh.export(path)
    with pytest.raises(UserError, match="scale"):
        load_container(path, "pourer")
    assert load_container(path, "pourer", scale=0.001).inner_volume_m3 > 2.5e-4


def test_bad_containers_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="built-in"):
        load_container("teapot", "pourer")
    with pytest.raises(UserError, match="role"):
        load_container("cup", "lid")
    with pytest.raises(UserError, match="does not exist"):
        load_container(tmp_path / "missing.obj", "target")
    open_box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)  # drop one side's two faces
    path = tmp_path / "open.ply"
    open_box.export(path)
    with pytest.raises(UserError, match="watertight|no liquid"):
        load_container(path, "pourer")
    solid = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    solid.export(tmp_path / "brick.obj")
    with pytest.raises(UserError, match="no liquid"):
        load_container(tmp_path / "brick.obj", "pourer")
