"""Simulation checkpoints: the solver's state and the progress of a record being written.

A SimulationRecord that is still being written holds ``.checkpoint/state.npz``: every
solver array (:meth:`pourgen.sim.solver.FreeSurfaceLBM.state_dict`), the last frame
written, the per-frame rows so far, the initial liquid volume, the wall time spent and a
fingerprint of the settings. It is written through the one atomic writer
(:func:`pourgen.records.atomic_write_bytes`: temp file, fsync, rename), so a crash leaves
the previous checkpoint or the new one, never a torn file. A checkpoint whose fingerprint
differs (other settings, another pourgen version) is ignored and the run starts afresh.
"""

from __future__ import annotations

import io
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pourgen import __version__
from pourgen.records import atomic_write_bytes

CHECKPOINT_DIR = ".checkpoint"
CHECKPOINT_NAME = "state.npz"
_SOLVER = "solver:"


@dataclass
class Progress:
    """How far a simulation got: ``frame`` is the last frame written (-1: none yet);
    ``rows`` the per-frame rows of volumes.csv so far; ``v0_m3`` the initial liquid volume
    (m^3); ``wall_time_s`` the seconds spent before this run."""

    frame: int = -1
    rows: list[tuple[float, ...]] = field(default_factory=list)
    v0_m3: float = 0.0
    wall_time_s: float = 0.0


def checkpoint_path(record_dir: Path) -> Path:
    return Path(record_dir) / CHECKPOINT_DIR / CHECKPOINT_NAME


def fingerprint(**settings: Any) -> str:
    """The settings a checkpoint is only valid for, as canonical JSON (with the version)."""
    return json.dumps({**settings, "version": __version__}, sort_keys=True, default=str)


def save(record_dir: Path, solver_state: dict[str, np.ndarray], progress: Progress, fingerprint: str) -> None:
    """Write the checkpoint of ``record_dir`` atomically (replacing the previous one)."""
    arrays = {f"{_SOLVER}{k}": np.asarray(v) for k, v in solver_state.items()}
    rows = np.asarray(progress.rows, dtype=np.float64)
    arrays.update(frame=np.array(progress.frame), rows=rows.reshape(len(progress.rows), -1) if rows.size else
                  np.zeros((0, 0)), v0_m3=np.array(progress.v0_m3),
                  wall_time_s=np.array(progress.wall_time_s), fingerprint=np.array(fingerprint))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(checkpoint_path(record_dir), buf.getvalue())


def load(record_dir: Path, fingerprint: str) -> tuple[dict[str, np.ndarray], Progress] | None:
    """(solver state, progress) of ``record_dir``'s checkpoint, or None when it is absent,
    unreadable or was written with other settings."""
    path = checkpoint_path(record_dir)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None
    if str(data.get("fingerprint")) != fingerprint:
        return None
    state = {k[len(_SOLVER):]: v for k, v in data.items() if k.startswith(_SOLVER)}
    progress = Progress(frame=int(data["frame"]), rows=[tuple(r) for r in data["rows"].tolist()],
                        v0_m3=float(data["v0_m3"]), wall_time_s=float(data["wall_time_s"]))
    return state, progress


def remove(record_dir: Path) -> None:
    """Drop the checkpoint of a record that is now complete."""
    shutil.rmtree(Path(record_dir) / CHECKPOINT_DIR, ignore_errors=True)
