"""`pourgen dataset stats`: counts, liquid-pixel fractions and a thumbnail grid of a dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pourgen.errors import UserError
from pourgen.records import DATASET_NAME, VISIBLE_LIQUID, DatasetIndex, RenderRecord, read_json
from pourgen.records.media import read_png, write_png


def dataset_stats(dataset_dir: Path, thumbnails: Path | None = None, sample_frames: int = 8,
                  columns: int = 6) -> dict:
    """Counts and label statistics of the dataset at ``dataset_dir``; writes a thumbnail grid.

    Liquid fractions are averaged over ``sample_frames`` evenly spaced frames per sequence:
    ``liquid_amodal`` is the share of pixels the liquid covers (B channel), ``liquid_visible``
    the share where it is the visible class (A == 3).
    """
    dataset_dir = Path(dataset_dir)
    if not (dataset_dir / DATASET_NAME).is_file():
        raise UserError(f"no dataset at {dataset_dir}: {DATASET_NAME} is missing")
    info = read_json(dataset_dir / DATASET_NAME)
    entries = DatasetIndex(dataset_dir).entries()
    sims = sorted({e["sim_id"] for e in entries})
    amodal, visible, thumbs = [], [], []
    for entry in entries:
        record = RenderRecord.open(dataset_dir / entry["path"])
        frames = np.linspace(0, record.frames - 1, min(sample_frames, record.frames)).round().astype(int)
        seq_a, seq_v = [], []
        for k in frames:
            labels = read_png(record.frame_path("labels", int(k)))
            seq_a.append(float((labels[..., 2] > 0).mean()))
            seq_v.append(float((labels[..., 3] == VISIBLE_LIQUID).mean()))
        amodal.append(np.mean(seq_a))
        visible.append(np.mean(seq_v))
        middle = int(frames[len(frames) // 2])
        thumbs.append(read_png(record.frame_path("rgb", middle))[..., :3])
    positives = [i for i, e in enumerate(entries) if not e.get("negative")]
    result = {
        "dataset": str(dataset_dir),
        "config_name": info.get("config", {}).get("name", info.get("name")),
        "simulations": len(sims),
        "sequences": len(entries),
        "negatives": len(entries) - len(positives),
        "frames": int(sum(e["frames"] for e in entries)),
        "liquid_amodal_fraction": float(np.mean([amodal[i] for i in positives])) if positives else 0.0,
        "liquid_visible_fraction": float(np.mean([visible[i] for i in positives])) if positives else 0.0,
        "negatives_with_liquid_pixels": int(sum(1 for i, e in enumerate(entries)
                                                if e.get("negative") and amodal[i] > 0)),
    }
    if thumbs:
        path = thumbnails or dataset_dir / "thumbnails.png"
        write_thumbnail_grid(path, thumbs, columns)
        result["thumbnails"] = str(path)
    return result


def write_thumbnail_grid(path: Path, images: list[np.ndarray], columns: int, width: int = 160) -> None:
    """(H, W, 3) RGB ``images`` shrunk to ``width`` pixels across, ``columns`` a row, as
    one PNG at ``path``."""
    import cv2

    h, w = images[0].shape[:2]
    height = round(width * h / w)
    small = [cv2.resize(im, (width, height), interpolation=cv2.INTER_AREA) for im in images]
    rows = -(-len(small) // columns)
    grid = np.zeros((rows * height, min(columns, len(small)) * width, 3), np.uint8)
    for i, im in enumerate(small):
        r, c = divmod(i, columns)
        grid[r * height:(r + 1) * height, c * width:(c + 1) * width] = im
    write_png(path, grid)
