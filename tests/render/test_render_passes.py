"""The render passes on synthetic meshes: labels against geometry, amodal vs visible,
the liquid seen only by refraction, reflection and separable highlights."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from render_fixtures import sphere, translation, two_cups_on_a_table

from pourgen.records import VISIBLE_LIQUID, VISIBLE_NONE, VISIBLE_POURER, VISIBLE_TARGET
from pourgen.render.camera import Camera, look_at
from pourgen.render.meshes import EMPTY_MESH, mesh_from_arrays
from pourgen.render.renderer import LiquidShading

W, H = 160, 120
HFOV = 50.0


@pytest.fixture
def scene(renderer):
    """Pourer and target cups beside each other, a camera 0.6 m away, a striped backdrop."""
    two_cups_on_a_table(renderer)
    yy, xx = np.mgrid[0:96, 0:128]
    renderer.set_backdrop_image(np.stack([(xx * 2) % 256, (yy * 5) % 256, (xx + yy) % 256], -1).astype(np.uint8))
    camera = Camera(W, H, HFOV, look_at(np.array([0.0, -0.6, 0.25]), np.array([0.0, 0.0, 0.06])))
    poses = {"pourer": translation(-0.05, 0.02, 0.0), "target": translation(0.06, -0.02, 0.0)}
    return renderer, camera, poses


def test_sphere_label_matches_projected_disc(renderer):
    """A sphere of radius r at distance d on the optical axis covers the disc of radius
    f r / sqrt(d^2 - r^2) about the principal point, and its depth is d - r at the centre."""
    renderer.clear_containers()
    r_m, d_m = 0.05, 0.5
    centre = np.array([0.0, 0.0, 0.3])
    camera = Camera(W, H, HFOV, look_at(centre + [0.0, -d_m, 0.0], centre))
    renderer.set_backdrop_image(np.zeros((4, 4, 3), np.uint8))
    out = renderer.render(camera, {}, sphere(r_m, centre, 5), LiquidShading(1.33, 0.2), 2.0)

    k = camera.intrinsics()
    rho = k["fx"] * r_m / math.sqrt(d_m**2 - r_m**2)
    vv, uu = np.mgrid[0:H, 0:W]
    dist = np.hypot(uu - k["cx"], vv - k["cy"])
    liquid = out.labels[..., 2] == 255
    assert liquid[dist < rho - 1.0].all()
    assert not liquid[dist > rho + 1.0].any()
    assert abs(liquid.sum() - math.pi * rho**2) < 0.02 * math.pi * rho**2
    assert (out.labels[..., 3][liquid] == VISIBLE_LIQUID).all()  # nothing in front of it
    assert (out.labels[..., 3][~liquid] == VISIBLE_NONE).all()
    cy, cx = H // 2, W // 2
    assert abs(int(out.depth_mm[cy, cx]) - 1000 * (d_m - r_m)) <= 1
    assert (out.depth_mm[~liquid & (vv < H // 2)] == 0).all()  # the backdrop has no depth


def test_visible_class_lies_inside_its_amodal_mask(scene):
    renderer, camera, poses = scene
    liquid = sphere(0.03, [0.0, -0.05, 0.09])
    out = renderer.render(camera, poses, liquid, LiquidShading(1.2, 0.2), 1.2)
    visible = out.labels[..., 3]
    for cls, channel in ((VISIBLE_POURER, 0), (VISIBLE_TARGET, 1), (VISIBLE_LIQUID, 2)):
        assert (visible == cls).sum() > 50, cls
        assert (out.labels[..., channel][visible == cls] == 255).all(), cls
    assert set(np.unique(out.labels[..., :3])) <= {0, 255}
    assert set(np.unique(visible)) <= {VISIBLE_NONE, VISIBLE_POURER, VISIBLE_TARGET, VISIBLE_LIQUID}


def test_amodal_mask_ignores_occluders(scene):
    """The pourer's mask is the same whether the target and liquid hide part of it or not."""
    renderer, camera, poses = scene
    near = dict(poses, target=translation(-0.04, -0.1, 0.0))  # the target in front of the pourer
    together = renderer.render(camera, near, sphere(0.03, [-0.05, -0.04, 0.09]), LiquidShading(1.33, 0.2), 1.2)
    hidden = (together.labels[..., 0] == 255) & (together.labels[..., 3] != VISIBLE_POURER)
    assert hidden.sum() > 100  # the pourer really is partly hidden
    far = dict(poses, target=translation(5.0, 5.0, 0.0))
    alone = renderer.render(camera, far, None, LiquidShading(1.33, 0.2), 1.2)
    np.testing.assert_array_equal(together.labels[..., 0], alone.labels[..., 0])


