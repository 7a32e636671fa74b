"""Triangle meshes as flat numpy arrays ready for vertex buffers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.records.ply import read_mesh_ply


@dataclass(frozen=True)
class MeshData:
    """An indexed triangle mesh: ``vertices`` (N, 3) float32 metres, ``normals`` (N, 3)
    float32 unit vertex normals, ``faces`` (F, 3) uint32 counter-clockwise seen from outside.
    ``closed``: watertight and consistently wound (the renderer may then cull faces)."""

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    closed: bool = False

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


def is_closed(faces: np.ndarray, vertex_count: int) -> bool:
    """True when every directed edge has exactly one reverse twin: a watertight mesh with
    consistent winding."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    forward = np.sort(edges[:, 0] * vertex_count + edges[:, 1])
    if (forward[1:] == forward[:-1]).any():
        return False
    return bool(np.array_equal(forward, np.sort(edges[:, 1] * vertex_count + edges[:, 0])))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N, 3) float32."""
    v = vertices.astype(np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    corners = faces.ravel()
    out = np.stack([np.bincount(corners, weights=np.repeat(fn[:, axis], 3), minlength=len(v))
                    for axis in range(3)], axis=1)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.where(length > 0, length, 1.0)).astype("f4")


def mesh_from_arrays(vertices: np.ndarray, faces: np.ndarray, closed: bool,
                     normals: np.ndarray | None = None) -> MeshData:
    """A MeshData, with area-weighted vertex normals unless ``normals`` are given. With
    ``closed``, the mesh is checked for being watertight and, if it is but wound inwards,
    turned outwards (normals too)."""
    vertices = np.ascontiguousarray(vertices, dtype="f4").reshape(-1, 3)
    faces = np.ascontiguousarray(faces, dtype="u4").reshape(-1, 3)
    if len(faces) == 0:
        return EMPTY_MESH
    closed = closed and is_closed(faces, len(vertices))
    flip = closed and signed_volume_m3(vertices, faces) < 0.0
    if flip:
        faces = np.ascontiguousarray(faces[:, ::-1])
    if normals is None:
        normals = vertex_normals(vertices, faces)
    else:
        normals = np.ascontiguousarray(-normals if flip else normals, dtype="f4").reshape(-1, 3)
    return MeshData(vertices, normals, faces, closed)


def load_ply(path: Path, closed: bool) -> MeshData:
    """The PLY triangle mesh at ``path`` (0 faces allowed; :func:`pourgen.records.ply.read_mesh_ply`,
    a RecordError if it is not one) as a MeshData: its normals when it holds them."""
    mesh = read_mesh_ply(path)
    return mesh_from_arrays(mesh.vertices, mesh.faces, closed, mesh.normals)
