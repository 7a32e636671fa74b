"""Procedural pourers and targets and user container meshes, in metres, z up.

Imports trimesh and scipy (the ``sim`` extra), never taichi.
"""

from pourgen.geometry.containers import (
    BUILDERS,
    MESH_SUFFIXES,
    ROLES,
    Container,
    load_container,
)

__all__ = ["BUILDERS", "MESH_SUFFIXES", "ROLES", "Container", "load_container"]