def test_negative_and_matched_index_liquid_differ_only_by_highlights(scene):
    renderer, camera, poses = scene
    liquid = sphere(0.03, [0.0, -0.05, 0.09])
    negative = renderer.render(camera, poses, None, LiquidShading(1.33, 0.2), 1.2)
    plain = renderer.render(camera, poses, liquid, LiquidShading(1.0, 0.0, highlights=False), 1.2)
    lit = renderer.render(camera, poses, liquid, LiquidShading(1.0, 0.0, highlights=True), 1.2)
    np.testing.assert_array_equal(plain.rgb, negative.rgb)  # the liquid alone is invisible
    diff = lit.rgb.astype(int) - negative.rgb.astype(int)
    assert (diff >= 0).all()  # highlights only add light
    assert diff.max() > 100
    assert not diff[lit.labels[..., 3] != VISIBLE_LIQUID].any()  # and only on the liquid
    assert (negative.labels[..., 2] == 0).all()
    assert (plain.labels[..., 2] == 255).sum() > 100


def test_refraction_and_reflection_change_only_liquid_pixels(scene):
    renderer, camera, poses = scene
    liquid = sphere(0.03, [0.0, -0.05, 0.09])
    base = renderer.render(camera, poses, liquid, LiquidShading(1.0, 0.0, highlights=False), 1.2)
    water = renderer.render(camera, poses, liquid, LiquidShading(1.33, 0.0, highlights=False), 1.2)
    shiny = renderer.render(camera, poses, liquid, LiquidShading(1.33, 0.2, highlights=False), 1.2)
    on_liquid = base.labels[..., 3] == VISIBLE_LIQUID
    for out in (water, shiny):
        changed = (out.rgb != base.rgb).any(axis=2)
        assert changed[on_liquid].mean() > 0.5
        # Elsewhere only the shadow of the water (an index-matched liquid casts none) darkens pixels.
        assert (out.rgb <= base.rgb)[~on_liquid].all()
    assert (shiny.rgb != water.rgb).any(axis=2)[on_liquid].mean() > 0.5
    assert not (shiny.rgb != water.rgb).any(axis=2)[~on_liquid].any()


def test_same_inputs_give_identical_bytes(scene):
    renderer, camera, poses = scene
    liquid = sphere(0.03, [0.0, -0.05, 0.09])
    a = renderer.render(camera, poses, liquid, LiquidShading(1.2, 0.2), 1.2)
    renderer.render(camera, poses, sphere(0.05, [0.02, 0.0, 0.1]), LiquidShading(1.1, 0.0), 1.2)
    b = renderer.render(camera, poses, liquid, LiquidShading(1.2, 0.2), 1.2)
    for x, y in ((a.rgb, b.rgb), (a.labels, b.labels), (a.depth_mm, b.depth_mm)):
        assert x.tobytes() == y.tobytes()


def test_open_and_empty_liquid_meshes_render(scene):
    """A liquid sheet with no back surface and a frame with no liquid both render."""
    renderer, camera, poses = scene
    sheet = mesh_from_arrays(np.array([[-0.05, -0.1, 0.12], [0.05, -0.1, 0.12], [0.0, -0.1, 0.2]]),
                             np.array([[0, 2, 1]]), closed=False)
    out = renderer.render(camera, poses, sheet, LiquidShading(1.33, 0.2), 1.2)
    assert (out.labels[..., 3] == VISIBLE_LIQUID).sum() > 20
    empty = renderer.render(camera, poses, EMPTY_MESH, LiquidShading(1.33, 0.2), 1.2)
    assert (empty.labels[..., 2] == 0).all()


def test_face_culling_of_closed_liquid_changes_nothing(scene):
    """A closed liquid is drawn with face culling; the same mesh marked open is drawn on
    both sides: the images must agree exactly."""
    renderer, camera, poses = scene
    closed = sphere(0.03, [0.0, -0.05, 0.09])
    assert closed.closed
    both_sides = dataclasses.replace(closed, closed=False)
    a = renderer.render(camera, poses, closed, LiquidShading(1.33, 0.2), 1.2)
    b = renderer.render(camera, poses, both_sides, LiquidShading(1.33, 0.2), 1.2)
    for x, y in ((a.rgb, b.rgb), (a.labels, b.labels), (a.depth_mm, b.depth_mm)):
        np.testing.assert_array_equal(x, y)


