"""Coloured and turbid liquids: the medium's numpy model, each liquid rendered with labels
byte-identical to water's, milk white and opaque, coffee dark but translucent where thin,
juice tinted."""

from __future__ import annotations

import numpy as np
import pytest
from render_fixtures import sphere, translation, two_cups_on_a_table

from pourgen.liquids import LIQUIDS
from pourgen.render import medium
from pourgen.render.camera import Camera, look_at
from pourgen.render.renderer import LiquidShading

W, H = 160, 120


def test_medium_limits():
    clear = medium.shade(np.full(3, 0.3), np.full(3, 2.0), 0.05, (0, 0, 0), (0, 0, 0), 1.33)
    assert np.allclose(clear, 0.3)  # no absorption or scattering: what is behind, unchanged
    milk, coffee = LIQUIDS["milk"], LIQUIDS["coffee"]
    r_milk = medium.diffuse_reflectance(milk.absorption_per_m, milk.scattering_per_m, milk.ior)
    assert (r_milk > 0.7).all() and r_milk[0] > r_milk[2]  # white, slightly warm (blue absorbed most)
    r_coffee = medium.diffuse_reflectance(coffee.absorption_per_m, coffee.scattering_per_m, coffee.ior)
    assert (r_coffee < 0.03).all()
    # a purely scattering deep medium reflects nearly all (minus internal reflection losses)
    assert medium.diffuse_reflectance((0, 0, 0), (1e4,) * 3, 1.0)[0] == pytest.approx(1.0)
    t = medium.transmittance(coffee.absorption_per_m, coffee.scattering_per_m, np.array([0.001, 0.05]))
    assert (t[0] > 0.2).all() and (t[1] < 1e-10).all()  # 1 mm: translucent; 5 cm: opaque
    juice = LIQUIDS["apple_juice"]
    t = medium.transmittance(juice.absorption_per_m, juice.scattering_per_m, 0.05)
    assert t[0] > t[1] > t[2] and t[2] > 0.05  # tinted glass: blue the darkest, still seen through


@pytest.fixture
def scene(renderer):
    """A sphere of liquid (8 cm across) inside the view of two cups on a textured table."""
    two_cups_on_a_table(renderer)
    renderer.set_backdrop_image(np.full((8, 8, 3), 90, np.uint8))
    camera = Camera(W, H, 50.0, look_at(np.array([0.0, -0.5, 0.2]), np.array([0.0, 0.0, 0.06])))
    poses = {"pourer": translation(-0.09, 0.05, 0.0), "target": translation(0.1, 0.05, 0.0)}
    return renderer, camera, poses, sphere(0.04, (0.0, -0.05, 0.07), 5)


def _shading(name):
    liquid = LIQUIDS[name]
    return LiquidShading(liquid.ior, 0.02, False, liquid.absorption_per_m, liquid.scattering_per_m)


def test_every_liquid_keeps_waters_labels_and_depth(scene):
    renderer, camera, poses, drop = scene
    water = renderer.render(camera, poses, drop, _shading("water"), 2.0)
    assert (water.labels[..., 2] == 255).sum() > 500
    for name in LIQUIDS:
        out = renderer.render(camera, poses, drop, _shading(name), 2.0)
        assert np.array_equal(out.labels, water.labels), name
        assert np.array_equal(out.depth_mm, water.depth_mm), name


def test_milk_white_coffee_dark_and_thin_at_the_edge_juice_tinted(scene):
    renderer, camera, poses, drop = scene
    clear = renderer.render(camera, poses, drop, LiquidShading(LIQUIDS["water"].ior, 0.02, False), 2.0)
    liquid = clear.labels[..., 2] == 255
    ys, xs = np.nonzero(liquid)
    cy, cx = int(ys.mean()), int(xs.mean())
    centre = np.zeros_like(liquid)
    centre[cy - 3:cy + 4, cx - 3:cx + 4] = True
    # the rim: liquid pixels with a non-liquid pixel within 1 px (a path of a few mm)
    near_edge = liquid & ~np.pad(liquid, 1)[2:, 1:-1] | liquid & ~np.pad(liquid, 1)[:-2, 1:-1] \
        | liquid & ~np.pad(liquid, 1)[1:-1, 2:] | liquid & ~np.pad(liquid, 1)[1:-1, :-2]
    rgb = {name: renderer.render(camera, poses, drop, _shading(name), 2.0).rgb.astype(float) for name in LIQUIDS}
    milk, coffee, juice = rgb["milk"], rgb["coffee"], rgb["apple_juice"]
    # milk: bright and nearly uniform in its centre, the background behind it gone
    assert milk[centre].mean() > 150 and milk[centre].std(axis=0).max() < 12
    assert milk[centre].mean() > clear.rgb[centre].astype(float).mean()
    # coffee: dark in the middle, lighter where the path through it is short
    assert coffee[centre].mean() < 40
    assert coffee[near_edge].mean() > coffee[centre].mean() + 15
    # juice: the clear liquid's picture with blue taken out most
    ratio = juice[centre].mean(axis=0) / np.maximum(clear.rgb[centre].astype(float).mean(axis=0), 1.0)
    assert ratio[0] > ratio[2] + 0.2 and ratio[0] > 0.4  # 8 cm of juice at the centre


def test_milk_deep_in_a_cup_is_lit_as_the_cups_inside_not_as_the_open_sky(renderer):
    """The same pool of milk (2 cm deep) at the bottom of a 10 cm cup and on the open table:
    in the cup its walls hide most of the sky, so the light it scatters back is less."""
    from render_fixtures import cup, uniform_sky_pool

    from pourgen.records import VISIBLE_LIQUID, VISIBLE_POURER

    pool = uniform_sky_pool(renderer, 0.02)
    camera = Camera(W, H, 40.0, look_at(np.array([0.0, -0.12, 0.35]), np.array([0.0, 0.0, 0.01])))
    milk = _shading("milk")
    renderer.set_container("pourer", cup(), np.full((4, 4, 3), 128, np.uint8), VISIBLE_POURER)
    in_cup = renderer.render(camera, {"pourer": np.eye(4)}, pool, milk, 2.0)
    renderer.clear_containers()
    in_the_open = renderer.render(camera, {}, pool, milk, 2.0)
    seen = (in_cup.labels[..., 3] == VISIBLE_LIQUID) & (in_the_open.labels[..., 3] == VISIBLE_LIQUID)
    assert seen.sum() > 200
    cup_mean, open_mean = in_cup.rgb[seen].astype(float).mean(), in_the_open.rgb[seen].astype(float).mean()
    assert cup_mean < 0.8 * open_mean
