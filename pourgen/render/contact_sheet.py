"""A contact sheet of RenderRecords: per record a row of frames, each rgb beside labels.

``python -m pourgen.render.contact_sheet OUT.png`` makes docs/render_contact_sheet.png:
the synthetic pour (:mod:`pourgen.render.synthetic`) rendered once per liquid of
:data:`pourgen.liquids.LIQUIDS`, each over another built-in backdrop motion
(:func:`liquids_contact_sheet`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pourgen.records import RenderRecord
from pourgen.records.media import read_png, write_png
from pourgen.render.sequence import preview_frame

CAPTION_PX = 18


def _caption(record: RenderRecord, width: int) -> np.ndarray:
    import cv2

    v = record.meta.get("variables", {})
    liquid = f"  {v['liquid']}" if v.get("liquid") else ""
    text = (f"{record.render_id}{liquid}  az {v.get('azimuth_deg')} {v.get('pitch')} {v.get('distance_m')} m  "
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
    rows = []
    for record_dir in record_dirs:
        record = RenderRecord.open(Path(record_dir))
        picks = np.linspace(0, record.frames - 1, frames_per_record).round().astype(int)
        tiles = []
        for k in picks:
            rgb = read_png(record.frame_path("rgb", int(k)))
            labels = read_png(record.frame_path("labels", int(k)))
            tiles.append(preview_frame(rgb, labels))
            tiles.append(np.full((rgb.shape[0], 4, 3), 255, np.uint8))
        row = np.hstack(tiles[:-1])
        rows += [_caption(record, row.shape[1]), row]
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    write_png(out_path, np.vstack(rows))
    return out_path


def liquids_contact_sheet(out_path: Path, work_dir: Path, frames_per_record: int = 4, width: int = 320,
                          height: int = 240) -> Path:
    """Render the synthetic pour (31 frames, every 10th) once per liquid in ``work_dir``,
    the same viewpoint, environment and textures each time, backdrop motion ``k`` for the
    k-th liquid, and write their contact sheet to ``out_path``."""
    from pourgen.liquids import LIQUIDS
    from pourgen.render.renderer import Renderer
    from pourgen.render.scene import SimulationScene
    from pourgen.render.sequence import render_record
    from pourgen.render.synthetic import write_synthetic_simulation
    from pourgen.render.variables import RenderVariables, apply_overrides

    work_dir = Path(work_dir)
    scene = SimulationScene(write_synthetic_simulation(work_dir / "sim", frames=31))
    base = RenderVariables(viewpoint=10, background_video=0, pourer_texture=1, target_texture=2, reflectivity=0.2,
                           ior=1.33, negative=False, environment="courtyard")
    renderer = Renderer(width, height)
    records = []
    try:
        for k, name in enumerate(LIQUIDS):
            variables = apply_overrides(base, {"liquid": name, "background_video": k})
            records.append(render_record(renderer, scene, work_dir / f"synthetic-{name}", variables, seed=0,
                                         index=k, frame_stride=10))
    finally:
        renderer.release()
    return contact_sheet(records, out_path, frames_per_record)


if __name__ == "__main__":
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(liquids_contact_sheet(Path(sys.argv[1] if len(sys.argv) > 1 else "render_contact_sheet.png"),
                                    Path(tmp)))
