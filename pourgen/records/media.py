"""Images and clips of records, read and written in one place.

PNG goes through OpenCV alone: rgb/ (H, W, 3) uint8, labels/ (H, W, 4) uint8 RGBA
(:data:`pourgen.records.LABEL_VALUES`), depth/ (H, W) uint16 millimetres, and the
pictures made from them (thumbnails, contact sheets, report strips). Arrays are always
RGB(A) here: OpenCV's BGR(A) order stays inside this module. Its encoder takes 16-bit
greyscale and releases the GIL, so frames encode on threads while the next render. MP4
clips (a render's ``preview.mp4``, a simulation's preview) go through imageio's ffmpeg.

Readers raise :class:`~pourgen.records.RecordError` for a missing or unreadable image.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from pourgen.errors import disk_error
from pourgen.records import FRAME_KINDS, RecordError, frame_name


def png_bytes(image: np.ndarray) -> bytes:
    """An (H, W) uint8/uint16, (H, W, 3) RGB or (H, W, 4) RGBA image as PNG bytes."""
    import cv2

    if image.ndim == 3:  # OpenCV wants BGR(A)
        image = image[..., [2, 1, 0, 3]] if image.shape[2] == 4 else image[..., ::-1]
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise ValueError(f"OpenCV cannot encode a {image.shape} {image.dtype} image as PNG")
    return data.tobytes()


def write_png(path: Path, image: np.ndarray) -> None:
    """Write ``image`` (as :func:`png_bytes`) to ``path``; a full disk is a DiskFull error.
    No fsync: a frame of an incomplete record is rewritten whole by the next run, and
    meta.json is fsynced last."""
    data = png_bytes(image)
    try:
        with open(path, "wb") as f:
            f.write(data)
    except OSError as exc:
        raise disk_error(path, exc) from exc


def read_png(path: Path) -> np.ndarray:
    """The image at ``path`` as written: (H, W) grey (uint8 or uint16), (H, W, 3) RGB or
    (H, W, 4) RGBA; a RecordError when it is missing or not an image."""
    import cv2

    path = Path(path)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
    if image is None:
        raise RecordError(f"cannot read image {path} (missing or corrupt)")
    if image.ndim == 3:
        image = image[..., [2, 1, 0, 3]] if image.shape[2] == 4 else image[..., ::-1]
    return np.ascontiguousarray(image)


class FrameWriter:
    """Writes each frame's rgb, labels and depth PNGs of a RenderRecord (``out_dir``/KIND/
    NNNNN.png, :data:`pourgen.records.FRAME_KINDS`) on worker threads (OpenCV encodes
    without the GIL), so encoding overlaps the rendering of the next frames."""

    MAX_PENDING = 12

    def __init__(self, out_dir: Path, workers: int = 2):
        self.out_dir = Path(out_dir)
        for kind in FRAME_KINDS:
            (self.out_dir / kind).mkdir(parents=True, exist_ok=True)
        self.pool = ThreadPoolExecutor(max_workers=workers)
        self.pending: list = []

    def write(self, frame: int, images) -> None:
        """Frame ``frame`` of ``images`` (a renderer's FrameImages: ``rgb`` (H, W, 3),
        ``labels`` (H, W, 4) uint8, ``depth_mm`` (H, W) uint16)."""
        name = frame_name(frame, "png")
        for kind, image in zip(FRAME_KINDS, (images.rgb, images.labels, images.depth_mm)):
            self.pending.append(self.pool.submit(write_png, self.out_dir / kind / name, image))
        while len(self.pending) > self.MAX_PENDING:
            self.pending.pop(0).result()

    def close(self) -> None:
        """Wait for every write; raises the first error."""
        try:
            for job in self.pending:
                job.result()
        finally:
            self.pending = []
            self.pool.shutdown(wait=True)


class Mp4Writer:
    """An H.264 clip written frame by frame: (H, W, 3) uint8 RGB frames, odd sizes padded
    to even. ``quality`` (0-10, imageio's) and ``fast`` (x264's veryfast preset, to keep up
    with rendering) as the clip needs; the default is imageio's."""

    def __init__(self, path: Path, fps: float, quality: float | None = None, fast: bool = False):
        import imageio.v2 as imageio

        extra = {"output_params": ["-preset", "veryfast"]} if fast else {}
        if quality is not None:
            extra["quality"] = quality
        self.writer = imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1,
                                         ffmpeg_log_level="error", **extra)

    def add(self, frame: np.ndarray) -> None:
        h, w = frame.shape[:2]
        if h % 2 or w % 2:
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)))
        self.writer.append_data(frame)

    def close(self) -> None:
        self.writer.close()

    def __enter__(self) -> "Mp4Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
