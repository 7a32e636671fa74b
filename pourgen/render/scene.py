"""Scene assembly from a SimulationRecord: containers, per-frame poses and liquid meshes,
the look-at point and the backdrop distance of a sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pourgen.records import VISIBLE_POURER, VISIBLE_TARGET, RecordError, SimulationRecord
from pourgen.render.meshes import MeshData, load_ply

CONTAINER_CLASSES = {"pourer": VISIBLE_POURER, "target": VISIBLE_TARGET}
BACKDROP_MARGIN_M = 0.25


class SimulationScene:
    """A SimulationRecord opened for rendering (read only: nothing is ever written to it)."""

    def __init__(self, sim_dir: Path):
        self.record = SimulationRecord.open(Path(sim_dir))
        names = list(self.record.meta["containers"])
        unknown = [n for n in names if n not in CONTAINER_CLASSES]
        if unknown:
            raise RecordError(f"simulation record {self.record.path}: containers {unknown} are not "
                              f"among {tuple(CONTAINER_CLASSES)}")
        self.containers: dict[str, MeshData] = {n: load_ply(self.record.container_path(n), closed=False)
                                                for n in names}
        raw = self.record.poses()
        self.poses: dict[str, np.ndarray] = {}
        for n in names:
            poses = np.asarray(raw[n], dtype=np.float64)
            if poses.shape != (self.record.frames, 4, 4):
                raise RecordError(f"simulation record {self.record.path}: poses of {n!r} have shape "
                                  f"{poses.shape}, expected ({self.record.frames}, 4, 4)")
            self.poses[n] = poses

    @property
    def sim_id(self) -> str:
        return self.record.sim_id

    @property
    def frames(self) -> int:
        return self.record.frames

    @property
    def fps(self) -> float:
        return self.record.fps

    def frame_poses(self, frame: int) -> dict[str, np.ndarray]:
        return {n: p[frame] for n, p in self.poses.items()}

    def liquid(self, frame: int) -> MeshData:
        """The world-frame liquid surface of ``frame`` (may be empty)."""
        return load_ply(self.record.liquid_path(frame), closed=True)

    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (min, max) corners of all containers over all frames."""
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for n, mesh in self.containers.items():
            if mesh.empty:
                continue
            a, b = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
            corners = np.array([[x, y, z, 1.0] for x in (a[0], b[0]) for y in (a[1], b[1]) for z in (a[2], b[2])])
            world = np.einsum("fij,cj->fci", self.poses[n], corners)[..., :3].reshape(-1, 3)
            lo, hi = np.minimum(lo, world.min(axis=0)), np.maximum(hi, world.max(axis=0))
        if not np.isfinite(lo).all():
            return np.zeros(3), np.zeros(3)
        return lo, hi

    def look_at_m(self) -> np.ndarray:
        """The point the camera looks at: the centre of the containers' bounds over the pour."""
        lo, hi = self.bounds_m()
        return (lo + hi) / 2.0

    def backdrop_distance_m(self, camera_distance_m: float) -> float:
        """Distance from the camera of the backdrop plane, behind everything in the scene."""
        lo, hi = self.bounds_m()
        return camera_distance_m + float(np.linalg.norm(hi - lo)) / 2.0 + BACKDROP_MARGIN_M