def test_water_sphere_is_a_lens_that_inverts_the_background(renderer):
    """Refraction at the front and back surfaces: a ball of water (focal length about
    n R / (2 (n - 1)) = 2 R) in front of a far backdrop shows it mirrored; at IOR 1.0 it
    shows it as it is."""
    renderer.clear_containers()
    centre = np.array([0.0, 0.0, 0.3])
    camera = Camera(W, H, HFOV, look_at(centre + [0.0, -0.5, 0.0], centre))
    left_red = np.zeros((60, 80, 3), np.uint8)
    left_red[:, :40, 0] = 255
    left_red[:, 40:, 2] = 255
    renderer.set_backdrop_image(left_red)
    ball = sphere(0.05, centre, 5)
    k = camera.intrinsics()
    row, left, right = round(k["cy"]), round(k["cx"] - 8), round(k["cx"] + 8)
    straight = renderer.render(camera, {}, ball, LiquidShading(1.0, 0.0, highlights=False), 2.0)
    water = renderer.render(camera, {}, ball, LiquidShading(1.33, 0.0, highlights=False), 2.0)
    assert straight.labels[row, left, 3] == VISIBLE_LIQUID and straight.labels[row, right, 3] == VISIBLE_LIQUID
    assert straight.rgb[row, left, 0] > 200 and straight.rgb[row, right, 2] > 200
    assert water.rgb[row, left, 2] > 200 and water.rgb[row, left, 0] < 50  # mirrored
    assert water.rgb[row, right, 0] > 200 and water.rgb[row, right, 2] < 50


def test_intrinsics_and_pose_project_world_points_onto_their_pixels(renderer):
    """K and the camera pose written to meta.json put a world point where it is drawn."""
    renderer.clear_containers()
    camera = Camera(W, H, HFOV, look_at(np.array([0.3, -0.4, 0.35]), np.array([0.0, 0.0, 0.05])))
    k = np.array(camera.intrinsics()["K"])
    for point in ([0.05, 0.02, 0.1], [-0.06, -0.03, 0.02], [0.0, 0.08, 0.15]):
        out = renderer.render(camera, {}, sphere(0.006, point, 3), LiquidShading(1.33, 0.0), 2.0)
        gl = camera.view() @ np.array([*point, 1.0])
        u, v, w = k @ (np.diag([1.0, -1.0, -1.0]) @ gl[:3])
        vv, uu = np.nonzero(out.labels[..., 2])
        assert abs(uu.mean() - u / w) < 0.5 and abs(vv.mean() - v / w) < 0.5


def test_a_reflection_heading_down_shows_the_table_not_the_maps_ground(renderer):
    """A mirror ball above the table: what its lower half reflects is the table (grey
    here), not the environment's ground (red here) that the table hides."""
    from pourgen.render.gpu import Texture

    renderer.clear_containers()
    sky_and_ground = np.zeros((16, 32, 3), np.float32)
    sky_and_ground[:8, :, 2] = 1.0   # blue sky
    sky_and_ground[8:, :, 0] = 1.0   # red ground
    renderer.set_environment_radiance("sky-and-ground", sky_and_ground)
    renderer.set_texture(Texture.TABLE, np.full((4, 4, 3), 128, np.uint8))
    renderer.set_backdrop_overlay(np.zeros((4, 4, 4), np.uint8))
    renderer.set_light()
    centre = np.array([0.0, 0.0, 0.12])
    camera = Camera(W, H, HFOV, look_at(np.array([0.0, -0.5, 0.2]), centre))
    mirror = renderer.render(camera, {}, sphere(0.05, centre, 5), LiquidShading(1.0, 1.0, highlights=False), 2.0)
    liquid = mirror.labels[..., 3] == VISIBLE_LIQUID
    rows = np.nonzero(liquid.any(axis=1))[0]
    lower = liquid & (np.arange(H)[:, None] > (rows.min() + rows.max()) / 2 + 4)
    rgb = mirror.rgb.astype(int)
    red = rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2])
    assert lower.sum() > 100
    assert np.all(red[lower] < 20)
    assert np.mean(np.abs(rgb[..., 0] - rgb[..., 1])[lower]) < 10   # the grey table
