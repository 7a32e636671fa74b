"""Datasets from elsewhere are read inside their folder only: an index entry, a record
file, a simulation folder or a ``sim_path`` that leads out (``..``, an absolute path, a
symlink) is refused in one line, exit code 2, by the real CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pourgen.records import (
    DATASET_NAME,
    DatasetIndex,
    RecordError,
    RenderRecord,
    SimulationRecord,
    inside,
    write_json,
    write_meta,
)

ROOT = Path(__file__).resolve().parents[1]


def _write_png(path: Path, image: np.ndarray) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, image)


def _render_record(folder: Path, render_id: str, frames: int = 2) -> Path:
    """A complete RenderRecord of ``frames`` 8 x 6 frames, liquid in a corner."""
    labels = np.zeros((6, 8, 4), np.uint8)
    labels[:2, :2] = (0, 0, 255, 3)
    for k in range(frames):
        _write_png(folder / "rgb" / f"{k:05d}.png", np.full((6, 8, 3), 40 * k, np.uint8))
        _write_png(folder / "labels" / f"{k:05d}.png", labels)
    write_meta(folder, {"render_id": render_id, "sim_id": "s", "frames": frames, "width": 8, "height": 6,
                        "sim_path": "../../sims/s"})
    return folder


def _dataset(folder: Path, paths: dict[str, str]) -> Path:
    """A dataset folder whose index lists ``paths`` (render id -> path as written)."""
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / DATASET_NAME, {"config": {"name": "shared"}})
    index = DatasetIndex(folder)
    for rid, path in paths.items():
        index.append({"render_id": rid, "sim_id": "s", "frames": 2, "path": path, "negative": False})
    return folder


def _pourgen(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pourgen", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


def _refused(run: subprocess.CompletedProcess, *words: str) -> None:
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, run.stderr + run.stdout
    assert len(lines) == 1 and lines[0].startswith("pourgen: error: refusing"), run.stderr
    assert all(w in lines[0] for w in words), lines[0]


@pytest.fixture
def elsewhere(tmp_path) -> Path:
    """A complete record outside any dataset: what a hostile index points at."""
    return _render_record(tmp_path / "private" / "r9", "r9")


def _leaving_datasets(tmp_path: Path, elsewhere: Path) -> dict[str, Path]:
    inside = {"r0": "renders/r0", "r1": "renders/r1"}
    out = {}
    for kind, path in (("dotdot", "../private/r9"), ("absolute", str(elsewhere)),
                       ("symlink", "renders/r9")):
        ds = _dataset(tmp_path / kind, {**inside, "r9": path})
        for rid in inside:
            _render_record(ds / "renders" / rid, rid)
        if kind == "symlink":
            (ds / "renders" / "r9").symlink_to(elsewhere, target_is_directory=True)
        out[kind] = ds
    return out


def test_stats_reads_a_dataset_whose_paths_stay_inside(tmp_path):
    ds = _dataset(tmp_path / "ds", {"r0": "renders/r0", "r1": "renders/./r1"})
    _render_record(ds / "renders" / "r0", "r0")
    _render_record(ds / "renders" / "r1", "r1")
    (ds / "renders" / "link").symlink_to("r1")  # a symlink that stays inside is followed
    DatasetIndex(ds).append({"render_id": "r2", "sim_id": "s", "frames": 2, "path": "renders/link"})
    run = _pourgen("dataset", "stats", str(ds))
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["sequences"] == 3


def test_stats_and_train_refuse_an_index_that_points_outside(tmp_path, elsewhere):
    for kind, ds in _leaving_datasets(tmp_path, elsewhere).items():
        words = ("index.jsonl line 3", "path") + (("absolute",) if kind == "absolute" else ("leads outside",))
        _refused(_pourgen("dataset", "stats", str(ds)), *words)
        _refused(_pourgen("train", "--dataset", str(ds), "--model", "cnn", "--task", "detection",
                          "-o", str(tmp_path / f"run-{kind}")), *words)
        assert not (tmp_path / f"run-{kind}").exists()


def test_a_frame_symlinked_out_of_its_record_is_refused(tmp_path, elsewhere):
    ds = _dataset(tmp_path / "ds", {"r0": "renders/r0", "r1": "renders/r1"})
    _render_record(ds / "renders" / "r0", "r0")
    _render_record(ds / "renders" / "r1", "r1")
    frame = ds / "renders" / "r1" / "labels" / "00001.png"
    frame.unlink()
    frame.symlink_to(elsewhere / "labels" / "00001.png")
    _refused(_pourgen("dataset", "stats", str(ds)), "record file", "labels/00001.png", "leads outside")
    from train.data import read_labels, read_sequences

    seq = read_sequences(ds)[1]
    with pytest.raises(RecordError, match="labels/00001.png.*leads outside"):
        read_labels(seq, 1, (8, 6))
    assert read_labels(seq, 0, (8, 6)).shape == (6, 8, 4)


def test_paths_are_resolved_as_the_system_opens_them(tmp_path):
    root = tmp_path / "ds"
    (root / "renders" / "r1").mkdir(parents=True)
    (tmp_path / "out" / "deep").mkdir(parents=True)
    (tmp_path / "out" / "r1").mkdir()
    (root / "renders" / "link").symlink_to(tmp_path / "out" / "deep")
    assert inside(root, "renders/./r1", "path") == root / "renders" / "r1"
    assert inside(root, "renders/../renders/r1", "path") == root / "renders/../renders/r1"
    with pytest.raises(RecordError, match="leads outside"):  # link/.. is out/, not renders/
        inside(root, "renders/link/../r1", "path")
    with pytest.raises(RecordError, match="leads outside"):
        inside(root, "renders/link", "path")


def test_preview_copies_no_clip_from_outside_its_record(tmp_path, elsewhere):
    secret = tmp_path / "private" / "notes.txt"
    secret.write_text("not for sharing")
    record = _render_record(tmp_path / "ds" / "renders" / "r0", "r0")
    (record / "preview.mp4").symlink_to(secret)
    out = tmp_path / "look.mp4"
    _refused(_pourgen("preview", str(record), "-o", str(out)), "preview.mp4", "leads outside")
    assert not out.exists()


def test_ids_that_are_not_plain_names_are_refused(tmp_path):
    ds = _dataset(tmp_path / "ds", {"../../escape": "renders/r0"})  # (a render id names cache files)
    with pytest.raises(RecordError, match="line 1: render_id '../../escape': not a plain file name"):
        DatasetIndex(ds).entries()


def _sim_record(folder: Path, containers=("pourer",)) -> Path:
    (folder / "liquid").mkdir(parents=True)
    (folder / "containers").mkdir()
    (folder / "liquid" / "00000.ply").write_text("ply\n")
    eye = np.eye(4).tolist()
    write_json(folder / "poses.json", {name: [eye] for name in containers})
    (folder / "volumes.csv").write_text("frame,t_s,pourer_m3,target_m3,flight_m3,spilled_m3\n0,0,0,0,0,0\n")
    write_meta(folder, {"sim_id": folder.name, "fps": 30, "frames": 1, "containers": list(containers)})
    return folder


def test_simulation_records_keep_their_files_and_containers_inside(tmp_path):
    rec = _sim_record(tmp_path / "sims" / "s")
    (tmp_path / "elsewhere.json").write_text("{}")
    (rec / "poses.json").unlink()
    (rec / "poses.json").symlink_to(tmp_path / "elsewhere.json")
    with pytest.raises(RecordError, match="poses.json.*leads outside"):
        SimulationRecord.open(rec)
    bad = _sim_record(tmp_path / "sims" / "t", containers=("../../../x",))
    with pytest.raises(RecordError, match="container name .*not a plain file name"):
        SimulationRecord.open(bad)


def test_sim_from_refuses_a_simulation_folder_symlinked_out(tmp_path):
    from pourgen.pipeline.plan import sims_from_dataset

    other = tmp_path / "other"
    _sim_record(other / "sims" / "a")
    write_json(other / DATASET_NAME, {"config": {}})
    assert [s.sim_id for s in sims_from_dataset(other)] == ["a"]
    _sim_record(tmp_path / "private" / "b")
    os.symlink(tmp_path / "private" / "b", other / "sims" / "b")
    with pytest.raises(RecordError, match="simulation folder 'sims/b'.*leads outside"):
        sims_from_dataset(other)


def test_sim_path_is_followed_only_into_the_named_datasets(tmp_path):
    ds = tmp_path / "ds"
    _sim_record(ds / "sims" / "s")
    record = RenderRecord.open(_render_record(ds / "renders" / "r0", "r0"))
    assert record.sim_dir([ds]).resolve() == (ds / "sims" / "s").resolve()
    other = tmp_path / "other"
    _sim_record(other / "sims" / "s")
    meta = {**record.meta, "sim_path": "../../../other/sims/s"}
    write_meta(record.path, meta)
    moved = RenderRecord.open(record.path)
    assert moved.sim_dir([ds, other]).resolve() == (other / "sims" / "s").resolve()  # [sim] from = other
    with pytest.raises(RecordError, match="refusing sim_path '../../../other/sims/s'.*leads outside"):
        moved.sim_dir([ds])


def _gltf_cup(folder: Path, buffers: str = "") -> Path:
    """The built-in cup as a .gltf with its buffers in separate files, moved to
    ``buffers`` (a folder relative to the mesh, or absolute) and named from there."""
    import trimesh

    from pourgen.geometry import load_container

    mesh = load_container("cup", "pourer").mesh.copy()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # glTF is y-up
    files = mesh.export(file_type="gltf")
    doc = json.loads(files.pop("model.gltf"))
    where = folder / buffers if buffers else folder
    for made in (folder, where):
        made.mkdir(parents=True, exist_ok=True)
    for buf in doc["buffers"]:
        (where / buf["uri"]).write_bytes(files[buf["uri"]])
        buf["uri"] = str(where / buf["uri"]) if Path(buffers).is_absolute() else f"{buffers}{buf['uri']}"
    path = folder / "cup.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_user_meshes_read_the_files_they_name_from_their_own_folder_only(tmp_path):
    from pourgen.errors import UserError
    from pourgen.geometry import load_container

    assert load_container(_gltf_cup(tmp_path / "ok"), "pourer").inner_volume_m3 > 0
    assert load_container(_gltf_cup(tmp_path / "sub", "parts/"), "target").inner_volume_m3 > 0
    for name, buffers in (("dotdot", "../private/"), ("absolute", str(tmp_path / "private") + "/")):
        with pytest.raises(UserError, match="cannot read mesh .*refusing file named by a mesh"):
            load_container(_gltf_cup(tmp_path / name, buffers), "pourer")
    linked = _gltf_cup(tmp_path / "linked", "parts/")
    moved = tmp_path / "private" / "moved"
    (linked.parent / "parts").rename(moved)
    (linked.parent / "parts").symlink_to(moved, target_is_directory=True)
    with pytest.raises(UserError, match="leads outside"):
        load_container(linked, "pourer")
    web = _gltf_cup(tmp_path / "web")
    doc = json.loads(web.read_text())
    doc["buffers"][0]["uri"] = "http://example.invalid/gltf_buffer_0.bin"
    web.write_text(json.dumps(doc))
    with pytest.raises(UserError, match="never fetched"):
        load_container(web, "pourer")


def test_report_follows_sim_path_only_into_the_datasets_it_was_rendered_from(tmp_path):
    other = tmp_path / "other"
    _sim_record(other / "sims" / "s")
    write_json(other / DATASET_NAME, {"config": {}})
    rerender = _dataset(tmp_path / "rerender", {"r0": "renders/r0", "r1": "renders/r1"})
    write_json(rerender / DATASET_NAME, {"config": {"name": "shared"}, "sims_from": str(other)})
    for rid in ("r0", "r1"):
        record = _render_record(rerender / "renders" / rid, rid)
        write_meta(record, {**RenderRecord.open(record).meta, "sim_path": "../../../other/sims/s"})
    run = _pourgen("dataset", "report", str(rerender))
    assert run.returncode == 0, run.stderr
    assert 'id="sim-s"' in (rerender / "report" / "index.html").read_text()

    _sim_record(tmp_path / "private" / "s")  # a simulation no config named
    meta = RenderRecord.open(rerender / "renders" / "r1").meta
    write_meta(rerender / "renders" / "r1", {**meta, "sim_path": "../../../private/s"})
    _refused(_pourgen("dataset", "report", str(rerender)), "sim_path '../../../private/s'", "leads outside")
