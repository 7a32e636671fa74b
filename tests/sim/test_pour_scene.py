"""The pour scene: the pourer above and beside the target, the domain around both, the fill."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.geometry import load_container
from pourgen.sim.pour import PRESETS, frame_units, pose_updates_per_frame
from pourgen.sim.scene import CLEARANCE_M, build_scene
from pourgen.sim.voxelize import body_grid, occupancy_at_pose
from pourgen.variants import VARIANTS, get_variant

DX = PRESETS["test"].dx_m


def _world_vertices(container, pose):
    return container.mesh.vertices @ pose[:3, :3].T + pose[:3, 3]


@pytest.mark.parametrize("vid", [v.id for v in VARIANTS if v.fill == 0.6])
def test_layout_pourer_above_and_beside_the_target(vid):
    scene = build_scene(get_variant(vid), DX)
    target_top = scene.target.mesh.bounds[1][2]
    up = _world_vertices(scene.pourer, scene.pourer_pose(0.0))
    assert up[:, 2].min() == pytest.approx(target_top + CLEARANCE_M)  # above, clear of it
    pivot = np.array(scene.motion.pivot_m)
    assert np.hypot(*pivot[:2]) < scene.target.inner_radius_m  # the lip is over the target's inside
    assert up[:, 0].mean() < 0 < scene.target.mesh.bounds[1][0]  # beside it, on the -x side
    lo, hi = scene.domain_lo_m, scene.domain_hi_m
    assert lo[2] == 0.0  # the domain's floor is the table
    cells = (hi - lo) / DX
    assert np.allclose(cells, np.rint(cells))  # whole cells
    traj = scene.motion.trajectory
    for t in np.linspace(0.0, 15.0, 61):  # the pourer stays inside the domain all along
        v = _world_vertices(scene.pourer, scene.pourer_pose(t))
        assert np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9), (vid, t, traj.name)
    assert np.all(hi - lo < 0.6)  # the bottle upside down reaches 0.57 m


def test_cup_turns_about_its_lip_toward_the_target():
    scene = build_scene(get_variant("cup-bowl-f60-fast"), DX)
    pivot = np.array(scene.motion.pivot_m)
    lip = scene.pourer.lip_m
    for t in (0.0, 2.5, 5.0, 10.0):
        pose = scene.pourer_pose(t)
        assert np.allclose(pose[:3, :3] @ lip + pose[:3, 3], pivot)
    side = scene.pourer_pose(5.0)  # 90 degrees: the opening faces the target (+x)
    assert np.allclose(side[:3, :3] @ [0, 0, 1], [1, 0, 0])


@pytest.mark.parametrize("fill", [0.3, 0.6, 0.9])
@pytest.mark.parametrize("pourer", ["cup", "bottle", "mug"])
def test_initial_liquid_is_the_fill_share_of_the_free_cavity(pourer, fill):
    scene = build_scene(get_variant(f"{pourer}-bowl-f{round(fill * 100)}-slow"), DX)
    pose = scene.pourer_pose(0.0)
    solid = occupancy_at_pose(body_grid(scene.pourer.mesh, DX / 3), pose, scene.shape, scene.domain_lo_m, DX)
    mask, level = scene.initial_liquid(solid)
    assert not (mask & solid).any()
    cavity = scene.cavity_mask(scene.pourer, pose, scene.cell_centres())
    assert mask[~cavity].sum() == 0  # all inside the cavity
    free = cavity & ~solid
    layer = free.sum(axis=(0, 1)).max()
    assert abs(mask.sum() - fill * free.sum()) <= 0.5 * layer  # the share, to half a layer of cells
    assert np.all(mask.any(axis=(0, 1)) <= (free.sum(axis=(0, 1)) > 0))
    z = scene.domain_lo_m[2] + (np.nonzero(mask.any(axis=(0, 1)))[0].max() + 1) * DX - pose[2, 3]
    assert level == pytest.approx(z)  # the level is the top of the liquid's cells
    floor, rim = scene.pourer.cavity.floor_z_m, scene.pourer.cavity.rim_z_m
    # the level stands near the share of the cavity's depth (a coarse grid: within 2 cells)
    geometric = scene.pourer.fill_level_z_m(fill)
    assert floor < level <= rim and abs(level - geometric) < 2 * DX


def test_step_divides_the_frame_and_speed_is_bounded():
    scene = build_scene(get_variant("bottle-fruit-bowl-f90-fast"), DX)
    units, per_frame = frame_units(scene, PRESETS["test"], fps=30)
    assert per_frame * units.dt_s == pytest.approx(1 / 30, rel=1e-12)
    fall = np.sqrt(2 * 9.81 * scene.free_fall_height_m)
    assert units.to_lattice_velocity(fall) <= PRESETS["test"].lattice_speed_limit + 1e-12
    assert units.dx_m == pytest.approx(DX) and units.shape == scene.shape
    # the fast pour (18 deg/s) moves the bottle's far end under a quarter cell per update
    n = pose_updates_per_frame(scene, DX, 30)
    reach = np.linalg.norm(scene.pourer.mesh.vertices - scene.pourer.lip_m, axis=1).max()
    assert np.radians(18) * reach / 30 / n <= 0.25 * DX


def test_user_mesh_scene(tmp_path):
    path = tmp_path / "beaker.stl"
    load_container("mug", "pourer").mesh.export(path)
    pourer = load_container(path, "pourer")
    scene = build_scene(get_variant("cup-dog-dish-f30-partial"), DX, pourer=pourer)
    assert scene.pourer.kind == "beaker"
    assert scene.fill_fraction == 0.3
