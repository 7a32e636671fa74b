"""Environment light on a container with its own walls in the way.

Deep in a cup or bowl a surface sees the sky only through the opening, and which part of
the sky depends on where it lies: near the wall it looks out over the far rim. Once per
container mesh its visibility is baked per vertex: for each of :data:`DIRECTIONS`
directions spread evenly over the sphere, whether the vertex sees out along it (the mesh
rendered orthographically from that direction, a distance map as in shadow mapping).
That gives a (vertices, directions) matrix of visibility times the cosine to the normal
(:class:`Occlusion`); each frame the irradiance of every vertex is that matrix times the
radiance arriving from each direction, turned into the world by the container's pose
(:func:`sky_irradiance`): the environment's rest (its main light is the shadow-mapped key
light) above the table's plane, the table's own light below it.

What a vertex does not see is the container itself; its light comes back after one bounce
off walls of the container's mean albedo, taking those walls as lit like the vertex (the
furnace approximation: E = E_sky / (1 - albedo (1 - open))).

Under a level liquid surface the same vertex is lit differently (:func:`submerged_weights`):
each direction's light crosses the surface, losing its Fresnel reflection (nearly all of
it for light arriving low, a sun on the horizon), and arrives bent towards the vertical,
so a wall facing a low light gets little of it and a floor most of what falls from high.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pourgen.render.camera import look_at, rigid_inverse
from pourgen.render.lighting import schlick_reflectance
from pourgen.render.meshes import MeshData

DIRECTIONS = 128  # cells of 0.1 sr, about 20 degrees across
BAKE_PX = 256
BIAS_TEXELS = 2.0  # a vertex is tested this far out along its normal (its own faces stay behind it)


def sphere_directions(n: int = DIRECTIONS) -> np.ndarray:
    """(n, 3) unit directions evenly over the sphere (a Fibonacci lattice), each standing
    for 4 pi / n steradians."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


@dataclass(frozen=True)
class Occlusion:
    """Baked visibility of one mesh: ``weights`` (V, K) float32 (steradians): visibility
    of direction k from vertex v times the cosine to the vertex normal, normalised so an
    unoccluded vertex sums to pi; irradiance = weights @ radiance (K, 3). ``open`` (V,)
    the cosine-weighted share of directions each vertex sees out along (1: nothing in the way)."""

    weights: np.ndarray
    open: np.ndarray
    normals: np.ndarray  # (V, 3) float32 unit vertex normals, body frame


