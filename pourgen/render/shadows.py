"""The key light's shadow map, its geometry worked out on the CPU: where the map looks
from, what it covers and what a texel of it is in metres, in plain numpy.

The map is an orthographic view along the environment's main light, fitted to the boxes
of the things that may cast a shadow (square texels, a margin for liquid beside them).
It stores, per texel, the distance along the light of the nearest container and of the
nearest liquid; a surface is in shadow where it lies farther along the light than what
the map holds. The liquid lets part of the light through (:func:`liquid_transmittance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pourgen.render import medium
from pourgen.render.camera import look_at, rigid_inverse

SHADOW_MAP_PX = 512
SHADOW_MARGIN_M = 0.04
# Share of the key light a water-like liquid (IOR 1.33) lets through to its shadow (it
# bends the rest aside); an index-matched liquid (IOR 1) bends nothing and casts none.
WATER_SHADOW_TRANSMITTANCE = 0.55
MAX_PENUMBRA_PX = 4.0  # the widest soft edge the shaders' filter spans
PENUMBRA_REACH_M = 0.05  # how far a typical shadow falls from its caster


@dataclass(frozen=True)
class ShadowFrame:
    """Where the shadow map looks from: ``view`` (4, 4) world -> light view (looking down
    -z towards the light's target), ``proj`` (4, 4) light view -> clip (orthographic,
    x and y over the map, z over the casters' depth), ``to_map`` (4, 4) world -> (map u,
    map v in [0, 1], distance along the light in metres), and ``texel_m`` the width of
    one of its ``map_px`` texels in metres (0: nothing to cast a shadow)."""

    view: np.ndarray
    proj: np.ndarray
    to_map: np.ndarray
    texel_m: float
    map_px: int = SHADOW_MAP_PX

    @property
    def texel(self) -> tuple[float, float]:
        """One texel: in map uv, in metres (the shaders' ``u_shadow_texel``)."""
        return (1.0 / self.map_px, self.texel_m)


EMPTY = ShadowFrame(np.eye(4), np.eye(4), np.eye(4), 0.0)


def caster_points(boxes, liquid_bounds: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) world points the map must cover: the corners of each container's box in
    ``boxes`` (pose (4, 4) body -> world, body-frame corners (8, 4) homogeneous), or,
    where there are none, ``liquid_bounds`` (2, 3) (the liquid's lowest and highest
    corners). Fitted to every container, so that removing one from the casters changes
    nothing else. Empty (0, 3) where there is nothing."""
    points = [(np.asarray(pose, float) @ corners.T).T[:, :3] for pose, corners in boxes]
    if not points and liquid_bounds is not None:
        points.append(np.asarray(liquid_bounds, float))
    return np.vstack(points) if points else np.zeros((0, 3))


def fit(points: np.ndarray, key_dir: np.ndarray, margin_m: float = SHADOW_MARGIN_M,
        map_px: int = SHADOW_MAP_PX) -> ShadowFrame:
    """The shadow map along unit ``key_dir`` (3,) (world, towards the light) that covers
    ``points`` (N, 3) with ``margin_m`` to spare: :data:`EMPTY` where there are none."""
    if len(points) == 0:
        return EMPTY
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    view = rigid_inverse(look_at(centre + key_dir, centre))
    local = points @ view[:3, :3].T + view[:3, 3]
    lo, hi = local.min(axis=0) - margin_m, local.max(axis=0) + margin_m
    half = float(max(hi[0] - lo[0], hi[1] - lo[1])) / 2.0  # square texels
    mid = (lo + hi) / 2.0
    near, far = -hi[2], -lo[2]
    proj = np.array([[1 / half, 0, 0, -mid[0] / half], [0, 1 / half, 0, -mid[1] / half],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)], [0, 0, 0, 1]])
    to_map = np.array([[0.5 / half, 0, 0, 0.5 - 0.5 * mid[0] / half], [0, 0.5 / half, 0, 0.5 - 0.5 * mid[1] / half],
                       [0, 0, -1.0, 0], [0, 0, 0, 1]])
    return ShadowFrame(view, proj, to_map @ view, 2.0 * half / map_px, map_px)


def penumbra_px(key_spread_rad: float, texel_m: float) -> float:
    """The radius in texels of the shadows' soft edge: a light of RMS angular spread
    ``key_spread_rad`` blurs a shadow :data:`PENUMBRA_REACH_M` from its caster that far,
    at least one texel and at most :data:`MAX_PENUMBRA_PX`."""
    radius_px = max(1.0, math.tan(key_spread_rad) * PENUMBRA_REACH_M / max(texel_m, 1e-6))
    return float(min(radius_px, MAX_PENUMBRA_PX))


def liquid_transmittance(ior: float, absorption_per_m=(0.0, 0.0, 0.0), scattering_per_m=(0.0, 0.0, 0.0)) -> float:
    """Share of the key light that reaches the liquid's shadow: what refraction at index
    ``ior`` leaves (1 at IOR 1, :data:`WATER_SHADOW_TRANSMITTANCE` from water's index up),
    times what its body lets through where it absorbs or scatters (1/m per RGB channel)."""
    share = 1.0 - (1.0 - WATER_SHADOW_TRANSMITTANCE) * min(1.0, (ior - 1.0) / 0.33)  # 0.33: water's index less one
    if medium.has_medium(absorption_per_m, scattering_per_m):
        share *= medium.shadow_transmittance(absorption_per_m, scattering_per_m)
    return share
