"""The containers' walls hold water on the coarsest preset's grid, tilted as in a pour."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.sim.pour import PRESETS, collision_mesh
from pourgen.sim.scene import build_scene
from pourgen.sim.trajectories import tilt_pose
from pourgen.units import Units
from pourgen.variants import get_variant


def _tilted(pourer: str, dx: float):
    """The scene, the pourer's pose at 40 degrees, and the grid cell range around it."""
    scene = build_scene(get_variant(f"{pourer}-bowl-f60-slow"), dx)
    pose = tilt_pose(40.0, scene.pourer.lip_m, np.array(scene.motion.pivot_m))
    world = scene.pourer.mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    lo_cell = np.floor((world.min(0) - scene.domain_lo_m) / dx) - 2
    hi_cell = np.ceil((world.max(0) - scene.domain_lo_m) / dx) + 2
    return scene, pose, lo_cell, hi_cell


@pytest.mark.slow
def test_tilted_pourers_keep_their_liquid_on_the_test_grid():
    """Each pourer held at 40 degrees (below its spill tilt), 60 % full, for 0.5 s: no leak.

    The solver sees each pourer as a pour gives it (grown by the preset's wall margin);
    bare, the 7-8 mm walls lose up to 43 % in 1 s through diagonal links on these 6.4 mm
    cells. The grid is a box around the tilted pourer (one shape for all three, so the
    kernels compile once), its cells placed as in the pour's domain.
    """
    from pourgen.sim.solver import FreeSurfaceLBM

    preset = PRESETS["test"]
    dx = preset.dx_m
    setups = {p: _tilted(p, dx) for p in ("cup", "bottle", "mug")}
    shape = np.max([hi - lo for _, _, lo, hi in setups.values()], axis=0).astype(int)
    units = Units.from_resolution(domain_m=tuple(shape * dx), cells_longest=int(shape.max()),
                                  max_speed_m_s=1.0, free_fall_height_m=0.2)
    assert units.shape == tuple(shape)
    for pourer, (scene, pose, lo_cell, _) in setups.items():
        origin = scene.domain_lo_m + lo_cell * dx
        solver = FreeSurfaceLBM(units=units, origin_m=origin, arch="cpu")
        solver.add_static_obstacle(collision_mesh(scene.pourer, preset), pose)
        axes = [origin[a] + (np.arange(n) + 0.5) * dx for a, n in enumerate(shape)]
        centres = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
        body = (centres - pose[:3, 3]) @ pose[:3, :3]
        cavity = scene.pourer.cavity.contains(body).reshape(units.shape)
        z = centres[:, 2].reshape(units.shape)
        level = np.sort(z[cavity])[int(0.6 * cavity.sum())]  # a level surface, 60 % of the cells
        solver.add_liquid_mask(cavity & (z < level))
        v0 = solver.liquid_volume_m3()
        solver.step(units.steps_for(0.5))
        outside = solver.liquid_volume_m3() - solver.liquid_volume_in_mask(cavity)
        assert outside < 1e-3 * v0, (pourer, outside / v0)
