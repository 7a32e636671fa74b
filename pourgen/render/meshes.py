"""Triangle meshes as flat numpy arrays ready for vertex buffers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.records import RecordError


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


_PLY_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8", "uchar": "u1", "uint8": "u1",
              "char": "i1", "int8": "i1", "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
              "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4"}


def _read_simple_ply(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """Vertices, faces and normals of a binary little-endian PLY holding only a vertex
    element of scalar properties and a face element of triangles; None for anything else."""
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        return None
    elements: list[list] = []
    for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and words[1:2] != ["binary_little_endian"]:
            return None
        if words[0] == "element":
            elements.append([words[1], int(words[2]), []])
        elif words[0] == "property" and elements:
            elements[-1][2].append(words[1:])
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, n_vertices, vprops), (_, n_faces, fprops) = elements
    if any(p[0] == "list" or p[0] not in _PLY_TYPES for p in vprops) or len(fprops) != 1 or fprops[0][0] != "list":
        return None
    count_type, index_type = _PLY_TYPES.get(fprops[0][1]), _PLY_TYPES.get(fprops[0][2])
    if count_type is None or index_type is None:
        return None
    vdtype = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in vprops])
    fdtype = np.dtype([("n", count_type), ("i", index_type, (3,))])
    body = end + len(b"end_header\n")
    if len(data) != body + n_vertices * vdtype.itemsize + n_faces * fdtype.itemsize:
        return None  # not all triangles, or trailing data
    vert = np.frombuffer(data, vdtype, n_vertices, body)
    face = np.frombuffer(data, fdtype, n_faces, body + n_vertices * vdtype.itemsize)
    if n_faces and not (face["n"] == 3).all():
        return None
    names = vdtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        return None
    vertices = np.stack([vert["x"], vert["y"], vert["z"]], axis=1)
    normals = np.stack([vert["nx"], vert["ny"], vert["nz"]], axis=1) if {"nx", "ny", "nz"} <= set(names) else None
    return vertices, face["i"], normals


def load_ply(path: Path, closed: bool) -> MeshData:
    """Read a PLY triangle mesh (0 faces allowed); a RecordError if it is not one. Binary
    triangle meshes (what the solver writes) are read directly, anything else by trimesh."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordError(f"cannot read mesh {path}: {exc.strerror or exc}") from None
    simple = _read_simple_ply(data)
    if simple is not None:
        vertices, faces, normals = simple
        if len(faces) and int(faces.max()) >= len(vertices):
            raise RecordError(f"corrupt mesh {path}: a face indexes a missing vertex")
        return mesh_from_arrays(vertices, faces, closed, normals)
    from pourgen.mesh_file import load_mesh

    try:
        mesh = load_mesh(path, "ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise RecordError(f"cannot read mesh {path}: {exc}") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if faces.size == 0:
        return EMPTY_MESH
    return mesh_from_arrays(np.asarray(mesh.vertices), faces, closed)
