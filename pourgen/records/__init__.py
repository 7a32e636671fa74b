"""Records on disk: SimulationRecord, RenderRecord and the dataset index.

This package owns every record file's layout, readers beside writers: here the folders,
``meta.json``, JSON and CSV files and the index; :mod:`pourgen.records.ply` the meshes
and parcels; :mod:`pourgen.records.media` the PNG images and MP4 clips. Stages hand
them arrays and meshes and never lay out bytes themselves.

A record is one folder. Its ``meta.json`` is written last and atomically (temporary
name, fsync, rename): its presence means the record is complete. Readers refuse
incomplete or corrupt records with a :class:`RecordError` naming the folder and the
problem. Layouts are documented in ``docs/dev/CONTRACTS.md``.

Datasets are shared, so every path read from one (an index entry's ``path``, a record's
files, a render's ``sim_path``) is followed only where it stays inside the folder it
belongs to (:func:`inside`): an absolute path, a ``..`` or a symlink that leads out is
refused (docs/security.md).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from pourgen import __version__
from pourgen.errors import UserError, disk_error

META_NAME = "meta.json"
INDEX_NAME = "index.jsonl"
DATASET_NAME = "dataset.json"

# Visible-class values stored in the alpha channel of label PNGs.
VISIBLE_NONE = 0
VISIBLE_POURER = 1
VISIBLE_TARGET = 2
VISIBLE_LIQUID = 3
LABEL_VALUES = {
    "R": "255 where the pourer covers the pixel (amodal: as if alone), else 0",
    "G": "255 where the target covers the pixel (amodal), else 0",
    "B": "255 where the liquid covers the pixel (amodal), else 0; all 0 for negatives",
    "A": {
        str(VISIBLE_NONE): "background",
        str(VISIBLE_POURER): "pourer visible on top",
        str(VISIBLE_TARGET): "target visible on top",
        str(VISIBLE_LIQUID): "liquid visible on top",
    },
}
#: a RenderRecord's image folders, one NNNNN.png a frame in each
FRAME_KINDS = ("rgb", "labels", "depth")
#: what a depth/NNNNN.png pixel holds
DEPTH_DOC = "uint16 millimetres along the camera axis; 0 = no surface (the backdrop is a picture, not a surface)"

# Wall-clock timings in meta.json: the only bytes that differ between two runs of the same
# config and seed (a record is otherwise byte-identical however often it is remade).
TIMING_KEYS = ("wall_time_s",)

VOLUME_COLUMNS = ("frame", "t_s", "pourer_m3", "target_m3", "flight_m3", "spilled_m3")


class RecordError(UserError):
    """A record that is missing, incomplete or corrupt."""


def inside(root: Path, relative: str | Path, what: str) -> Path:
    """``root / relative``, when it lies inside ``root`` once both are resolved (``..``
    and symlinks followed); a RecordError naming ``what`` for an absolute path or one that
    leads out. The path returned is the joined one, as given (not resolved)."""
    _check_inside(os.fspath(root), os.fspath(relative), what, {})
    return Path(root) / relative


def _check_inside(root: str, relative: str, what: str, resolved: dict[str, str]) -> None:
    """:func:`inside` on strings. ``resolved`` holds the real paths of ``root`` and of
    the folders above the paths checked so far: an index of 10,000 lines under a few
    folders costs one ``lstat`` a line, not a walk of every folder of every path."""
    if os.path.isabs(relative):
        raise RecordError(f"refusing {what} {relative!r}: an absolute path (paths in a dataset "
                          f"are relative to its folder {root})")
    if "" not in resolved:
        resolved[""] = os.path.realpath(root)
    real_root = resolved[""]
    if os.pardir in relative.split(os.sep):  # (a symlink before a ".." changes where it leads)
        real = os.path.realpath(os.path.join(real_root, relative))
    else:
        head, tail = os.path.split(os.path.normpath(relative))
        if head not in resolved:
            resolved[head] = os.path.realpath(os.path.join(real_root, head))
        real = resolved[head] if tail == os.curdir else os.path.join(resolved[head], tail)
        if os.path.islink(real):
            real = os.path.realpath(real)
    if real != real_root and not real.startswith(real_root.rstrip(os.sep) + os.sep):
        raise RecordError(f"refusing {what} {relative!r}: it leads outside {real_root} (to {real})")


def plain_name(name: str, what: str) -> str:
    """``name`` when it is one file or folder name (no separator, not ``.`` or ``..``,
    no leading dot), as ids must be: they name files and folders."""
    if not name or name.startswith(".") or any(c in name for c in "/\\\0"):
        raise RecordError(f"refusing {what} {name!r}: not a plain file name")
    return name


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: temp file in the same folder, fsync, rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise disk_error(path, exc) from exc
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def dumps_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, fixed indent) so the same content gives the same bytes."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, dumps_json(obj))


def read_json(path: Path) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise RecordError(f"missing file {path}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordError(f"corrupt JSON in {path}: {exc}") from exc


def comparable_meta(meta: dict[str, Any]) -> dict[str, Any]:
    """``meta`` without its wall-clock timings: equal for two runs of the same job."""
    return {k: v for k, v in meta.items() if k not in TIMING_KEYS}


def write_meta(record_dir: Path, meta: dict[str, Any]) -> Path:
    """Mark ``record_dir`` complete by writing its ``meta.json`` (last, atomically)."""
    full = dict(meta)
    full.setdefault("version", __version__)
    path = Path(record_dir) / META_NAME
    write_json(path, full)
    return path


def is_complete(record_dir: Path) -> bool:
    """True when the record's completion marker exists and parses as a JSON object."""
    path = Path(record_dir) / META_NAME
    if not path.is_file():
        return False
    try:
        return isinstance(json.loads(path.read_text(encoding="utf-8")), dict)
    except (OSError, ValueError):
        return False


