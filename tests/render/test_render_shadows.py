"""The shadow map's geometry on the CPU (pourgen.render.shadows): what it covers, where a
point lands in it, how far along the light, how soft its edge and how much light the
liquid lets through."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pourgen.render import medium, shadows


def homogeneous(points: np.ndarray) -> np.ndarray:
    return np.hstack([points, np.ones((len(points), 1))])


def box(lo, hi) -> np.ndarray:
    """(8, 3) corners of an axis-aligned box."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], float)


KEY = np.array([0.3, -0.4, 0.8]) / np.linalg.norm([0.3, -0.4, 0.8])


def test_the_map_covers_every_caster_point_with_its_margin():
    points = np.vstack([box([-0.1, -0.05, 0.0], [0.0, 0.05, 0.12]), box([0.05, -0.08, 0.0], [0.2, 0.08, 0.06])])
    frame = shadows.fit(points, KEY)
    mapped = (frame.to_map @ homogeneous(points).T).T
    margin_uv = shadows.SHADOW_MARGIN_M / (frame.texel_m * frame.map_px)
    assert mapped[:, :2].min() >= margin_uv - 1e-9 and mapped[:, :2].max() <= 1.0 - margin_uv + 1e-9
    # The longer side of the fitted square just fits with the margin on both sides.
    extent = mapped[:, :2].max(axis=0) - mapped[:, :2].min(axis=0)
    assert extent.max() == pytest.approx(1.0 - 2.0 * margin_uv)
    clip = (frame.proj @ frame.view @ homogeneous(points).T).T
    assert np.all(np.abs(clip[:, :3]) <= 1.0 + 1e-9)  # inside the orthographic volume
    assert frame.texel == (1.0 / shadows.SHADOW_MAP_PX, frame.texel_m)


def test_a_known_point_lands_where_it_must():
    centre = np.array([0.1, 0.2, 0.05])
    points = box(centre - 0.05, centre + 0.05)
    frame = shadows.fit(points, KEY)
    u, v, distance, w = frame.to_map @ np.append(centre, 1.0)
    # The map looks at the boxes' centre from one metre up the light: the middle of the map.
    assert (u, v, w) == pytest.approx((0.5, 0.5, 1.0)) and distance == pytest.approx(1.0)
    # Moving towards the light shortens the distance and keeps the texel.
    u2, v2, nearer, _ = frame.to_map @ np.append(centre + 0.03 * KEY, 1.0)
    assert (u2, v2) == pytest.approx((0.5, 0.5)) and nearer == pytest.approx(0.97)
    # Across the light, one texel of the map is texel_m metres.
    across = np.cross(KEY, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    u3, v3, same, _ = frame.to_map @ np.append(centre + frame.texel_m * across, 1.0)
    assert math.hypot(u3 - 0.5, v3 - 0.5) == pytest.approx(1.0 / frame.map_px)
    assert same == pytest.approx(1.0)


def test_the_light_view_is_rigid_and_looks_down_the_light():
    frame = shadows.fit(box([0, 0, 0], [0.1, 0.1, 0.1]), np.array([0.0, 0.0, 1.0]))  # the sun at the zenith
    rotation = frame.view[:3, :3]
    assert np.allclose(rotation @ rotation.T, np.eye(3)) and np.linalg.det(rotation) == pytest.approx(1.0)
    assert np.allclose(rotation @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])  # towards the light is the view's +z


def test_caster_points_come_from_every_container_box_or_else_the_liquid():
    corners = homogeneous(box([-0.01, -0.01, 0.0], [0.01, 0.01, 0.02]))
    pose = np.eye(4)
    pose[:3, 3] = (0.5, 0.0, 0.1)
    points = shadows.caster_points([(pose, corners), (np.eye(4), corners)], np.zeros((2, 3)))
    assert points.shape == (16, 3)
    assert np.allclose(points[:8], corners[:, :3] + [0.5, 0.0, 0.1]) and np.allclose(points[8:], corners[:, :3])
    bounds = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]])
    assert np.array_equal(shadows.caster_points([], bounds), bounds)
    nothing = shadows.caster_points([], None)
    assert nothing.shape == (0, 3)
    assert shadows.fit(nothing, KEY) is shadows.EMPTY and shadows.EMPTY.texel_m == 0.0


def test_penumbra_grows_with_the_spread_of_the_light_within_its_bounds():
    assert shadows.penumbra_px(0.0, 0.001) == 1.0  # a point light: one texel
    assert shadows.penumbra_px(math.radians(60.0), 0.001) == shadows.MAX_PENUMBRA_PX
    spread = math.atan(2.5 * 0.001 / shadows.PENUMBRA_REACH_M)  # 2.5 texels of blur
    assert shadows.penumbra_px(spread, 0.001) == pytest.approx(2.5)


def test_liquid_lets_through_what_refraction_and_its_body_leave():
    assert shadows.liquid_transmittance(1.0) == 1.0  # index-matched: no shadow
    assert shadows.liquid_transmittance(1.33) == pytest.approx(shadows.WATER_SHADOW_TRANSMITTANCE)
    assert shadows.liquid_transmittance(2.0) == pytest.approx(shadows.WATER_SHADOW_TRANSMITTANCE)  # at most
    half_way = shadows.liquid_transmittance(1.165)
    assert half_way == pytest.approx((1.0 + shadows.WATER_SHADOW_TRANSMITTANCE) / 2.0)
    absorption, scattering = (5.0, 10.0, 20.0), (0.0, 0.0, 0.0)
    murky = shadows.liquid_transmittance(1.33, absorption, scattering)
    body = medium.shadow_transmittance(absorption, scattering)
    assert 0.0 < body < 1.0 and murky == pytest.approx(shadows.WATER_SHADOW_TRANSMITTANCE * body)
