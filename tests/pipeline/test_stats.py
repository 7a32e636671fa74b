"""`pourgen dataset stats` and the contact sheet on real RenderRecords (the synthetic
pouring dataset of tests/train): counts, liquid fractions against the label PNGs, the
thumbnail grid and the contact sheet's tiles against the frames they show."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))

from train_synthetic import write_synthetic_dataset  # noqa: E402

from pourgen.errors import UserError  # noqa: E402
from pourgen.pipeline.stats import dataset_stats  # noqa: E402
from pourgen.records import VISIBLE_LIQUID, RenderRecord  # noqa: E402
from pourgen.render.contact_sheet import CAPTION_PX, contact_sheet  # noqa: E402

W, H, FRAMES, SEQUENCES = 64, 48, 8, 7


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("syn"), sequences=SEQUENCES, frames=FRAMES,
                                   width=W, height=H, seed=3)


def _labels(record: RenderRecord, k: int) -> np.ndarray:
    return cv2.imread(str(record.frame_path("labels", k)), cv2.IMREAD_UNCHANGED)[..., [2, 1, 0, 3]]


def test_stats_count_and_measure_the_labels(dataset, tmp_path):
    result = dataset_stats(dataset, tmp_path / "thumbs.png")
    entries = [json.loads(line) for line in (dataset / "index.jsonl").read_text().splitlines()]
    positives = [e for e in entries if not e["negative"]]
    assert (result["sequences"], result["simulations"], result["frames"]) == (SEQUENCES, SEQUENCES, SEQUENCES * FRAMES)
    assert result["negatives"] == SEQUENCES - len(positives) == 1
    # every frame is sampled (8 of 8): the fractions are the label PNGs' own means
    amodal, visible = [], []
    for e in positives:
        record = RenderRecord.open(dataset / e["path"])
        labels = [_labels(record, k) for k in range(FRAMES)]
        amodal.append(np.mean([(lab[..., 2] > 0).mean() for lab in labels]))
        visible.append(np.mean([(lab[..., 3] == VISIBLE_LIQUID).mean() for lab in labels]))
    assert result["liquid_amodal_fraction"] == pytest.approx(np.mean(amodal), rel=1e-9)
    assert result["liquid_visible_fraction"] == pytest.approx(np.mean(visible), rel=1e-9)
    assert 0 < result["liquid_visible_fraction"] < result["liquid_amodal_fraction"], "liquid is hidden at times"
    assert result["negatives_with_liquid_pixels"] == 0
    grid = cv2.imread(str(tmp_path / "thumbs.png"))
    assert grid.shape == (2 * 120, 6 * 160, 3), "7 thumbnails, 6 a row, 160 x 120 each"
    with pytest.raises(UserError, match="dataset.json is missing"):
        dataset_stats(tmp_path / "nothing")


def test_contact_sheet_tiles_are_the_records_frames(dataset, tmp_path):
    records = [dataset / "renders" / "syn000", dataset / "renders" / "syn003"]
    out = contact_sheet(records, tmp_path / "sheet.png", frames_per_record=3)
    sheet = cv2.imread(str(out))[..., ::-1]
    tile_w = 2 * W + 4
    assert sheet.shape == (2 * (CAPTION_PX + H), 3 * tile_w - 4, 3)
    for row, path in enumerate(records):
        record = RenderRecord.open(path)
        top = row * (CAPTION_PX + H) + CAPTION_PX
        for col, k in enumerate((0, 4, 7)):  # 3 frames spread over 8: 0, 3.5 -> 4, 7
            rgb = cv2.imread(str(record.frame_path("rgb", k)))[..., ::-1]
            tile = sheet[top:top + H, col * tile_w:col * tile_w + 2 * W]
            np.testing.assert_array_equal(tile[:, :W], rgb)
            labels = _labels(record, k)
            shown = tile[:, W:]
            hidden = labels[..., 3] != 2  # the target (G) where it is not on top: dimmed to 40 %
            np.testing.assert_array_equal(shown[..., 1][~hidden], labels[..., 1][~hidden])
            np.testing.assert_array_equal(shown[..., 1][hidden], labels[..., 1][hidden] // 5 * 2)