def read_meta(record_dir: Path) -> dict[str, Any]:
    """The meta of a complete record; a RecordError for a missing, partial or corrupt one."""
    record_dir = Path(record_dir)
    if not record_dir.is_dir():
        raise RecordError(f"no record at {record_dir}")
    path = record_dir / META_NAME
    if not path.is_file():
        raise RecordError(f"incomplete record {record_dir}: no {META_NAME} (rerun the stage to finish it)")
    meta = read_json(inside(record_dir, META_NAME, "record file"))
    if not isinstance(meta, dict):
        raise RecordError(f"corrupt record {record_dir}: {META_NAME} is not a JSON object")
    return meta


def prepare_record_dir(record_dir: Path) -> Path:
    """Make an empty folder for a record that is about to be written.

    A complete record is never passed here (stages skip those); an incomplete one
    left by an interrupted run is removed so nothing half-written survives.
    """
    record_dir = Path(record_dir)
    if is_complete(record_dir):
        raise RecordError(f"refusing to overwrite complete record {record_dir}")
    if record_dir.exists():
        shutil.rmtree(record_dir)
    try:
        record_dir.mkdir(parents=True)
    except OSError as exc:
        raise disk_error(record_dir, exc) from exc
    return record_dir


def frame_name(frame: int, ext: str) -> str:
    return f"{frame:05d}.{ext}"


def _require(meta: dict[str, Any], keys: tuple[str, ...], record_dir: Path) -> None:
    missing = [k for k in keys if k not in meta]
    if missing:
        raise RecordError(f"corrupt record {record_dir}: {META_NAME} lacks {', '.join(missing)}")


