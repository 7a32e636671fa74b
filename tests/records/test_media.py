"""records.media: record images in RGB(A) order through one PNG path, and the MP4 writer."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.records import RecordError
from pourgen.records.media import FrameWriter, Mp4Writer, read_png, write_png


@pytest.mark.parametrize("shape,dtype", [((6, 8, 3), np.uint8), ((6, 8, 4), np.uint8), ((6, 8), np.uint16)])
def test_png_round_trips_exactly(tmp_path, shape, dtype):
    image = np.random.default_rng(1).integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    write_png(tmp_path / "i.png", image)
    back = read_png(tmp_path / "i.png")
    assert back.dtype == dtype and back.shape == shape
    np.testing.assert_array_equal(back, image)


def test_channels_are_rgb_as_other_readers_see_them(tmp_path):
    import imageio.v3 as iio

    red = np.zeros((4, 4, 3), np.uint8)
    red[..., 0] = 255
    write_png(tmp_path / "red.png", red)
    np.testing.assert_array_equal(iio.imread(tmp_path / "red.png"), red)


def test_a_missing_or_broken_image_is_a_record_error(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"not a png")
    for name in ("bad.png", "missing.png"):
        with pytest.raises(RecordError, match="cannot read image"):
            read_png(tmp_path / name)


def test_frame_writer_lays_out_a_render_record(tmp_path):
    class Images:
        rgb = np.full((4, 6, 3), 7, np.uint8)
        labels = np.full((4, 6, 4), 2, np.uint8)
        depth_mm = np.full((4, 6), 1234, np.uint16)

    writer = FrameWriter(tmp_path)
    writer.write(3, Images())
    writer.close()
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png")) == [
        "depth/00003.png", "labels/00003.png", "rgb/00003.png"]
    assert read_png(tmp_path / "depth" / "00003.png").max() == 1234


def test_mp4_writer_pads_odd_sizes(tmp_path):
    import imageio.v3 as iio

    with Mp4Writer(tmp_path / "c.mp4", fps=10) as clip:
        for k in range(3):
            clip.add(np.full((5, 7, 3), 40 * k, np.uint8))
    frames = iio.imread(tmp_path / "c.mp4", index=None)
    assert frames.shape == (3, 6, 8, 3)
