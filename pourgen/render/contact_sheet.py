"""A contact sheet of RenderRecords: per record a row of frames, each rgb beside labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pourgen.records import RenderRecord
from pourgen.render.sequence import preview_frame, write_png

CAPTION_PX = 18


def _caption(record: RenderRecord, width: int) -> np.ndarray:
    import cv2

    v = record.meta.get("variables", {})
    text = (f"{record.render_id}  az {v.get('azimuth_deg')} {v.get('pitch')} {v.get('distance_m')} m  "
            f"ior {v.get('ior')}  refl {v.get('reflectivity')}  video {v.get('background_video')}  "
            f"tex {v.get('pourer_texture')}/{v.get('target_texture')}  env {Path(str(v.get('environment'))).stem} "
            f"{v.get('environment_rotation_deg')} deg {v.get('exposure_ev')} EV"
            + ("  NEGATIVE" if record.meta.get("negative") else ""))
    strip = np.full((CAPTION_PX, width, 3), 32, np.uint8)
    cv2.putText(strip, text, (4, CAPTION_PX - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (235, 235, 235), 1, cv2.LINE_AA)
    return strip


def contact_sheet(record_dirs: list[Path], out_path: Path, frames_per_record: int = 3) -> Path:
    """Write a PNG with one row per record: ``frames_per_record`` frames spread over the
    sequence, each rgb beside its labels (amodal colours, dimmed where hidden)."""
    import cv2

    rows = []
    for record_dir in record_dirs:
        record = RenderRecord.open(Path(record_dir))
        picks = np.linspace(0, record.frames - 1, frames_per_record).round().astype(int)
        tiles = []
        for k in picks:
            rgb = cv2.imread(str(record.frame_path("rgb", int(k))), cv2.IMREAD_COLOR)[..., ::-1]
            labels = cv2.imread(str(record.frame_path("labels", int(k))), cv2.IMREAD_UNCHANGED)[..., [2, 1, 0, 3]]
            tiles.append(preview_frame(rgb, labels))
            tiles.append(np.full((rgb.shape[0], 4, 3), 255, np.uint8))
        row = np.hstack(tiles[:-1])
        rows += [_caption(record, row.shape[1]), row]
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    write_png(out_path, np.vstack(rows))
    return out_path