@dataclass(frozen=True)
class SimulationRecord:
    """A complete simulation on disk: liquid meshes, container meshes and poses, volumes."""

    path: Path
    meta: dict[str, Any]

    REQUIRED = ("sim_id", "fps", "frames", "containers")

    @classmethod
    def open(cls, path: Path) -> "SimulationRecord":
        path = Path(path)
        meta = read_meta(path)
        _require(meta, cls.REQUIRED, path)
        for name in ("poses.json", "volumes.csv"):
            if not inside(path, name, "record file").is_file():
                raise RecordError(f"corrupt simulation record {path}: missing {name}")
        for name in meta["containers"]:
            plain_name(str(name), f"container name in {path / META_NAME}")
        return cls(path, meta)

    @property
    def sim_id(self) -> str:
        return str(self.meta["sim_id"])

    @property
    def frames(self) -> int:
        return int(self.meta["frames"])

    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    def liquid_path(self, frame: int) -> Path:
        path = inside(self.path, f"liquid/{frame_name(frame, 'ply')}", "record file")
        if not path.is_file():
            raise RecordError(f"corrupt simulation record {self.path}: missing liquid/{path.name}")
        return path

    def container_path(self, name: str) -> Path:
        path = inside(self.path, f"containers/{plain_name(name, 'container name')}.ply", "record file")
        if not path.is_file():
            raise RecordError(f"corrupt simulation record {self.path}: missing containers/{name}.ply")
        return path

    def poses(self) -> dict[str, list[list[list[float]]]]:
        poses = read_json(inside(self.path, "poses.json", "record file"))
        for name in self.meta["containers"]:
            if name not in poses or len(poses[name]) != self.frames:
                raise RecordError(
                    f"corrupt simulation record {self.path}: poses.json lacks {self.frames} poses of {name!r}"
                )
        return poses

    def volumes(self) -> list[dict[str, float]]:
        """One dict per frame: the :data:`VOLUME_COLUMNS`, then any later columns."""
        with open(inside(self.path, "volumes.csv", "record file"), newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        if not rows or tuple(rows[0].keys())[: len(VOLUME_COLUMNS)] != VOLUME_COLUMNS:
            raise RecordError(f"corrupt simulation record {self.path}: volumes.csv columns must start "
                              f"with {VOLUME_COLUMNS}")
        return [{k: float(v) for k, v in row.items()} for row in rows]


#: volumes.csv's column after the four regions: the part of flight_m3 that parcels carry
PARCEL_COLUMN = "parcel_flight_m3"


def write_volumes_csv(path: Path, rows: list[tuple[float, ...]]) -> None:
    """Write ``volumes.csv`` rows ``(frame, t_s, pourer, target, flight, spilled)``, or
    with :data:`PARCEL_COLUMN` after them, atomically."""
    extra = (PARCEL_COLUMN,) if rows and len(rows[0]) > len(VOLUME_COLUMNS) else ()
    lines = [",".join(VOLUME_COLUMNS + extra)]
    for row in rows:
        frame, t_s, *vols = row
        lines.append(",".join([str(int(frame)), f"{t_s:.6f}"] + [f"{v:.9e}" for v in vols]))
    atomic_write_text(path, "\n".join(lines) + "\n")


@dataclass(frozen=True)
class RenderRecord:
    """A complete rendered sequence: rgb, labels, depth per frame, and what was drawn."""

    path: Path
    meta: dict[str, Any]

    REQUIRED = ("render_id", "sim_id", "frames", "width", "height")

    @classmethod
    def open(cls, path: Path) -> "RenderRecord":
        path = Path(path)
        meta = read_meta(path)
        _require(meta, cls.REQUIRED, path)
        return cls(path, meta)

    @property
    def render_id(self) -> str:
        return str(self.meta["render_id"])

    @property
    def frames(self) -> int:
        return int(self.meta["frames"])

    def frame_path(self, kind: str, frame: int) -> Path:
        """Path of frame ``frame`` of ``kind`` (one of :data:`FRAME_KINDS`)."""
        return inside(self.path, f"{kind}/{frame_name(frame, 'png')}", "record file")

    def sim_dir(self, roots: list[Path]) -> Path:
        """The SimulationRecord folder this sequence was rendered from (``sim_path``,
        relative to this record), refused unless it lies inside one of ``roots`` (the
        dataset folder and where it took its simulations from: :func:`simulation_roots`)."""
        relative = self.meta.get("sim_path")
        if not isinstance(relative, str):
            raise RecordError(f"corrupt record {self.path}: {META_NAME} lacks sim_path")
        path = self.path / relative
        real = path.resolve()
        if not any(real.is_relative_to(Path(root).resolve()) for root in roots):
            raise RecordError(f"refusing sim_path {relative!r} of {self.path}: it leads outside "
                              f"{' and '.join(str(Path(r).resolve()) for r in roots)} (to {real})")
        return path


def simulation_roots(dataset_dir: Path) -> list[Path]:
    """Where a dataset's sequences may find their simulations (what a render's
    ``sim_path`` may lead into): the dataset folder; the dataset its config took them from
    (``[sim] from``, ``sims_from`` in ``dataset.json``) when that is a dataset folder; the
    SimulationRecords ``pourgen render`` was given (``sims``) that are complete records."""
    dataset_dir = Path(dataset_dir)
    info = read_json(dataset_dir / DATASET_NAME)
    roots = [dataset_dir]
    other = info.get("sims_from")
    if isinstance(other, str) and (Path(other) / DATASET_NAME).is_file() and (Path(other) / "sims").is_dir():
        roots.append(Path(other))
    roots += [Path(s) for s in info.get("sims", []) if isinstance(s, str) and is_complete(Path(s))]
    return roots


class DatasetIndex:
    """``index.jsonl``: one JSON object per complete sequence.

    :meth:`append` adds one whole line with a single ``O_APPEND`` write and an fsync,
    after reading one byte to see that the last line is whole; its cost does not grow with
    the index (measured at 10,000 entries, 1.5 MB: 5-13 ms an append, mostly the fsync, on
    a loaded 2-core machine, against 18-35 ms when each append re-read the file). Reading
    the whole index (:meth:`entries`, once per run) took 0.1-0.7 s there, :meth:`finalize`
    0.5-1.2 s. A crash mid-write can leave at most a final line without its newline:
    readers ignore it and the next append cuts it off.
    :meth:`entries` refuses a line whose ``path`` leads outside the dataset folder
    (absolute, ``..``, a symlink) or whose ``render_id`` is not a plain name; the check
    costs one ``lstat`` a line (10,000 lines: 0.42-0.46 s of CPU against 0.12-0.13 s
    without it).
    :meth:`finalize` rewrites the file atomically sorted by ``render_id`` so the same set
    of sequences gives the same bytes, whatever order jobs finished in.
    """

    REQUIRED = ("render_id", "sim_id", "frames", "path")

    def __init__(self, dataset_dir: Path):
        self.dataset_dir = Path(dataset_dir)
        self.path = self.dataset_dir / INDEX_NAME

    def _complete_text(self) -> str:
        """The file's text up to its last newline (a torn final line is not part of it)."""
        if not self.path.is_file():
            return ""
        text = self.path.read_text(encoding="utf-8")
        return text[: text.rfind("\n") + 1]

    def entries(self) -> list[dict[str, Any]]:
        """Entries in file order; a later line for the same ``render_id`` replaces an earlier one."""
        by_id: dict[str, dict[str, Any]] = {}
        root, resolved = os.fspath(self.dataset_dir), {}  # (real folders, for _check_inside)
        for number, line in enumerate(self._complete_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as exc:
                raise RecordError(f"corrupt {self.path} line {number}: {exc}") from exc
            missing = [k for k in self.REQUIRED if k not in entry]
            if missing:
                raise RecordError(f"corrupt {self.path} line {number}: lacks {', '.join(missing)}")
            where = f"{self.path} line {number}:"
            plain_name(str(entry["render_id"]), f"{where} render_id")
            _check_inside(root, str(entry["path"]), f"{where} path", resolved)
            by_id[entry["render_id"]] = entry
        return list(by_id.values())

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.entries())

    def __len__(self) -> int:
        return len(self.entries())

    def render_ids(self) -> set[str]:
        return {e["render_id"] for e in self.entries()}

    def append(self, entry: dict[str, Any]) -> None:
        missing = [k for k in self.REQUIRED if k not in entry]
        if missing:
            raise ValueError(f"index entry lacks {missing}")
        line = (json.dumps(entry, sort_keys=True) + "\n").encode("utf-8")
        self.dataset_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._cut_torn_line()
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, line)
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise disk_error(self.path, exc) from exc

    def _cut_torn_line(self) -> None:
        """Truncate a final line left without its newline by a crash (reads the file only
        then: a sound index costs one byte read per append)."""
        if not self.path.is_file():
            return
        with open(self.path, "rb") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return
        keep = len(self._complete_text().encode("utf-8"))
        os.truncate(self.path, keep)

    def finalize(self) -> None:
        """Rewrite the index sorted by ``render_id``, one line per sequence (atomic)."""
        entries = sorted(self.entries(), key=lambda e: e["render_id"])
        atomic_write_text(self.path, "".join(json.dumps(e, sort_keys=True) + "\n" for e in entries))
