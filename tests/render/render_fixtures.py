"""Helpers of the render tests: synthetic meshes, textures and poses."""

from __future__ import annotations

import numpy as np
import trimesh

from pourgen.render.meshes import MeshData, mesh_from_arrays


def sphere(radius_m: float, centre, subdivisions: int = 4) -> MeshData:
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius_m)
    return mesh_from_arrays(m.vertices + np.asarray(centre, float), m.faces, closed=True)


def cup(inner_radius_m: float = 0.035, wall_m: float = 0.004, height_m: float = 0.1) -> MeshData:
    """An open cup in its body frame: a wall (annulus) on a bottom disc, base at z = 0."""
    wall = trimesh.creation.annulus(inner_radius_m, inner_radius_m + wall_m, height_m, sections=48)
    wall.apply_translation([0, 0, height_m / 2])
    bottom = trimesh.creation.cylinder(inner_radius_m + wall_m, wall_m, sections=48)
    bottom.apply_translation([0, 0, wall_m / 2])
    both = trimesh.util.concatenate([wall, bottom])
    return mesh_from_arrays(both.vertices, both.faces, closed=False)


def checker(n: int = 64, seed: int = 0) -> np.ndarray:
    """A colourful (n, n, 3) uint8 test texture."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n]
    a, b = rng.integers(0, 256, (2, 3))
    mask = ((xx // 8 + yy // 8) % 2)[..., None]
    return np.where(mask, a, b).astype(np.uint8)


def translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def two_cups_on_a_table(renderer) -> None:
    """Textured pourer and target cups and table, lit by a checker environment."""
    from pourgen.records import VISIBLE_POURER, VISIBLE_TARGET
    from pourgen.render.assets import srgb_to_linear
    from pourgen.render.gpu import Texture

    renderer.set_container("pourer", cup(), checker(seed=1), VISIBLE_POURER)
    renderer.set_container("target", cup(0.06, 0.004, 0.06), checker(seed=2), VISIBLE_TARGET)
    renderer.set_texture(Texture.TABLE, checker(seed=3))
    renderer.set_environment_radiance("checker", srgb_to_linear(checker(32, seed=4)))


def uniform_sky_pool(renderer, depth_m: float):
    """The session renderer emptied and lit by a uniform sky of radiance 1 (no main light),
    over a grey table with nothing passing behind; returns a closed pool ``depth_m`` deep
    standing on the floor of :func:`cup` (inside its wall)."""
    from pourgen.render.gpu import Texture

    renderer.clear_containers()
    renderer.set_environment_radiance("uniform-sky", np.full((16, 32, 3), 1.0, np.float32))
    renderer.set_texture(Texture.TABLE, np.full((4, 4, 3), 128, np.uint8))
    renderer.set_backdrop_overlay(np.zeros((4, 4, 4), np.uint8))
    renderer.set_light()
    pool = trimesh.creation.cylinder(0.034, depth_m, sections=48)
    pool.apply_translation([0.0, 0.0, 0.004 + depth_m / 2])  # on the cup's bottom (4 mm thick)
    return mesh_from_arrays(pool.vertices, pool.faces, closed=True)
