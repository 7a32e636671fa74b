"""A synthetic SimulationRecord made of primitive meshes: a cup tipping toward a bowl, a
slab of liquid in the cup, a falling column and a pool in the bowl.

For tests, benchmarks and demos of the renderer before (or without) a solver run; the
liquid's shape is kinematic, not simulated. It is written exactly as the solver writes
records (docs/dev/CONTRACTS.md), so everything downstream treats it the same way.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pourgen.records import prepare_record_dir, write_json, write_meta, write_volumes_csv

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


def _liquid(tilt_deg: float, progress: float, pose: np.ndarray):
    """The liquid at one instant: the slab left in the cup, the column, the pool (world frame)."""
    import trimesh

    parts = []
    left = 1.0 - progress
    if left > 0.02:
        slab = trimesh.creation.cylinder(CUP_RADIUS_M - 0.002, 0.06 * left, sections=48)
        slab.apply_translation([0, 0, WALL_M + 0.03 * left + 0.001])
        slab.apply_transform(pose)
        parts.append(slab)
    if 0.0 < progress < 1.0 and tilt_deg > 45.0:
        lip = (pose @ np.array([CUP_RADIUS_M + WALL_M, 0.0, CUP_HEIGHT_M, 1.0]))[:3]
        bottom = np.array([lip[0] + 0.01, lip[1], 0.02 + 0.03 * progress])
        column = trimesh.creation.cylinder(0.006, segment=np.array([lip, bottom]), sections=24)
        parts.append(column)
    if progress > 0.02:
        depth = 0.035 * progress
        pool = trimesh.creation.cylinder(BOWL_RADIUS_M - 0.002, depth, sections=64)
        pool.apply_translation([TARGET_XY_M[0], TARGET_XY_M[1], WALL_M + depth / 2 + 0.001])
        parts.append(pool)
    return trimesh.util.concatenate(parts) if parts else trimesh.Trimesh()


def write_synthetic_simulation(sim_dir: Path, frames: int = 30, fps: float = 30.0,
                               sim_id: str = "synthetic-cup-bowl") -> Path:
    """Write a complete synthetic SimulationRecord of ``frames`` frames to ``sim_dir``."""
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
        mesh = _liquid(tilt, progress, pose)
        if len(mesh.faces):
            mesh.export(sim_dir / "liquid" / f"{k:05d}.ply")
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
