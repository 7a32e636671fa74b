"""Mesh loading: the direct PLY reader against trimesh, closedness, orientation."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pourgen.records import RecordError
from pourgen.render.meshes import is_closed, load_ply, signed_volume_m3


@pytest.mark.parametrize("normals", [True, False])
def test_binary_ply_reads_like_trimesh(tmp_path, normals):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    path = tmp_path / "s.ply"
    mesh.export(path, vertex_normal=normals)
    ours = load_ply(path, closed=True)
    np.testing.assert_allclose(ours.vertices, mesh.vertices, atol=1e-7)
    np.testing.assert_array_equal(ours.faces, mesh.faces)
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    np.testing.assert_allclose(ours.normals, radial, atol=0.02)  # read, or area-weighted
    assert ours.closed


def test_ascii_ply_and_empty_ply(tmp_path):
    mesh = trimesh.creation.box((0.1, 0.2, 0.3))
    (tmp_path / "a.ply").write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="ascii"))
    ascii_mesh = load_ply(tmp_path / "a.ply", closed=True)
    assert len(ascii_mesh.faces) == 12 and ascii_mesh.closed
    assert abs(signed_volume_m3(ascii_mesh.vertices, ascii_mesh.faces) - 0.006) < 1e-9
    trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)).export(tmp_path / "e.ply")
    assert load_ply(tmp_path / "e.ply", closed=True).empty


def test_inward_mesh_is_turned_outward_and_open_mesh_is_not_closed(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    mesh.invert()
    mesh.export(tmp_path / "in.ply")
    loaded = load_ply(tmp_path / "in.ply", closed=True)
    assert signed_volume_m3(loaded.vertices, loaded.faces) > 0
    centre_out = np.einsum("ij,ij->i", loaded.normals, loaded.vertices)
    assert (centre_out > 0).all()  # normals point outwards
    assert not is_closed(np.asarray(mesh.faces[1:], np.uint32), len(mesh.vertices))


def test_corrupt_ply_is_a_record_error(tmp_path):
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n")
    with pytest.raises(RecordError):
        load_ply(tmp_path / "bad.ply", closed=True)
