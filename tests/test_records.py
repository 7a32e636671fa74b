"""Records: atomic completion markers, round trips, clear errors for partial or corrupt ones."""

from __future__ import annotations

import json

import pytest

from pourgen.records import (
    DatasetIndex,
    RecordError,
    RenderRecord,
    SimulationRecord,
    atomic_write_text,
    is_complete,
    prepare_record_dir,
    read_meta,
    write_meta,
    write_volumes_csv,
)


def make_sim(path, frames=3):
    prepare_record_dir(path)
    (path / "liquid").mkdir()
    (path / "containers").mkdir()
    for k in range(frames):
        (path / "liquid" / f"{k:05d}.ply").write_text("ply\n")
    (path / "containers" / "pourer.ply").write_text("ply\n")
    eye = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
    atomic_write_text(path / "poses.json", json.dumps({"pourer": [eye] * frames}))
    write_volumes_csv(path / "volumes.csv", [(k, k / 30, 1e-4, 0.0, 0.0, 0.0) for k in range(frames)])
    write_meta(path, {"sim_id": path.name, "fps": 30, "frames": frames, "containers": ["pourer"]})


def test_simulation_record_round_trip(tmp_path):
    path = tmp_path / "cup-bowl-f60-slow"
    make_sim(path)
    record = SimulationRecord.open(path)
    assert record.sim_id == "cup-bowl-f60-slow" and record.frames == 3 and record.fps == 30
    assert record.meta["version"]
    assert len(record.poses()["pourer"]) == 3
    volumes = record.volumes()
    assert volumes[2]["frame"] == 2 and volumes[2]["pourer_m3"] == pytest.approx(1e-4)
    assert record.liquid_path(1).name == "00001.ply"


def test_meta_is_the_completion_marker(tmp_path):
    path = tmp_path / "rec"
    path.mkdir()
    assert not is_complete(path)
    with pytest.raises(RecordError, match="incomplete record"):
        read_meta(path)
    write_meta(path, {"a": 1})
    assert is_complete(path) and read_meta(path)["a"] == 1
    assert not list(path.glob(".*.tmp")), "no temporary files left behind"


def test_corrupt_and_partial_records_are_refused(tmp_path):
    path = tmp_path / "sim"
    make_sim(path)
    (path / "meta.json").write_text("{not json")
    assert not is_complete(path)
    with pytest.raises(RecordError, match="corrupt JSON"):
        read_meta(path)
    make_sim(tmp_path / "sim2")
    (tmp_path / "sim2" / "poses.json").unlink()
    with pytest.raises(RecordError, match="missing poses.json"):
        SimulationRecord.open(tmp_path / "sim2")
    make_sim(tmp_path / "sim3")
    (tmp_path / "sim3" / "liquid" / "00002.ply").unlink()
    with pytest.raises(RecordError, match="missing liquid/00002.ply"):
        SimulationRecord.open(tmp_path / "sim3").liquid_path(2)
    with pytest.raises(RecordError, match="no record"):
        SimulationRecord.open(tmp_path / "absent")


def test_prepare_replaces_incomplete_but_never_complete(tmp_path):
    path = tmp_path / "r"
    path.mkdir()
    (path / "half.png").write_bytes(b"x")
    prepare_record_dir(path)
    assert list(path.iterdir()) == []
    write_meta(path, {"x": 1})
    with pytest.raises(RecordError, match="refusing to overwrite"):
        prepare_record_dir(path)


def test_render_record_and_index(tmp_path):
    rec = tmp_path / "renders" / "r1"
    rec.mkdir(parents=True)
    write_meta(rec, {"render_id": "r1", "sim_id": "s", "frames": 2, "width": 4, "height": 3})
    record = RenderRecord.open(rec)
    assert record.frame_path("labels", 1).as_posix().endswith("labels/00001.png")
    index = DatasetIndex(tmp_path)
    assert len(index) == 0
    index.append({"render_id": "r2", "sim_id": "s", "frames": 2, "path": "renders/r2"})
    index.append({"render_id": "r1", "sim_id": "s", "frames": 2, "path": "renders/r1"})
    index.append({"render_id": "r1", "sim_id": "s", "frames": 2, "path": "renders/r1"})
    assert [e["render_id"] for e in index] == ["r2", "r1"], "no duplicates"
    index.finalize()
    assert [e["render_id"] for e in index] == ["r1", "r2"], "finalize sorts"
    first = index.path.read_bytes()
    with open(index.path, "ab") as f:
        f.write(b'{"render_id": "r9", "sim')  # a line torn by a crash
    assert len(index) == 2, "a torn final line is ignored"
    index.append({"render_id": "r3", "sim_id": "s", "frames": 2, "path": "renders/r3"})
    assert index.path.read_bytes().startswith(first) and len(index) == 3
    with pytest.raises(ValueError):
        index.append({"render_id": "r3"})
    (tmp_path / "index.jsonl").write_text('{"render_id": "r1"}\n')
    with pytest.raises(RecordError, match="line 1: lacks"):
        index.entries()


def test_meta_bytes_are_deterministic(tmp_path):
    write_meta(tmp_path / "a", {"b": 1, "a": [1.5, 2]})
    write_meta(tmp_path / "b", {"a": [1.5, 2], "b": 1})
    assert (tmp_path / "a" / "meta.json").read_bytes() == (tmp_path / "b" / "meta.json").read_bytes()
