"""Mesh files read as data: trimesh parses the bytes of one file; nothing is fetched.

``trimesh.load`` given a path string does more than parse: a string that is not a file
may be fetched as a URL or parsed as JSON, and the files a mesh names (glTF buffers,
OBJ materials, a PLY's texture) are read relative to it, anywhere on the machine in
trimesh 4. User meshes and simulation records come from elsewhere, so
:func:`load_mesh` reads a plain file's bytes itself, names the format from the
suffix, and serves what the mesh names from the mesh's own folder only (symlinks that
leave it, absolute paths and URLs refused). Imports trimesh (the ``sim`` and ``render``
extras) when called.
"""

from __future__ import annotations

import io
import urllib.parse
from pathlib import Path
from typing import Any

from pourgen.errors import UserError

#: the mesh files a container may be given as (trimesh reads them all)
MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl")


def _folder_files(folder: Path) -> Any:
    """A trimesh resolver that reads the files a mesh names from ``folder`` only."""
    import trimesh.resolvers

    from pourgen.records import inside

    class FolderFiles(trimesh.resolvers.Resolver):
        def __init__(self) -> None:
            self.folder = folder

        def get(self, name: str) -> bytes:
            if "://" in name:
                raise UserError(f"refusing {name!r}: a mesh's files are read from its folder, never fetched")
            return inside(self.folder, urllib.parse.unquote(name.strip()), "file named by a mesh").read_bytes()

        def keys(self) -> list[str]:
            return sorted(p.name for p in self.folder.iterdir() if p.is_file())

        def write(self, name: str, data: Any) -> None:
            raise PermissionError(f"{name}: mesh files are only read")

        def namespaced(self, namespace: str) -> Any:
            return _folder_files(inside(self.folder, namespace, "folder named by a mesh"))

    return FolderFiles()


def load_mesh(path: Path, file_type: str | None = None, **kwargs: Any) -> Any:
    """``trimesh.load`` of the plain file ``path`` (its type: ``file_type`` or the
    suffix), keyword arguments passed on; a UserError when it is not a file. Parse
    errors are trimesh's own (callers word them)."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise UserError(f"mesh file {path} does not exist (or is not a file)")
    data = path.read_bytes()
    kind = (file_type or path.suffix.lstrip(".")).lower()
    return trimesh.load(io.BytesIO(data), file_type=kind, resolver=_folder_files(path.parent), **kwargs)


def file_sha256(path: Path) -> str:
    """The hex SHA-256 of the file's bytes: names a user's mesh in a record, so that a
    file changed in place is not taken for the one simulated."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
