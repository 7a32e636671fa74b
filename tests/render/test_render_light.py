"""Environment light: the key light's shadow on the table, the environment seen behind the
scene in the right direction, the built-in environments and backdrop motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from render_fixtures import checker, cup, translation

from pourgen.records import VISIBLE_NONE, VISIBLE_TARGET
from pourgen.render import environments
from pourgen.render.assets import ENVIRONMENTS
from pourgen.render.backdrop import BackdropMotion
from pourgen.render.camera import Camera, look_at
from pourgen.render.lighting import rotation_z, tone_map
from pourgen.render.renderer import LiquidShading
from pourgen.render.textures import Material

W, H = 160, 120
SUN_ELEVATION_DEG, SUN_AZIMUTH_DEG = 45.0, 30.0


def sunny_sky(h: int = 64) -> np.ndarray:
    """An equirectangular sky (H, 2H, 3): dim blue-grey all round, a small bright sun."""
    d, _ = environments.map_directions(h, 2 * h)
    el, az = math.radians(SUN_ELEVATION_DEG), math.radians(SUN_AZIMUTH_DEG)
    sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    sky = np.empty((h, 2 * h, 3), np.float32)
    sky[:] = (0.25, 0.28, 0.32)
    sky[(d @ sun) > math.cos(math.radians(4.0))] = 2000.0
    return sky


def world_points(camera: Camera, depth_mm: np.ndarray) -> np.ndarray:
    """World positions (H, W, 3) of the pixels' surfaces from the depth output and K."""
    k = np.array(camera.intrinsics()["K"])
    vv, uu = np.mgrid[0:camera.height, 0:camera.width]
    z = depth_mm / 1000.0
    cam = np.stack([(uu - k[0, 2]) / k[0, 0] * z, -(vv - k[1, 2]) / k[1, 1] * z, -z], axis=-1)  # OpenGL axes
    return cam @ camera.pose[:3, :3].T + camera.pose[:3, 3]


@pytest.fixture
def sunny(renderer):
    renderer.clear_containers()
    renderer.set_container("target", cup(0.04, 0.004, 0.09), checker(seed=2), VISIBLE_TARGET)
    renderer.set_table(np.full((8, 8, 3), 180, np.uint8), Material(0.0, 1.0))
    renderer.set_environment_radiance("sunny", sunny_sky())
    renderer.set_backdrop_overlay(np.zeros((4, 4, 4), np.uint8))
    renderer.set_light()
    camera = Camera(W, H, 50.0, look_at(np.array([0.25, -0.5, 0.35]), np.array([0.0, 0.0, 0.03])))
    return renderer, camera


def test_key_light_is_found_in_the_sun():
    env = environments.environment_from_radiance("sunny", sunny_sky())
    el = math.degrees(math.asin(env.key_dir[2]))
    az = math.degrees(math.atan2(env.key_dir[1], env.key_dir[0]))
    assert abs(el - SUN_ELEVATION_DEG) < 2.0 and abs(az - SUN_AZIMUTH_DEG) < 2.0
    assert env.key_rgb.min() > 5 * env.irradiance([0.0, 0.0, 1.0]).max()  # the sun outshines the sky
    # The rest lights a surface facing up as the sky alone would (pi times its radiance).
    np.testing.assert_allclose(env.irradiance([0.0, 0.0, 1.0]), math.pi * np.array([0.25, 0.28, 0.32]), rtol=0.15)


