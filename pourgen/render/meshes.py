"""Triangle meshes as flat numpy arrays ready for vertex buffers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.records import RecordError


@dataclass(frozen=True)
class MeshData:
    """An indexed triangle mesh: ``vertices`` (N, 3) float32 metres, ``normals`` (N, 3)
    float32 unit vertex normals, ``faces`` (F, 3) uint32 counter-clockwise seen from outside."""

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.faces) == 0

    def interleaved(self) -> bytes:
        """Vertex buffer bytes: position (3 f4) then normal (3 f4) per vertex."""
        return np.hstack([self.vertices, self.normals]).astype("f4").tobytes()

    def index_bytes(self) -> bytes:
        return self.faces.astype("u4").tobytes()


EMPTY_MESH = MeshData(np.zeros((0, 3), "f4"), np.zeros((0, 3), "f4"), np.zeros((0, 3), "u4"))


def signed_volume_m3(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed mesh; negative when its faces wind inwards."""
    a, b, c = (vertices[faces[:, i]].astype(np.float64) for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N, 3) float32."""
    v = vertices.astype(np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    out = np.zeros_like(v)
    for i in range(3):
        for axis in range(3):
            out[:, axis] += np.bincount(faces[:, i], weights=fn[:, axis], minlength=len(v))
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.where(length > 0, length, 1.0)).astype("f4")


def mesh_from_arrays(vertices: np.ndarray, faces: np.ndarray, closed: bool) -> MeshData:
    """A MeshData with vertex normals; a ``closed`` mesh wound inwards is turned outwards."""
    vertices = np.ascontiguousarray(vertices, dtype="f4").reshape(-1, 3)
    faces = np.ascontiguousarray(faces, dtype="u4").reshape(-1, 3)
    if len(faces) == 0:
        return EMPTY_MESH
    if closed and signed_volume_m3(vertices, faces) < 0.0:
        faces = np.ascontiguousarray(faces[:, ::-1])
    return MeshData(vertices, vertex_normals(vertices, faces), faces)


def load_ply(path: Path, closed: bool) -> MeshData:
    """Read a PLY triangle mesh (0 faces allowed); a RecordError if it is not one."""
    import trimesh

    path = Path(path)
    try:
        mesh = trimesh.load(path, file_type="ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise RecordError(f"cannot read mesh {path}: {exc}") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if faces.size == 0:
        return EMPTY_MESH
    return mesh_from_arrays(np.asarray(mesh.vertices), faces, closed)
