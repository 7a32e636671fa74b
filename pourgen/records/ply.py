"""PLY files of records, read and written in one place.

A SimulationRecord holds two kinds (layout: ``docs/dev/CONTRACTS.md``):

- triangle meshes, ``liquid/NNNNN.ply`` and ``containers/<name>.ply``: binary
  little-endian, float32 positions and (with faces) vertex normals, int32 triangle
  indices, as trimesh exports them (:func:`mesh_ply_bytes`). :func:`read_mesh_ply` reads
  that layout with numpy alone (a frame costs a header parse and two ``frombuffer``), and
  any other PLY (ASCII, other properties) through trimesh;
- point clouds of parcels, ``parcels/NNNNN.ply``: one vertex per parcel with the scalar
  properties of :data:`PARCEL_PROPERTIES` (:func:`parcels_ply_bytes`,
  :func:`read_parcels_ply`).

Readers raise :class:`~pourgen.records.RecordError` for a file that is not what it
should be; writers are atomic (:func:`~pourgen.records.atomic_write_bytes`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.records import RecordError, atomic_write_bytes

_END = b"end_header\n"
#: PLY scalar type names -> numpy little-endian dtypes
_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8", "uchar": "u1", "uint8": "u1",
          "char": "i1", "int8": "i1", "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
          "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4"}


@dataclass(frozen=True)
class _Header:
    """A PLY header: its format word, its elements ``(name, count, properties)`` (each
    property the words after ``property``), and where the body starts."""

    format: str
    elements: list[tuple[str, int, list[list[str]]]]
    body: int


def _header(data: bytes) -> _Header | None:
    """The header of the PLY file ``data``; None when it is not one."""
    end = data.find(_END)
    if not data.startswith(b"ply\n") or end < 0:
        return None
    fmt, elements = "", []
    try:
        for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
            words = line.split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and elements:
                elements[-1][2].append(words[1:])
    except (IndexError, ValueError):
        return None
    return _Header(fmt, elements, end + len(_END))


@dataclass(frozen=True)
class PlyMesh:
    """A triangle mesh as read: ``vertices`` (N, 3), ``faces`` (F, 3) vertex indices,
    ``normals`` (N, 3) when the file holds them, else None."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None


EMPTY_PLY_MESH = PlyMesh(np.zeros((0, 3), "f4"), np.zeros((0, 3), "i4"))


def mesh_ply_bytes(mesh) -> bytes:
    """A trimesh mesh as binary little-endian PLY (float32 positions and, with faces,
    normals; int32 faces); the same mesh gives the same bytes."""
    import trimesh

    return trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=len(mesh.faces) > 0)


def write_mesh_ply(path: Path, mesh) -> None:
    """Write the trimesh ``mesh`` to ``path`` as :func:`mesh_ply_bytes`, atomically."""
    atomic_write_bytes(Path(path), mesh_ply_bytes(mesh))


def _binary_triangles(data: bytes) -> PlyMesh | None:
    """The mesh of a binary little-endian PLY holding only a vertex element of scalar
    properties and a face element of triangles (what :func:`mesh_ply_bytes` writes);
    None for any other layout."""
    head = _header(data)
    if head is None or head.format != "binary_little_endian" or [e[0] for e in head.elements] != ["vertex", "face"]:
        return None
    (_, n_vertices, vprops), (_, n_faces, fprops) = head.elements
    if any(p[0] == "list" or p[0] not in _TYPES for p in vprops) or len(fprops) != 1 or fprops[0][0] != "list":
        return None
    count_type, index_type = _TYPES.get(fprops[0][1]), _TYPES.get(fprops[0][2])
    if count_type is None or index_type is None:
        return None
    vdtype = np.dtype([(p[1], _TYPES[p[0]]) for p in vprops])
    fdtype = np.dtype([("n", count_type), ("i", index_type, (3,))])
    if len(data) != head.body + n_vertices * vdtype.itemsize + n_faces * fdtype.itemsize:
        return None  # not all triangles, or trailing data
    vert = np.frombuffer(data, vdtype, n_vertices, head.body)
    face = np.frombuffer(data, fdtype, n_faces, head.body + n_vertices * vdtype.itemsize)
    names = set(vdtype.names or ())
    if (n_faces and not (face["n"] == 3).all()) or not {"x", "y", "z"} <= names:
        return None
    vertices = np.stack([vert["x"], vert["y"], vert["z"]], axis=1)
    normals = np.stack([vert["nx"], vert["ny"], vert["nz"]], axis=1) if {"nx", "ny", "nz"} <= names else None
    return PlyMesh(vertices, face["i"], normals)


