"""The parcels' part of the liquid surface: drops, and streams joined as tubes.

Each parcel (:mod:`pourgen.sim.parcels`) knows the parcel born before it in its stream
(``prev``). Two consecutive parcels in flight are one unbroken stream until the thread
between them pinches off: its fastest-growing Rayleigh-Plateau (varicose) mode grows at

    omega_max(r) = sqrt(sigma / (rho r^3)) / (sqrt(8) + 6 Oh),  Oh = mu / sqrt(rho sigma r)

(with the viscous correction, Eggers & Villermaux 2008), and the thread breaks once it
has grown ln(r / delta_0) = :data:`BREAKUP_GROWTHS` e-foldings from the disturbance to the
radius (7: disturbances a thousandth of the radius, what laboratory jets show). The
thread's radius comes from continuity: the volume the segment carries over its length,
r = sqrt(V / (pi L)). The solver sums the growth step by step as the thread thins
(``growth``, :func:`pourgen.sim.parcels.pull_threads`); a segment is drawn while its
growth is under BREAKUP_GROWTHS. At a constant radius that is the breakup time
t_b(r) = BREAKUP_GROWTHS / omega_max(r): a water thread 6 mm across holds for about
0.38 s (the 0.4-0.6 s measured for 6-8 mm streams), one 2 mm across for 0.07 s. Without
surface tension a thread does not break up and stays joined.

Volume: a parcel in a stream gives its volume to its segments in equal shares (an end of
a stream keeps a share as a drop at its end, so a two-parcel stream is two half drops
and a tube); a parcel in no stream is a drop of its volume. Each segment is a cylinder
holding its share, with a ball of the larger neighbouring radius at each joint so the
tube has no cracks (the balls lie inside the cylinders but for the bends). Parts overlap:
the liquid is their union, which is what the label passes and the voxel fills take
(winding numbers).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

#: e-foldings of the Rayleigh-Plateau mode from the disturbance to pinch-off
BREAKUP_GROWTHS = 7.0
_SECTIONS = 8
#: a ball of unit radius's volume, and a cylinder's radius scale, for polygons holding
#: the volume of the round shapes they stand for
_BALL = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
_BALL = trimesh.Trimesh(_BALL.vertices * (4.0 * math.pi / 3.0 / _BALL.volume) ** (1.0 / 3.0), _BALL.faces)
_ROUND = math.sqrt(math.pi / (0.5 * _SECTIONS * math.sin(2.0 * math.pi / _SECTIONS)))


def breakup_time_s(radius_m, density_kg_m3: float, surface_tension_n_m: float,
                   viscosity_m2_s: float) -> np.ndarray:
    """Rayleigh-Plateau breakup time (s) of a thread of ``radius_m`` (inf without surface
    tension)."""
    r = np.asarray(radius_m, dtype=np.float64)
    if surface_tension_n_m <= 0.0:
        return np.full(r.shape, np.inf)
    rho, sigma = density_kg_m3, surface_tension_n_m
    oh = viscosity_m2_s * np.sqrt(rho / (sigma * r))
    omega = np.sqrt(sigma / (rho * r**3)) / (math.sqrt(8.0) + 6.0 * oh)
    return BREAKUP_GROWTHS / omega


def stream_segments(parcels: dict) -> np.ndarray:
    """(S, 2) slot pairs (younger, older) of consecutive parcels still one stream (the
    younger's thread grown under BREAKUP_GROWTHS)."""
    ids = np.asarray(parcels["id"])
    if len(ids) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    slot = {int(p): s for s, p in enumerate(ids)}
    pairs = [(s, slot[int(q)]) for s, q in enumerate(parcels["prev"]) if int(q) in slot]
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.asarray(pairs, dtype=np.int64)
    pos = parcels["position_m"]
    length = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    keep = (length > 0) & (np.asarray(parcels["growth"])[pairs[:, 0]] < BREAKUP_GROWTHS)
    return pairs[keep]


def parcel_mesh(parcels: dict) -> trimesh.Trimesh:
    """The parcels as drops and stream tubes, world metres (no faces when none fly)."""
    liquid = np.asarray(parcels["volume_m3"]) > 0  # (a deficit parcel carries no liquid)
    parcels = {k: np.asarray(v)[liquid] for k, v in parcels.items()}
    pos = np.asarray(parcels["position_m"], dtype=np.float64)
    vol = np.asarray(parcels["volume_m3"], dtype=np.float64)
    n = len(pos)
    if n == 0:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    seg = stream_segments(parcels)
    degree = np.bincount(seg.reshape(-1), minlength=n) if len(seg) else np.zeros(n, dtype=np.int64)
    # shares: a stream's end keeps one for its drop, a lone parcel is all drop
    shares = np.where(degree == 1, 2, np.maximum(degree, 1))
    share = vol / shares
    parts = []
    joint = np.zeros(n)
    for a, b in seg:
        v = share[a] + share[b]
        length = float(np.linalg.norm(pos[a] - pos[b]))
        r = math.sqrt(v / (math.pi * length))
        joint[a] = max(joint[a], r)
        joint[b] = max(joint[b], r)
        parts.append(trimesh.creation.cylinder(radius=r * _ROUND, segment=np.stack([pos[b], pos[a]]),
                                               sections=_SECTIONS))
    for p in range(n):
        if degree[p] == 0 or degree[p] == 1:  # a drop (of its share at a stream's end)
            r = (3.0 * share[p] / (4.0 * math.pi)) ** (1.0 / 3.0)
            r = max(r, joint[p])
        else:
            r = joint[p]
        parts.append(trimesh.Trimesh(_BALL.vertices * r + pos[p], _BALL.faces, process=False))
    return trimesh.util.concatenate(parts)
