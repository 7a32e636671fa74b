"""A synthetic SimulationRecord made of primitive meshes: a cup tipping toward a bowl, a
slab of liquid in the cup, a falling column and a pool in the bowl.

For tests, benchmarks and demos of the renderer before (or without) a solver run; the
liquid's shape is kinematic, not simulated, but its surfaces are marched on a grid as a
solver's are. It is written exactly as the solver writes
records (docs/dev/CONTRACTS.md), so everything downstream treats it the same way.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pourgen.records import prepare_record_dir, write_json, write_meta, write_volumes_csv
from pourgen.render.meshes import signed_volume_m3

CUP_RADIUS_M, CUP_HEIGHT_M, WALL_M = 0.04, 0.10, 0.005
BOWL_RADIUS_M, BOWL_HEIGHT_M = 0.075, 0.06
POURER_XY_M, POURER_BASE_Z_M = (-0.11, 0.0), 0.10
TARGET_XY_M = (0.06, 0.0)
MAX_TILT_DEG = 110.0


def _open_container(inner_radius_m: float, height_m: float):
    """A watertight open container: a wall and a bottom, base centre at the origin."""
    import trimesh

    outer = inner_radius_m + WALL_M
    profile = np.array([[0.0, 0.0], [outer, 0.0], [outer, height_m], [inner_radius_m, height_m],
                        [inner_radius_m, WALL_M], [0.0, WALL_M]])
    return trimesh.creation.revolve(profile, sections=64)


def _tilt_pose(tilt_deg: float) -> np.ndarray:
    """Pourer body -> world: tipped about the +x point of its lip, toward +x."""
    a = math.radians(tilt_deg)
    rot = np.array([[math.cos(a), 0, math.sin(a), 0], [0, 1, 0, 0], [-math.sin(a), 0, math.cos(a), 0], [0, 0, 0, 1]])
    lip = np.array([CUP_RADIUS_M + WALL_M, 0.0, CUP_HEIGHT_M])
    pivot = np.array([POURER_XY_M[0], POURER_XY_M[1], POURER_BASE_Z_M]) + lip
    to_lip, to_pivot = np.eye(4), np.eye(4)
    to_lip[:3, 3], to_pivot[:3, 3] = -lip, pivot
    return to_pivot @ rot @ to_lip


def _marched(sdf, lo: np.ndarray, hi: np.ndarray, dx_m: float):
    """The closed surface sdf = 0 over the box [lo, hi] (world metres) by marching cubes on
    a grid of spacing ``dx_m``, like a solver's liquid surface (compact triangles)."""
    import trimesh
    from skimage.measure import marching_cubes

    lo, hi = lo - 2 * dx_m, hi + 2 * dx_m
    axes = [np.arange(a, b + dx_m, dx_m) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    field = sdf(grid.reshape(-1, 3)).reshape(grid.shape[:3])
    if field.min() >= 0.0:
        return None
    field = np.pad(field, 1, constant_values=1.0)  # closed at the box faces
    verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(dx_m,) * 3, allow_degenerate=False)
    mesh = trimesh.Trimesh(verts + lo - dx_m, faces, process=True)
    if signed_volume_m3(mesh.vertices, mesh.faces) < 0:
        mesh.invert()
    return mesh


def _cylinder_sdf(points: np.ndarray, centre, radius_m: float, half_height_m: float) -> np.ndarray:
    p = points - np.asarray(centre)
    return np.maximum(np.hypot(p[:, 0], p[:, 1]) - radius_m, np.abs(p[:, 2]) - half_height_m)


def _capsule_sdf(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius_m: float) -> np.ndarray:
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1) - radius_m


