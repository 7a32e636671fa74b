"""records.ply: the one PLY reader and writer of records, against trimesh's own."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pourgen.records import RecordError
from pourgen.records.ply import (
    PARCEL_PROPERTIES,
    mesh_ply_bytes,
    parcels_ply_bytes,
    read_mesh_ply,
    read_parcels_ply,
    write_mesh_ply,
    write_parcels_ply,
)


def test_a_written_mesh_reads_back_as_trimesh_reads_it(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    path = tmp_path / "m.ply"
    write_mesh_ply(path, mesh)
    assert path.read_bytes() == mesh_ply_bytes(mesh) == trimesh.exchange.ply.export_ply(
        mesh, encoding="binary", vertex_normal=True), "trimesh's bytes, unchanged"
    ours = read_mesh_ply(path)
    theirs = trimesh.load(path, process=False)
    np.testing.assert_array_equal(ours.vertices, np.asarray(theirs.vertices, np.float32))
    np.testing.assert_array_equal(ours.faces, theirs.faces)
    np.testing.assert_allclose(ours.normals, mesh.vertex_normals, atol=1e-6)


def test_an_empty_mesh_has_no_normals_and_reads_back_empty(tmp_path):
    path = tmp_path / "e.ply"
    write_mesh_ply(path, trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)))
    assert b"element face 0" in path.read_bytes() and b"nx" not in path.read_bytes()
    assert len(read_mesh_ply(path).faces) == 0


def test_other_plys_go_through_trimesh_and_bad_ones_are_record_errors(tmp_path):
    box = trimesh.creation.box((0.1, 0.2, 0.3))
    (tmp_path / "a.ply").write_bytes(trimesh.exchange.ply.export_ply(box, encoding="ascii"))
    read = read_mesh_ply(tmp_path / "a.ply")
    assert len(read.faces) == 12 and read.normals is None
    data = bytearray(mesh_ply_bytes(box))
    data[-4:] = np.array([99], "<i4").tobytes()  # the last index of the last face
    (tmp_path / "b.ply").write_bytes(bytes(data))
    with pytest.raises(RecordError, match="indexes a missing vertex"):
        read_mesh_ply(tmp_path / "b.ply")
    with pytest.raises(RecordError, match="cannot read mesh"):
        read_mesh_ply(tmp_path / "missing.ply")


def test_parcels_round_trip_and_keep_their_layout(tmp_path):
    rng = np.random.default_rng(3)
    n = 5
    pos, vel = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    mass, ids, prev, age = rng.random(n), np.arange(n), np.arange(n) - 1, rng.random(n)
    growth = 7.0 * rng.random(n)
    path = tmp_path / "p.ply"
    write_parcels_ply(path, pos, vel, mass, ids, prev, age, growth)
    data = path.read_bytes()
    assert data == parcels_ply_bytes(pos, vel, mass, ids, prev, age, growth)
    assert data.startswith(b"ply\nformat binary_little_endian 1.0\ncomment pourgen parcels\nelement vertex 5\n"
                           b"property float x\n")
    back = read_parcels_ply(path)
    assert back.dtype.names == tuple(name for name, _ in PARCEL_PROPERTIES)
    np.testing.assert_allclose(back["vy"], vel[:, 1].astype(np.float32))
    np.testing.assert_array_equal(back["prev"], prev)
    np.testing.assert_allclose(back["growth"], growth.astype(np.float32))
    assert len(read_parcels_ply(_write(tmp_path / "none.ply", parcels_ply_bytes(*[np.zeros((0, 3))] * 2,
                                                                                  *[np.zeros(0)] * 5)))) == 0
    with pytest.raises(RecordError, match="bytes for 5 parcels"):
        read_parcels_ply(_write(tmp_path / "cut.ply", data[:-3]))
    with pytest.raises(RecordError, match="not the parcel properties"):
        read_parcels_ply(_write(tmp_path / "mesh.ply", mesh_ply_bytes(trimesh.creation.box())))


def _write(path, data: bytes):
    path.write_bytes(data)
    return path
