"""What a liquid's refraction reads: the opaque surfaces with those nearer than the
liquid's back surface peeled away, so a shallow pool seen over its container's near rim
shows the floor it lies on (the refracted rays bend down to it, behind the rim)."""

from __future__ import annotations

import numpy as np
from render_fixtures import cup, uniform_sky_pool

from pourgen.records import VISIBLE_LIQUID, VISIBLE_POURER
from pourgen.render import lighting
from pourgen.render.camera import Camera, look_at
from pourgen.render.renderer import LiquidShading

W, H = 160, 120


def _read(texture, components, dtype):
    return np.frombuffer(texture.read(), dtype).reshape(texture.size[1], texture.size[0], components)


def test_a_pool_behind_the_near_rim_is_read_from_the_floor_it_lies_on(renderer):
    """A pool 1 cm deep on the floor of a 4 cm cup, seen from 30 degrees above its rim:
    where the cup's near wall hides the pool, the layer refraction reads lies at the
    pool's back surface (the floor), where the opaque pass has the wall; where there is
    no liquid it is the opaque pass itself. It is drawn only in a box around the liquid."""
    pool = uniform_sky_pool(renderer, 0.01)
    renderer.set_container("pourer", cup(height_m=0.04), np.full((4, 4, 3), 128, np.uint8), VISIBLE_POURER)
    camera = Camera(W, H, 30.0, look_at(np.array([0.0, -0.3, 0.04 + 0.26 * np.tan(np.radians(30))]),
                                        np.array([0.0, 0.0, 0.015])))
    try:
        frame = renderer.render(camera, {"pourer": np.eye(4)}, pool, LiquidShading(1.33, 0.02, False), 2.0)
    finally:
        renderer.clear_containers()  # the session's renderer, as the other tests expect it
    opaque = _read(renderer.opaque_distance, 1, "f4")[..., 0]
    beneath = _read(renderer.beneath_distance, 1, "f4")[..., 0]
    back = _read(renderer.back, 4, "f4")[..., 3]
    assert (frame.labels[..., 3] == VISIBLE_LIQUID).sum() > 100  # the pool is seen over the rim
    x0, y0, x1, y1 = renderer.beneath_box
    assert np.all(beneath[y0:y1, x0:x1] >= opaque[y0:y1, x0:x1] - 1e-4)  # peeling shows what lies farther
    hidden = (back > 0.0) & (opaque < back - 0.02)  # the wall stands well in front of the pool
    assert hidden.sum() > 200
    assert np.abs(beneath[hidden] - back[hidden]).max() < 0.01  # the floor under the pool
    # drawn in a box around the liquid (texture rows are window rows, as the box is)
    x0, y0, x1, y1 = renderer.beneath_box
    inside = np.zeros_like(hidden)
    inside[y0:y1, x0:x1] = True
    assert inside[back > 0.0].all() and inside.mean() < 0.5
    assert np.array_equal(beneath[inside & (back <= 0.0)], opaque[inside & (back <= 0.0)])  # nothing peeled


