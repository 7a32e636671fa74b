"""The frame's light on the CPU (pourgen.render.lighting): the tone curve, the
environment's rotation, the table's light below things and the contact darkening."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pourgen.render import lighting
from pourgen.render.environments import environment_from_radiance

SKY_RADIANCE = 0.7


def uniform_sky() -> np.ndarray:
    return np.full((32, 64, 3), SKY_RADIANCE, np.float32)


def sun_sky(elevation_deg: float = 40.0, azimuth_deg: float = 20.0) -> np.ndarray:
    """A dim sky with one small bright sun, (32, 64, 3)."""
    h, w = 32, 64
    theta = (np.arange(h) + 0.5) / h * math.pi
    phi = ((np.arange(w) + 0.5) / w - 0.5) * 2.0 * math.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    sky = np.full((h, w, 3), 0.2, np.float32)
    sky[(d @ sun) > math.cos(math.radians(8.0))] = 500.0
    return sky


def test_tone_map_is_the_aces_curve_with_gamma_two():
    assert lighting.tone_map(np.zeros(3), 1.0).tolist() == [0.0, 0.0, 0.0]
    assert np.allclose(lighting.tone_map(np.full(3, 1e6), 1.0), 1.0)  # saturates at white
    x = 0.3
    aces = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)
    assert lighting.tone_map(np.array([0.15]), 2.0)[0] == pytest.approx(math.sqrt(aces))  # exposure first
    ramp = lighting.tone_map(np.linspace(0.0, 3.0, 200), 1.0)
    assert np.all(np.diff(ramp) > 0)  # brighter radiance, brighter pixel, up to white


def test_rotation_z_is_a_proper_rotation_about_the_vertical():
    r = lighting.rotation_z(90.0)
    assert np.allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) and np.allclose(r @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    for angle in (0.0, 33.0, 270.0):
        r = lighting.rotation_z(angle)
        assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)


def test_key_direction_is_unit_and_turns_with_the_environment():
    env = environment_from_radiance("sun", sun_sky(40.0, 20.0))
    plain = lighting.key_dir_world(env, lighting.rotation_z(0.0))
    assert np.linalg.norm(plain) == pytest.approx(1.0, abs=1e-6)
    assert math.degrees(math.asin(plain[2])) == pytest.approx(40.0, abs=3.0)
    turned = lighting.key_dir_world(env, lighting.rotation_z(90.0))
    assert np.linalg.norm(turned) == pytest.approx(1.0, abs=1e-6)
    assert turned[2] == pytest.approx(plain[2])  # the sun's height does not change
    azimuth = math.degrees(math.atan2(turned[1], turned[0]) - math.atan2(plain[1], plain[0]))
    assert azimuth % 360.0 == pytest.approx(90.0, abs=1e-6)


def test_table_under_a_uniform_sky_reflects_albedo_times_the_sky():
    env = environment_from_radiance("uniform", uniform_sky())
    albedo = np.array([0.2, 0.5, 0.8])
    # A Lambertian surface facing up under a sky of radiance L receives pi L and sends back albedo L.
    assert np.allclose(lighting.table_radiance(env, albedo), albedo * SKY_RADIANCE, rtol=0.02)
    assert np.allclose(lighting.table_irradiance(env, lighting.rotation_z(50.0)), math.pi * SKY_RADIANCE, rtol=0.02)


def irradiance(sh: np.ndarray, normal) -> np.ndarray:
    """(3,) irradiance of harmonics ``sh`` (9, 3) on a surface facing unit ``normal``."""
    x, y, z = normal
    basis = np.array([0.282095, 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y, 1.092548 * y * z,
                      0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y)])
    return basis @ sh


def test_objects_over_a_white_table_under_a_uniform_sky_see_a_uniform_sphere():
    env = environment_from_radiance("uniform", uniform_sky())
    sh = lighting.objects_sh(env, np.ones(3))
    assert sh.shape == (9, 3)
    for normal in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.6, 0.0, -0.8]):
        assert np.allclose(irradiance(sh, normal), math.pi * SKY_RADIANCE, rtol=0.03)
    # Over a black table what faces down sees almost nothing, what faces up the whole sky.
    dark = lighting.objects_sh(env, np.zeros(3))
    assert np.allclose(irradiance(dark, [0.0, 0.0, 1.0]), math.pi * SKY_RADIANCE, rtol=0.1)
    assert np.all(irradiance(dark, [0.0, 0.0, -1.0]) < 0.1 * math.pi * SKY_RADIANCE)


def test_env_lod_matches_the_blur_of_the_coat():
    assert lighting.env_lod(0.0, 256) == 0.0
    assert lighting.env_lod(0.01, 256) == 0.0  # sharper than a texel: the full map
    assert lighting.env_lod(4 * 2 * math.pi / 256, 256) == pytest.approx(2.0)


def translated(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def box_corners(radius: float, height: float) -> np.ndarray:
    return np.array([[x, y, z, 1.0] for x in (-radius, radius) for y in (-radius, radius) for z in (0.0, height)])


def test_contacts_darken_where_a_container_stands_and_fade_as_it_lifts():
    r = 0.04
    standing = (translated(0.1, -0.2, 0.0), box_corners(r, 0.1), r)
    lifted = (translated(-0.3, 0.05, r / 4), box_corners(r, 0.1), r)
    out = lighting.contacts([standing, lifted])
    assert out.shape == (2, 4)
    assert np.allclose(out[0], [0.1, -0.2, r, lighting.CONTACT_DARKENING])
    assert np.allclose(out[1], [-0.3, 0.05, r, lighting.CONTACT_DARKENING * math.exp(-1.0)])
    alone = lighting.contacts([standing])
    assert np.allclose(alone[1], [0.0, 0.0, 1.0, 0.0])  # an empty slot darkens nothing
    three = lighting.contacts([standing, lifted, standing])
    assert np.array_equal(three, out)  # only the first two reach the shaders