def _liquid(tilt_deg: float, progress: float, pose: np.ndarray, dx_m: float):
    """The liquid at one instant, world frame: the slab left in the cup, the falling column
    and the pool in the bowl, each a marching-cubes surface."""
    import trimesh

    parts = []
    left = 1.0 - progress
    if left > 0.02:
        h = 0.06 * left
        centre = np.array([0.0, 0.0, WALL_M + h / 2 + 0.001])
        inverse = np.linalg.inv(pose)
        r = CUP_RADIUS_M - 0.002

        def slab(points):
            body = points @ inverse[:3, :3].T + inverse[:3, 3]
            return _cylinder_sdf(body, centre, r, h / 2)

        corners = np.array([[x, y, z, 1.0] for x in (-r, r) for y in (-r, r) for z in (WALL_M, WALL_M + h + 0.002)])
        world = (corners @ pose.T)[:, :3]
        parts.append(_marched(slab, world.min(axis=0), world.max(axis=0), dx_m))
    if 0.0 < progress < 1.0 and tilt_deg > 45.0:
        lip = (pose @ np.array([CUP_RADIUS_M + WALL_M, 0.0, CUP_HEIGHT_M, 1.0]))[:3]
        bottom = np.array([lip[0] + 0.01, lip[1], 0.02 + 0.03 * progress])
        r = 0.006
        parts.append(_marched(lambda p: _capsule_sdf(p, lip, bottom, r), np.minimum(lip, bottom) - r,
                              np.maximum(lip, bottom) + r, dx_m))
    if progress > 0.02:
        depth = 0.035 * progress
        r = BOWL_RADIUS_M - 0.002
        centre = np.array([TARGET_XY_M[0], TARGET_XY_M[1], WALL_M + depth / 2 + 0.001])
        parts.append(_marched(lambda p: _cylinder_sdf(p, centre, r, depth / 2),
                              centre - [r, r, depth / 2], centre + [r, r, depth / 2], dx_m))
    parts = [m for m in parts if m is not None]
    return trimesh.util.concatenate(parts) if parts else trimesh.Trimesh()


def write_synthetic_simulation(sim_dir: Path, frames: int = 30, fps: float = 30.0,
                               sim_id: str = "synthetic-cup-bowl", dx_m: float = 0.0025) -> Path:
    """Write a complete synthetic SimulationRecord of ``frames`` frames to ``sim_dir``; the
    liquid surfaces are marched on a grid of ``dx_m`` (2.5 mm: about the solver's quick
    preset)."""
    import trimesh

    sim_dir = prepare_record_dir(Path(sim_dir))
    (sim_dir / "containers").mkdir()
    (sim_dir / "liquid").mkdir()
    _open_container(CUP_RADIUS_M, CUP_HEIGHT_M).export(sim_dir / "containers" / "pourer.ply")
    _open_container(BOWL_RADIUS_M, BOWL_HEIGHT_M).export(sim_dir / "containers" / "target.ply")
    target_pose = np.eye(4)
    target_pose[:2, 3] = TARGET_XY_M
    poses = {"pourer": [], "target": []}
    volumes = []
    fill_m3 = math.pi * (CUP_RADIUS_M - 0.002) ** 2 * 0.06
    for k in range(frames):
        s = k / max(frames - 1, 1)
        tilt = MAX_TILT_DEG * min(1.0, 1.25 * s)
        progress = float(np.clip((tilt - 45.0) / (MAX_TILT_DEG - 45.0), 0.0, 1.0))
        pose = _tilt_pose(tilt)
        poses["pourer"].append(pose.tolist())
        poses["target"].append(target_pose.tolist())
        mesh = _liquid(tilt, progress, pose, dx_m)
        if len(mesh.faces):
            mesh.export(sim_dir / "liquid" / f"{k:05d}.ply", vertex_normal=True)  # as the solver writes
        else:
            trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)).export(sim_dir / "liquid" / f"{k:05d}.ply")
        volumes.append((k, k / fps, fill_m3 * (1 - progress), fill_m3 * progress, 0.0, 0.0))
    write_json(sim_dir / "poses.json", poses)
    write_volumes_csv(sim_dir / "volumes.csv", volumes)
    write_meta(sim_dir, {
        "sim_id": sim_id, "variant": {"pourer": "cup", "target": "bowl", "synthetic": True},
        "preset": "synthetic", "fps": fps, "frames": frames, "duration_s": frames / fps,
        "resolution": [0, 0, 0], "units": {}, "pourer_inner_radius_m": CUP_RADIUS_M,
        "pourer_inner_height_m": CUP_HEIGHT_M - WALL_M, "pourer_fill_height_m": 0.06,
        "wall_time_s": 0.0, "mass_drift": 0.0, "containers": ["pourer", "target"], "seed": 0,
    })
    return sim_dir