def bake(ctx, program, mesh: MeshData, directions: np.ndarray | None = None) -> Occlusion:
    """Bake the visibility of ``mesh`` (body frame) with a moderngl context and the shadow
    program of ``pourgen.render.shaders`` (it writes the distance from the light camera)."""
    import moderngl

    dirs = sphere_directions() if directions is None else np.asarray(directions, float)
    v = mesh.vertices.astype(np.float64)
    n = mesh.normals.astype(np.float64)
    if mesh.empty:
        return Occlusion(np.zeros((len(v), len(dirs)), np.float32), np.ones(len(v), np.float32),
                         np.zeros((len(v), 3), np.float32))
    centre = (v.min(axis=0) + v.max(axis=0)) / 2.0
    radius = float(np.linalg.norm(v - centre, axis=1).max()) * 1.05 + 1e-4
    texel = 2.0 * radius / BAKE_PX
    tex = ctx.texture((BAKE_PX, BAKE_PX), 2, dtype="f4")
    fbo = ctx.framebuffer([tex])
    vbo, ibo = ctx.buffer(mesh.interleaved()), ctx.buffer(mesh.index_bytes())
    vao = ctx.vertex_array(program, [(vbo, "3f 12x", "in_position")], ibo, 4)
    near, far = 0.5 * radius, 3.5 * radius  # the camera stands 2 radii out: the whole mesh lies between
    proj = np.array([[1 / radius, 0, 0, 0], [0, 1 / radius, 0, 0],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)], [0, 0, 0, 1]])
    cosines = np.maximum(n @ dirs.T, 0.0)  # (V, K)
    visible = np.zeros_like(cosines, dtype=bool)
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    ctx.enable(moderngl.BLEND)
    ctx.blend_equation = moderngl.MIN
    program["u_proj"].write(np.ascontiguousarray(proj.astype("f4").T).tobytes())
    program["u_model"].write(np.ascontiguousarray(np.eye(4, dtype="f4")).tobytes())
    program["u_caster"].value = (1.0, 0.0)
    try:
        for k, d in enumerate(dirs):
            view = rigid_inverse(look_at(centre + 2.0 * radius * d, centre))
            program["u_view"].write(np.ascontiguousarray(view.astype("f4").T).tobytes())
            fbo.use()
            fbo.clear(1.0e6, 1.0e6, 0.0, 0.0)
            vao.render()
            depth = np.frombuffer(fbo.read(components=2, dtype="f4"), np.float32).reshape(BAKE_PX, BAKE_PX, 2)[..., 0]
            p = v + BIAS_TEXELS * texel * n
            local = p @ view[:3, :3].T + view[:3, 3]
            col = np.clip(((local[:, 0] / radius + 1.0) / 2.0 * BAKE_PX).astype(int), 0, BAKE_PX - 1)
            row = np.clip(((local[:, 1] / radius + 1.0) / 2.0 * BAKE_PX).astype(int), 0, BAKE_PX - 1)
            visible[:, k] = -local[:, 2] <= depth[row, col]
    finally:
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.BLEND)
        for obj in (vao, vbo, ibo, fbo, tex):
            obj.release()
    total = cosines.sum(axis=1, keepdims=True)
    weights = np.where(total > 0, math.pi * cosines * visible / np.maximum(total, 1e-12), 0.0)
    unit = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return Occlusion(weights.astype(np.float32), (weights.sum(axis=1) / math.pi).astype(np.float32),
                     unit.astype(np.float32))


def sky_irradiance(occlusion: Occlusion, directions: np.ndarray, rotation: np.ndarray, env, world_to_env: np.ndarray,
                   below_radiance: np.ndarray, albedo: float) -> np.ndarray:
    """Per-vertex irradiance (V, 3) of the environment without its main light, the
    container posed by ``rotation`` (3, 3, body -> world): the rest of ``env`` (an
    ``environments.Environment``, turned by ``world_to_env``) above the table's plane,
    ``below_radiance`` (3,) below it, one bounce off the container's own walls of mean
    ``albedo`` (a scalar or per channel (3,): yellow walls light the floor between them yellow)."""
    return _bounced(occlusion, occlusion.weights @ _radiance(directions, rotation, env, world_to_env, below_radiance),
                    albedo)


def _radiance(directions, rotation, env, world_to_env, below_radiance) -> np.ndarray:
    """(K, 3) float32: the light arriving from each direction (body frame) at ``rotation``."""
    world = np.asarray(directions, float) @ np.asarray(rotation, float).T
    radiance = env.rest_radiance(world @ np.asarray(world_to_env, float).T)
    radiance[world[:, 2] < 0.0] = below_radiance
    return radiance.astype(np.float32)


def _bounced(occlusion: Occlusion, direct: np.ndarray, albedo) -> np.ndarray:
    """``direct`` (V, 3) with the walls' light, ``albedo`` a scalar or per channel (3,)."""
    return direct / (1.0 - np.asarray(albedo, np.float32) * (1.0 - occlusion.open)[:, None])


def internal_reflectance(ior: float) -> float:
    """The share of diffuse light from inside a liquid of index ``ior`` that its level
    surface sends back down: 1 - (1 - r_e) / ior^2, r_e the cosine-weighted Schlick
    reflectance of light arriving from the air (light beyond the critical angle is
    reflected whole). For water 0.47: of what a pool's floor gives back upwards about half
    returns to it."""
    if ior <= 1.0:  # no surface to reflect at (Schlick's form would still reflect at grazing)
        return 0.0
    theta = (np.arange(2048) + 0.5) / 2048 * (math.pi / 2.0)
    fresnel = schlick_reflectance(np.cos(theta), ior)
    r_e = float((fresnel * 2.0 * np.cos(theta) * np.sin(theta)).sum() * (math.pi / 2.0) / 2048)
    return 1.0 - (1.0 - r_e) / ior**2