def test_submerged_share_is_the_fresnel_transmission_of_the_sky_it_comes_from():
    """Light from straight above keeps 1 - F0; a uniform sky keeps the cosine-weighted
    mean of Schlick's transmission; light from the horizon is nearly all reflected."""
    class Env:
        def __init__(self, radiance):
            self.radiance = radiance

    rows = 256
    theta = (np.arange(rows) + 0.5) / rows * np.pi
    f0 = (0.33 / 2.33) ** 2
    zenith = np.zeros((rows, 8, 3))
    zenith[0] = 1.0
    cos_top = np.cos(theta[0])
    assert np.allclose(lighting.submerged_share(Env(zenith), 1.33), 1 - (f0 + (1 - f0) * (1 - cos_top) ** 5))
    uniform = np.ones((rows, 8, 3))
    up = theta < np.pi / 2
    w = np.cos(theta[up]) * np.sin(theta[up])
    expected = (w * (1 - (f0 + (1 - f0) * (1 - np.cos(theta[up])) ** 5))).sum() / w.sum()
    assert np.allclose(lighting.submerged_share(Env(uniform), 1.33), expected)
    assert 0.85 < expected < 0.95
    horizon = np.zeros((rows, 8, 3))
    horizon[rows // 2 - 1] = 1.0  # the last row above the horizon
    assert lighting.submerged_share(Env(horizon), 1.33).max() < 0.03


def _radiance(display: np.ndarray, exposure: float) -> np.ndarray:
    """The radiance a display value (0-255) stands for (lighting.tone_map inverted)."""
    grid = np.geomspace(1e-4, 50.0, 20000)
    shown = lighting.tone_map(grid[:, None], exposure)[:, 0] * 255.0
    return np.interp(np.asarray(display, float), shown, grid)


def test_a_pool_floor_seen_from_above_is_lit_through_the_surface_and_seen_at_one_over_n_squared(renderer):
    """A 1 cm pool on a cup's grey floor under a uniform sky (no main light), seen from
    straight above: the floor under it shows its light under the water's surface
    (occlusion.submerged_irradiance at the floor's centre, the surface's internal
    reflection included) over n^2 (radiance over n^2 is what a ray keeps across the
    surface), through the surface's Fresnel transmission, plus the sky it reflects;
    without liquid the same floor shows its light in air."""
    from pourgen.render import occlusion
    from pourgen.render.renderer import MATT

    grey = np.full((4, 4, 3), 128, np.uint8)
    pool = uniform_sky_pool(renderer, 0.01)
    ior, f0 = 1.33, 0.02
    try:
        renderer.set_container("pourer", cup(height_m=0.04), grey, VISIBLE_POURER, material=MATT)
        camera = Camera(W, H, 30.0, look_at(np.array([0.0, -0.001, 0.35]), np.array([0.0, 0.0, 0.0])))
        wet = renderer.render(camera, {"pourer": np.eye(4)}, pool, LiquidShading(ior, f0, False), 2.0)
        dry = renderer.render(camera, {"pourer": np.eye(4)}, None, LiquidShading(ior, f0, False), 2.0)
        c = renderer.containers["pourer"]
        exposure = float(renderer.env.exposure * renderer.exposure_gain)
        dirs, below = renderer.sky_directions, lighting.table_radiance(renderer.env, renderer.table_albedo)
        args = (dirs, np.eye(3), renderer.env, renderer.env_rotation.T, below, c.albedo)
        e_dry = occlusion.sky_irradiance(c.occlusion, *args)
        wet_weights = occlusion.submerged_weights(c.occlusion, dirs, np.eye(3), ior)
        e_wet = occlusion.submerged_irradiance(c.occlusion, wet_weights, e_dry, *args)
        v = c.occlusion.normals
    finally:
        renderer.clear_containers()
    mesh = cup(height_m=0.04)
    centre = int(np.flatnonzero((np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]) < 1e-6)
                                & (np.abs(mesh.vertices[:, 2] - 0.004) < 1e-6) & (v[:, 2] > 0.99))[0])
    albedo = float(c.albedo[0])
    # the floor's centre is the image's centre (the camera looks straight down at it)
    y, x = H // 2, W // 2
    assert wet.labels[y, x, 3] == VISIBLE_LIQUID and dry.labels[y, x, 3] == VISIBLE_POURER
    seen_dry = _radiance(dry.rgb[y - 1:y + 2, x - 1:x + 2].reshape(-1, 3).mean(axis=0), exposure)
    seen_wet = _radiance(wet.rgb[y - 1:y + 2, x - 1:x + 2].reshape(-1, 3).mean(axis=0), exposure)
    np.testing.assert_allclose(seen_dry, albedo / np.pi * e_dry[centre], rtol=0.05)
    expected = (1.0 - f0) * albedo / np.pi * e_wet[centre] / ior**2 + f0 * 1.0
    np.testing.assert_allclose(seen_wet, expected, rtol=0.06)
    # under the water the floor reads three quarters of its dry light: it gains by the
    # surface's internal reflection and loses the surface's Fresnel share and 1 / n^2
    # (without that, 1.3x its dry light)
    assert 0.6 < float((seen_wet / seen_dry).max()) < 0.9
