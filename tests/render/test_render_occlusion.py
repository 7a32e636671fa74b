"""A container's own walls in the way of its sky light: the baked visibility against the
view factors of an open cylinder, and the light it gives under a uniform sky."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pourgen.geometry.revolve import revolve
from pourgen.render import environments, occlusion
from pourgen.render.meshes import mesh_from_arrays

R_M, DEPTH_M, WALL_M = 0.04, 0.06, 0.004  # inner radius, depth of the cavity, wall and floor thickness


def open_cylinder():
    """A watertight cup: flat floor WALL_M thick, straight walls, a cavity R_M wide and DEPTH_M deep."""
    outer, top = R_M + WALL_M, WALL_M + DEPTH_M
    profile = np.array([[0.0, 0.0], [outer, 0.0], [outer, top], [R_M, top], [R_M, WALL_M], [0.0, WALL_M]])
    mesh = revolve(profile, segments=48)
    return mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces), closed=True)


def test_visibility_matches_the_view_factors_of_an_open_cylinder(renderer):
    mesh = open_cylinder()
    occ = occlusion.bake(renderer.ctx, renderer.progs["shadow"], mesh)
    v, n = mesh.vertices.astype(float), mesh.normals.astype(float)
    r = np.hypot(v[:, 0], v[:, 1])
    floor_centre = np.flatnonzero((r < 1e-6) & (np.abs(v[:, 2] - WALL_M) < 1e-6))
    base_centre = np.flatnonzero((r < 1e-6) & (v[:, 2] < 1e-6))
    assert len(floor_centre) == 1 and len(base_centre) == 1
    # The floor's centre sees the sky through the opening, a cone of half-angle a about its
    # normal: a cosine-weighted share of sin^2 a.
    share = R_M**2 / (R_M**2 + DEPTH_M**2)
    assert abs(float(occ.open[floor_centre[0]]) - share) < 0.05
    # Nothing of the cup lies in front of its base or its outer wall.
    assert float(occ.open[base_centre[0]]) > 0.97
    outer_wall = (r > R_M + WALL_M / 2) & (np.abs(n[:, 2]) < 0.8)
    assert outer_wall.any() and float(occ.open[outer_wall].min()) > 0.9
    # Weights: visibility times cosine, in steradians, summing to pi where nothing is in the way.
    assert occ.weights.shape == (len(v), occlusion.DIRECTIONS) and float(occ.weights.min()) >= 0.0
    np.testing.assert_allclose(occ.weights.sum(axis=1), math.pi * occ.open, rtol=1e-5)
    # The same mesh bakes to the same numbers (renders stay byte-identical).
    again = occlusion.bake(renderer.ctx, renderer.progs["shadow"], mesh)
    assert np.array_equal(occ.weights, again.weights)


def test_uniform_sky_lights_the_inside_by_its_open_share_and_one_bounce(renderer):
    mesh = open_cylinder()
    occ = occlusion.bake(renderer.ctx, renderer.progs["shadow"], mesh)
    radiance, albedo = 0.7, 0.5
    env = environments.environment_from_radiance("grey", np.full((32, 64, 3), radiance, np.float32))
    env = dataclasses.replace(env, sky_cells=np.full_like(env.sky_cells, radiance))  # the rest alone, uniform
    dirs = occlusion.sphere_directions()
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # lying on its side: no matter
    for rotation in (np.eye(3), tilt):
        e = occlusion.sky_irradiance(occ, dirs, rotation, env, np.eye(3), np.full(3, radiance), albedo)
        expected = math.pi * radiance * occ.open / (1.0 - albedo * (1.0 - occ.open))
        np.testing.assert_allclose(e, np.repeat(expected[:, None], 3, axis=1), rtol=1e-3)
    inside = occ.open < 0.5
    assert inside.any() and float(e[inside].max()) < 0.75 * math.pi * radiance  # darker than the open sky
