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


def test_under_a_level_liquid_an_open_floor_keeps_the_fresnel_transmission_of_a_uniform_sky(renderer):
    # A square facing up, nothing in its way: under a uniform sky a level surface under
    # water keeps the sky's Fresnel transmission, cosine-weighted (lighting.submerged_share),
    # up to the 128 directions' grain; a square facing down keeps what comes from below.
    from pourgen.render import lighting

    dirs = occlusion.sphere_directions()
    up = dirs[:, 2] > 0
    uniform = np.full((64, 128, 3), 1.0)
    expected = float(lighting.submerged_share(environments.environment_from_radiance("sky", uniform), 1.33)[0])
    for z in (1.0, -1.0):
        v = np.array([[-0.01, -0.01, 0.0], [0.01, -0.01, 0.0], [0.01, 0.01, 0.0], [-0.01, 0.01, 0.0]])
        faces = np.array([[0, 1, 2], [0, 2, 3]]) if z > 0 else np.array([[0, 2, 1], [0, 3, 2]])
        square = mesh_from_arrays(v.astype(np.float32), faces.astype(np.uint32), closed=False)
        occ = occlusion.bake(renderer.ctx, renderer.progs["shadow"], square)
        assert np.allclose(occ.normals[:, 2], z, atol=1e-5) and float(occ.open.min()) > 0.95
        weights, walls, _ = occlusion.submerged_weights(occ, dirs, np.eye(3), 1.33)
        if z > 0:
            share = weights[:, up].sum(axis=1) / occ.weights[:, up].sum(axis=1)
            assert np.all(np.abs(share - expected) < 0.04), (share, expected)
            assert float(walls.max()) < 0.05
        else:
            np.testing.assert_allclose(weights, occ.weights)


def test_a_wall_facing_a_horizon_light_gets_none_of_it_under_the_liquid(renderer):
    # The outer wall of the cup, facing sideways, lit by a band of sky just above the
    # horizon: in air it gets a good part of it, under a level liquid surface next to
    # nothing (the light meets the surface grazing and is reflected).
    mesh = open_cylinder()
    occ = occlusion.bake(renderer.ctx, renderer.progs["shadow"], mesh)
    dirs = occlusion.sphere_directions()
    weights, _, _ = occlusion.submerged_weights(occ, dirs, np.eye(3), 1.33)
    low = (dirs[:, 2] > 0.0) & (dirs[:, 2] < 0.15)
    outer = np.flatnonzero((np.hypot(occ.normals[:, 0], occ.normals[:, 1]) > 0.99)
                           & (np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]) > R_M + WALL_M / 2))
    dry = occ.weights[outer][:, low].sum(axis=1)
    wet = weights[outer][:, low].sum(axis=1)
    assert float(dry.min()) > 0.1
    assert float((wet / dry).max()) < 0.2
    # Light from high up loses little: a floor under a shallow pool is lit nearly as in air.
    high = dirs[:, 2] > 0.8
    floor = np.flatnonzero((np.abs(mesh.vertices[:, 2] - WALL_M) < 1e-6) & (occ.normals[:, 2] > 0.99))
    keep = weights[floor][:, high].sum(axis=1) / np.maximum(occ.weights[floor][:, high].sum(axis=1), 1e-9)
    assert float(np.median(keep)) > 0.9


def test_a_level_water_surface_returns_about_half_the_diffuse_light_from_below():
    # 1 - (1 - r_e) / n^2 with r_e the diffuse reflectance from the air (about 0.066 for
    # water): 0.47; a denser liquid returns more (its critical angle is smaller), none at n = 1.
    water = occlusion.internal_reflectance(1.33)
    assert 0.44 < water < 0.50
    assert occlusion.internal_reflectance(1.5) > water > occlusion.internal_reflectance(1.1)
    assert abs(occlusion.internal_reflectance(1.0)) < 1e-9
