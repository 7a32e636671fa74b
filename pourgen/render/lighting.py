"""The light of one frame, worked out on the CPU: what the renderer hands its shaders as
uniforms, in plain numpy so each value can be checked alone.

The environment (:class:`pourgen.render.environment.Environment`) is turned about world z
by the frame's rotation; its main light becomes a world direction, the rest reaches
things above the table as 9 irradiance harmonics with the table's own light below
them, and containers standing on the table darken it at their footprint (the sky they
hide). ``tone_map`` is the shaders' tone curve, for checks and for reference renders.
"""

from __future__ import annotations

import math

import numpy as np

UP = (0.0, 0.0, 1.0)
CONTACT_DARKENING = 0.6  # share of the sky a container standing on the table hides at its edge
CONTACT_SLOTS = 2  # the shaders take the footprints of this many containers


def tone_map(radiance: np.ndarray, exposure: float) -> np.ndarray:
    """Display values in [0, 1] of linear ``radiance`` (..., 3): the shaders' tone curve
    (ACES filmic fit, display gamma 2) after multiplying by ``exposure``."""
    x = np.asarray(radiance, np.float64) * exposure
    y = np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    return np.sqrt(y)


def rotation_z(angle_deg: float) -> np.ndarray:
    """(3, 3) rotation about world z by ``angle_deg``."""
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def key_dir_world(env, env_rotation: np.ndarray) -> np.ndarray:
    """(3,) unit world direction towards the main light of ``env`` turned by ``env_rotation`` (3, 3)."""
    return env_rotation @ env.key_dir.astype(float)


def table_radiance(env, table_albedo: np.ndarray) -> np.ndarray:
    """(3,) radiance of a table of mean linear ``table_albedo`` (3,) as things above it see
    it: a Lambertian surface facing up, lit by the environment's rest and its main light."""
    up = np.array(UP)
    table_irradiance = env.irradiance(up) + env.key_rgb * max(float(env.key_dir[2]), 0.0)
    return table_albedo * table_irradiance / math.pi


def objects_sh(env, table_albedo: np.ndarray) -> np.ndarray:
    """(9, 3) harmonics of the light on things above the table: the environment above,
    the table (:func:`table_radiance`) below."""
    return env.sh_over(table_radiance(env, table_albedo))


def table_irradiance(env, env_rotation: np.ndarray) -> np.ndarray:
    """(3,) irradiance of the rest of the environment on the table, which faces world up
    (the same for every point of it): the harmonics read in the environment's frame."""
    return env.irradiance(env_rotation.T @ np.array(UP))


def env_lod(roughness: float, env_width_px: int) -> float:
    """The mip level of an environment map ``env_width_px`` wide whose texels are about as
    wide as a coat of ``roughness`` blurs its reflection (0: the full map)."""
    return max(0.0, math.log2(max(roughness * env_width_px / (2 * math.pi), 1.0)))


def contacts(footprints) -> np.ndarray:
    """(2, 4) per container of ``footprints`` (pose (4, 4) body -> world, body-frame
    bounding-box corners (8, 4) homogeneous, radius about the body z axis in metres; the
    first :data:`CONTACT_SLOTS` are used): world xy of its footprint centre, its radius and
    how much the table darkens at its edge (0.6 standing on it, fading as it is lifted by
    a quarter of its radius). An empty slot darkens nothing."""
    out = np.zeros((CONTACT_SLOTS, 4))
    out[:, 2] = 1.0
    for i, (pose, corners, radius_m) in enumerate(list(footprints)[:CONTACT_SLOTS]):
        pose = np.asarray(pose, float)
        base = pose @ np.array([0.0, 0.0, corners[:, 2].min(), 1.0])
        height = max(float((pose @ corners.T)[2].min()), 0.0)
        radius = max(radius_m, 1e-3)
        out[i] = (base[0], base[1], radius, CONTACT_DARKENING * math.exp(-height / (0.25 * radius)))
    return out


def schlick_reflectance(cos, ior: float):
    """Schlick's Fresnel reflectance of light meeting a surface of index ``ior`` (from the
    air) at ``cos`` (scalar or array) to its normal: F0 + (1 - F0) (1 - cos)^5, F0 of the IOR."""
    f0 = ((ior - 1.0) / (ior + 1.0)) ** 2
    return f0 + (1.0 - f0) * (1.0 - cos) ** 5


def submerged_share(env, ior: float) -> np.ndarray:
    """(3,) the share of the environment's light a level surface keeps under a level
    liquid surface of index ``ior``: the upper hemisphere's irradiance with each
    direction's radiance times its Fresnel transmission into the liquid (Schlick's, F0 of
    the IOR), against the same without the liquid. Light arriving low (a sun on the
    horizon) is mostly reflected off the liquid, so a pool's floor is lit less than the
    dry floor beside it. The same for any turn of the environment about z."""
    radiance = np.asarray(env.radiance, np.float64)
    h = radiance.shape[0]
    theta = (np.arange(h) + 0.5) / h * math.pi  # from the zenith, row by row
    upper = theta < math.pi / 2.0
    cos = np.cos(theta[upper])
    transmitted = 1.0 - schlick_reflectance(cos, ior)
    weight = cos * np.sin(theta[upper])  # cos theta dOmega per row (the row's width cancels)
    rows = radiance[upper].mean(axis=1)  # (rows, 3) mean radiance per row
    dry = (rows * weight[:, None]).sum(axis=0)
    wet = (rows * (weight * transmitted)[:, None]).sum(axis=0)
    return np.where(dry > 0.0, wet / np.maximum(dry, 1e-30), 1.0 - schlick_reflectance(1.0, ior))