@pytest.mark.parametrize("rotation_deg", [0.0, 180.0])
def test_container_shadows_the_table_away_from_the_sun(sunny, rotation_deg):
    """Table pixels under the container's shadow are darker than the same pixels with the
    container left out of the shadow pass only; the labels and depth do not change, and
    the darkened table lies on the far side of the cup from the (rotated) sun."""
    renderer, camera = sunny
    renderer.set_light(rotation_deg=rotation_deg)
    poses = {"target": translation(0.0, 0.0, 0.0)}
    lit = renderer.render(camera, poses, None, LiquidShading(1.33, 0.02), 2.0, shadow_casters=())
    shadowed = renderer.render(camera, poses, None, LiquidShading(1.33, 0.02), 2.0)
    np.testing.assert_array_equal(lit.labels, shadowed.labels)
    np.testing.assert_array_equal(lit.depth_mm, shadowed.depth_mm)
    table = (shadowed.labels[..., 3] == VISIBLE_NONE) & (shadowed.depth_mm > 0)
    luma = lambda img: img.astype(float) @ [0.299, 0.587, 0.114]  # noqa: E731
    darker = luma(lit.rgb) - luma(shadowed.rgb)
    assert (darker[table] >= -1).all()  # a shadow never brightens
    in_shadow = table & (darker > 20)
    assert in_shadow.sum() > 150
    assert darker[in_shadow].mean() > 40
    where = world_points(camera, shadowed.depth_mm)[in_shadow]
    assert np.abs(where[:, 2]).max() < 0.003  # on the table top
    sun_xy = (rotation_z(rotation_deg) @ renderer.env.key_dir.astype(float))[:2]
    away = -(where[:, :2] @ sun_xy) / np.linalg.norm(sun_xy)
    assert (away > 0).mean() > 0.95
    # The shadow of a 9 cm cup under a 45-degree sun reaches about 9 cm beyond its base.
    assert 0.06 < np.percentile(away, 98) < 0.16


def test_backdrop_is_the_environment_in_the_camera_direction(renderer):
    """Behind the scene each pixel shows the environment's radiance in the direction of its
    viewing ray (tone-mapped): checked against a smooth map looked up in numpy."""
    renderer.clear_containers()
    d, _ = environments.map_directions(64, 128)
    smooth = (0.6 + 0.4 * d[..., [0, 1, 2]]).astype(np.float32)  # colour = direction: any mix-up shows
    renderer.set_environment_radiance("directions", smooth)
    renderer.set_backdrop_overlay(np.zeros((4, 4, 4), np.uint8))
    renderer.set_light(rotation_deg=70.0, exposure_gain=1.0)
    camera = Camera(W, H, 60.0, look_at(np.array([0.3, -0.4, 0.4]), np.array([0.0, 0.3, 0.5])))
    out = renderer.render(camera, {}, None, LiquidShading(1.33, 0.02), 3.0)
    k = np.array(camera.intrinsics()["K"])
    sky = out.depth_mm == 0
    vv, uu = np.nonzero(sky)
    assert len(vv) > 1000
    rays = np.stack([(uu - k[0, 2]) / k[0, 0], -(vv - k[1, 2]) / k[1, 1], -np.ones(len(uu))], axis=1)
    rays = rays @ camera.pose[:3, :3].T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    env_dirs = rays @ rotation_z(70.0)  # world -> environment frame
    expected = tone_map(0.6 + 0.4 * env_dirs, renderer.env.exposure) * 255.0
    assert np.abs(out.rgb[sky].astype(float) - expected).mean() < 2.0


def test_built_in_environments_and_motion():
    """The eight CC0 maps load (1024 x 512 radiance with a main light above the horizon);
    the backdrop motion differs from frame to frame and is the same for the same frame."""
    for name in ENVIRONMENTS:
        env = environments.environment(name)
        assert env.radiance.shape == (512, 1024, 3) and env.radiance.dtype == np.float32
        assert env.key_dir[2] > 0.0 and env.key_rgb.sum() > 0.0 and env.exposure > 0.0
    motion = BackdropMotion(1)
    frames = [motion.overlay(k) for k in (0, 10, 20)]
    assert all(f.shape == (192, 256, 4) for f in frames)
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[1], frames[2])
    assert np.array_equal(frames[1], BackdropMotion(1).overlay(10))
    assert motion.rotation_deg(2.0) != motion.rotation_deg(0.0) or motion.gain(2.0) != motion.gain(0.0)