def read_mesh_ply(path: Path) -> PlyMesh:
    """The triangle mesh in the PLY file ``path`` (0 faces allowed); a RecordError when it
    is not one. Binary triangle meshes (what records hold) are read directly, anything else
    by trimesh (:func:`pourgen.mesh_file.load_mesh`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordError(f"cannot read mesh {path}: {exc.strerror or exc}") from None
    mesh = _binary_triangles(data)
    if mesh is None:
        mesh = _trimesh_triangles(path)
    if len(mesh.faces) and int(mesh.faces.max()) >= len(mesh.vertices):
        raise RecordError(f"corrupt mesh {path}: a face indexes a missing vertex")
    return mesh


def _trimesh_triangles(path: Path) -> PlyMesh:
    from pourgen.mesh_file import load_mesh

    try:
        loaded = load_mesh(path, "ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise RecordError(f"cannot read mesh {path}: {exc}") from None
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))))
    if faces.size == 0:  # (an empty PLY loads as an empty scene)
        return EMPTY_PLY_MESH
    return PlyMesh(np.asarray(loaded.vertices), faces)


#: a parcels/NNNNN.ply vertex: world position (m), velocity (m/s), mass (kg), id, the id
#: of the parcel before it in its stream (-1: none), age (s), the e-foldings its thread to
#: that parcel has grown towards breakup (:data:`pourgen.sim.parcel_mesh.BREAKUP_GROWTHS`)
PARCEL_PROPERTIES = (("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("vx", "<f4"), ("vy", "<f4"),
                     ("vz", "<f4"), ("mass", "<f4"), ("id", "<i4"), ("prev", "<i4"), ("age", "<f4"),
                     ("growth", "<f4"))
_PARCEL_TYPE_NAMES = {"<f4": "float", "<i4": "int"}


def parcels_ply_bytes(position_m, velocity_m_s, mass_kg, ids, prev, age_s, growth) -> bytes:
    """A binary little-endian PLY point cloud of parcels (:data:`PARCEL_PROPERTIES`)."""
    n = len(ids)
    rec = np.zeros(n, dtype=list(PARCEL_PROPERTIES))
    pos, vel = np.asarray(position_m).reshape(n, 3), np.asarray(velocity_m_s).reshape(n, 3)
    for a, name in enumerate("xyz"):
        rec[name] = pos[:, a]
        rec["v" + name] = vel[:, a]
    rec["mass"], rec["id"], rec["prev"], rec["age"], rec["growth"] = mass_kg, ids, prev, age_s, growth
    header = ["ply", "format binary_little_endian 1.0", "comment pourgen parcels", f"element vertex {n}"]
    header += [f"property {_PARCEL_TYPE_NAMES[t]} {name}" for name, t in PARCEL_PROPERTIES]
    return ("\n".join(header) + "\n").encode("ascii") + _END + rec.tobytes()


def write_parcels_ply(path: Path, position_m, velocity_m_s, mass_kg, ids, prev, age_s, growth) -> None:
    """Write :func:`parcels_ply_bytes` to ``path``, atomically."""
    atomic_write_bytes(Path(path), parcels_ply_bytes(position_m, velocity_m_s, mass_kg, ids, prev, age_s,
                                                     growth))


def read_parcels_ply(path: Path) -> np.ndarray:
    """A parcels PLY (as :func:`parcels_ply_bytes` writes) as a numpy record array."""
    data = Path(path).read_bytes()
    head = _header(data)
    if head is None:
        raise RecordError(f"corrupt parcels file {path}: not a PLY file")
    want = [[_PARCEL_TYPE_NAMES[t], name] for name, t in PARCEL_PROPERTIES]
    if head.format != "binary_little_endian" or [(e[0], e[2]) for e in head.elements] != [("vertex", want)]:
        raise RecordError(f"corrupt parcels file {path}: not the parcel properties {PARCEL_PROPERTIES}")
    count = head.elements[0][1]
    dtype = np.dtype(list(PARCEL_PROPERTIES))
    if len(data) - head.body != count * dtype.itemsize:
        raise RecordError(f"corrupt parcels file {path}: {len(data) - head.body} bytes for {count} parcels")
    return np.frombuffer(data, dtype=dtype, offset=head.body)
