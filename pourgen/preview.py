"""A quick look at a simulation: its meshes shaded, frame by frame, in an mp4 (or one PNG sheet).

No GL: each frame is drawn by projecting the triangles through a fixed pinhole camera
and painting them far to near (matplotlib's Agg rasteriser), with two-sided Lambert
shading. The containers are translucent so the liquid inside them shows; the table is
the grey plane z = 0. Meant for checking a simulation before rendering it, not as data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pourgen.errors import UserError
from pourgen.records import SimulationRecord
from pourgen.records.media import Mp4Writer, write_png
from pourgen.records.ply import read_mesh_ply

WIDTH, HEIGHT = 480, 360
FOV_Y_DEG = 40.0
AZIMUTH_DEG, ELEVATION_DEG = 25.0, 18.0  # seen from -y (the pour in profile), a little above
COLOURS = {  # RGBA
    "table": (0.78, 0.78, 0.76, 1.0),
    "target": (0.35, 0.75, 0.35, 0.45),
    "pourer": (0.85, 0.35, 0.30, 0.45),
    "liquid": (0.20, 0.45, 0.95, 0.9),
}
SHEET_FRAMES = 8


class _Camera:
    """A pinhole looking at ``centre`` from azimuth/elevation, far enough to see ``radius``."""

    def __init__(self, centre: np.ndarray, radius: float):
        az, el = np.radians(AZIMUTH_DEG), np.radians(ELEVATION_DEG)
        half = np.radians(FOV_Y_DEG / 2)
        direction = np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
        self.eye = centre + direction * radius / np.sin(half) * 0.8
        forward = centre - self.eye
        self.forward = forward / np.linalg.norm(forward)
        right = np.cross(self.forward, [0.0, 0.0, 1.0])
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self.focal = (HEIGHT / 2) / np.tan(half)
        light = -self.forward + 0.8 * self.up + 0.3 * self.right
        self.light = light / np.linalg.norm(light)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world -> (N, 2) pixels (x right, y down) and (N,) depth along the view."""
        rel = points - self.eye
        z = rel @ self.forward
        zs = np.maximum(z, 1e-6)
        u = WIDTH / 2 + self.focal * (rel @ self.right) / zs
        v = HEIGHT / 2 - self.focal * (rel @ self.up) / zs
        return np.stack([u, v], axis=1), z


def _faces(vertices: np.ndarray, faces: np.ndarray, camera: _Camera, colour, cull: bool):
    """Projected triangles (F, 3, 2), their depths (F,) and shaded RGBA colours (F, 4)."""
    if len(faces) == 0:
        return np.zeros((0, 3, 2)), np.zeros(0), np.zeros((0, 4))
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.where(norm > 0, norm, 1.0)
    centre = tri.mean(axis=1)
    if cull:  # keep faces that face the camera
        keep = np.einsum("ij,ij->i", normal, camera.eye - centre) > 0
        tri, normal, centre = tri[keep], normal[keep], centre[keep]
    xy, depth = camera.project(tri.reshape(-1, 3))
    shade = 0.35 + 0.65 * np.abs(normal @ camera.light)
    rgba = np.tile(np.asarray(colour, dtype=np.float64), (len(tri), 1))
    rgba[:, :3] *= shade[:, None]
    return xy.reshape(-1, 3, 2), depth.reshape(-1, 3).mean(axis=1), rgba


def _load_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float64 vertices and (F, 3) int64 faces of a record's PLY mesh."""
    mesh = read_mesh_ply(path)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


class _FramePainter:
    """Draws one frame of a record to an (H, W, 3) uint8 image."""

    def __init__(self, record: SimulationRecord):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.record = record
        self.poses = record.poses()
        self.containers = {name: _load_ply(record.container_path(name)) for name in record.meta["containers"]}
        lo = np.array(record.meta.get("domain_lo_m", [-0.2, -0.15, 0.0]), dtype=np.float64)
        hi = np.array(record.meta.get("domain_hi_m", [0.15, 0.15, 0.3]), dtype=np.float64)
        self.camera = _Camera(0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo)))
        self.table = (np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0],
                                [lo[0], hi[1], 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
        self.fig = Figure(figsize=(WIDTH / 100, HEIGHT / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0, 0, 1, 1))

    def draw(self, frame: int) -> np.ndarray:
        from matplotlib.collections import PolyCollection

        parts = [_faces(*self.table, self.camera, COLOURS["table"], cull=False)]
        for name, (v, f) in self.containers.items():
            pose = np.asarray(self.poses[name][frame], dtype=np.float64)
            world = v @ pose[:3, :3].T + pose[:3, 3]
            parts.append(_faces(world, f, self.camera, COLOURS.get(name, (0.6, 0.6, 0.6, 0.5)), cull=False))
        v, f = _load_ply(self.record.liquid_path(frame))
        parts.append(_faces(v, f, self.camera, COLOURS["liquid"], cull=True))
        tri = np.concatenate([p[0] for p in parts])
        depth = np.concatenate([p[1] for p in parts])
        rgba = np.concatenate([p[2] for p in parts])
        order = np.argsort(-depth, kind="stable")  # far to near
        self.ax.clear()
        self.ax.set_xlim(0, WIDTH)
        self.ax.set_ylim(HEIGHT, 0)
        self.ax.axis("off")
        self.ax.add_collection(PolyCollection(tri[order], facecolors=rgba[order], edgecolors="none",
                                              antialiased=False))
        t = frame / self.record.fps
        self.ax.text(6, 16, f"{self.record.sim_id}  frame {frame}  t = {t:.2f} s", fontsize=8)
        self.fig.set_facecolor((1.0, 1.0, 1.0))
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()


def preview_simulation(sim_dir: Path, out_file: Path, frame_stride: int = 1) -> Path:
    """Write a shaded preview of the SimulationRecord at ``sim_dir``.

    out_file: ``.mp4`` (every ``frame_stride``-th frame at the record's fps / stride) or
    ``.png`` (a sheet of 8 frames spread over the pour). Returns out_file.
    """
    out_file = Path(out_file)
    suffix = out_file.suffix.lower()
    if suffix not in (".mp4", ".png"):
        raise UserError(f"preview output {out_file}: name a .mp4 video or a .png sheet")
    if frame_stride < 1:
        raise UserError(f"frame stride must be >= 1, got {frame_stride}")
    record = SimulationRecord.open(Path(sim_dir))
    painter = _FramePainter(record)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        picks = np.linspace(0, record.frames - 1, min(SHEET_FRAMES, record.frames)).round().astype(int)
        images = [painter.draw(int(k)) for k in picks]
        while len(images) % 4:
            images.append(np.full_like(images[0], 255))
        rows = [np.concatenate(images[i:i + 4], axis=1) for i in range(0, len(images), 4)]
        write_png(out_file, np.concatenate(rows, axis=0))
        return out_file
    fps = max(record.fps / frame_stride, 1.0)
    with Mp4Writer(out_file, fps) as writer:
        for frame in range(0, record.frames, frame_stride):
            writer.add(painter.draw(frame))
    return out_file