def submerged_weights(occlusion: Occlusion, directions: np.ndarray, rotation: np.ndarray,
                      ior: float) -> tuple[np.ndarray, np.ndarray, float]:
    """How the vertices lying under a level surface of a liquid of index ``ior`` are lit,
    the container posed by ``rotation`` (3, 3, body -> world): (weights (V, K), walls (V,)
    float32, internal): :attr:`Occlusion.weights` under the liquid, the share (of pi) of
    the light of walls that a vertex gets, and the liquid's :func:`internal_reflectance`.
    Light from a direction w above the surface (world z > 0) enters it with Schlick's
    Fresnel transmission T(w_z) and travels on along w' (refracted, steeper); on a vertex
    of normal n it gives T (n . w') w_z / w'_z of what it gives a surface facing it in air
    (the beam's cross-section narrows by w_z / w'_z; the radiance gained in the denser
    medium cancels the solid angle it is squeezed into). Visibility is the dry one (the
    path's bend at the surface is not traced). The walls in the way shine as in air
    (:func:`sky_irradiance`'s one bounce), their light entering the same way, so a wet
    wall in a tipped cup, which sees the sky only low through the opening, still gets the
    light of the dry walls above the liquid; light from below the table's plane is
    unchanged."""
    rotation = np.asarray(rotation, float)
    w = (np.asarray(directions, float) @ rotation.T).astype(np.float32)  # (K, 3) world
    n = occlusion.normals @ rotation.T.astype(np.float32)  # (V, 3) world
    up = w[:, 2] > 0.0
    cos = np.clip(w[:, 2], 0.0, 1.0)
    transmitted = 1.0 - schlick_reflectance(cos, ior)
    bent = w.copy()
    bent[:, :2] /= ior
    bent[:, 2] = np.sqrt(np.maximum(1.0 - (bent[:, :2] ** 2).sum(axis=1), 0.0))
    gain = (transmitted * cos / np.maximum(bent[:, 2], 1e-6)).astype(np.float32)  # (K,)
    facing = np.maximum(n @ w.T, 0.0)  # (V, K): the dry weights' cosine
    d_omega = math.pi / np.maximum(facing.sum(axis=1, keepdims=True), 1e-12)  # each direction's share
    visible = np.where(facing > 1e-6, occlusion.weights / np.maximum(facing * d_omega, 1e-12), 0.0)
    wet = np.where(up[None, :], np.maximum(n @ bent.T, 0.0) * gain[None, :], facing) * (facing > 1e-6) * d_omega
    walls = ((1.0 - visible) * wet).sum(axis=1) / math.pi
    return (visible * wet).astype(np.float32), walls.astype(np.float32), internal_reflectance(ior)


def submerged_irradiance(occlusion: Occlusion, wet: tuple[np.ndarray, np.ndarray], dry: np.ndarray,
                         directions: np.ndarray, rotation: np.ndarray, env, world_to_env: np.ndarray,
                         below_radiance: np.ndarray, albedo: float) -> np.ndarray:
    """:func:`sky_irradiance` under the liquid, from :func:`submerged_weights` ``wet`` and
    the irradiance in air ``dry`` (V, 3) (what lights the walls in the way). What the
    surface gives back upwards, the liquid's surface partly returns (internal
    reflection, beyond the critical angle whole): E / (1 - albedo R_internal), as the
    walls' bounce in air."""
    weights, walls, internal = wet
    direct = weights @ _radiance(directions, rotation, env, world_to_env, below_radiance)
    albedo = np.asarray(albedo, np.float32)
    return (direct + albedo * walls[:, None] * dry) / (1.0 - albedo * internal)
