"""RenderRecords from a synthetic SimulationRecord: layout, meta, determinism, read-only
simulations, negatives, overrides, and the CLI's one-line EGL error."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from pourgen.config import RenderConfig, load_section
from pourgen.errors import UserError
from pourgen.pipeline.generate import render_dataset
from pourgen.pipeline.plan import plan_renders, sims_from_records
from pourgen.records import VISIBLE_LIQUID, RenderRecord
from pourgen.render.gl import EGL_PACKAGES
from pourgen.render.synthetic import write_synthetic_simulation

W, H, FRAMES = 64, 48, 6


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory) -> Path:
    return write_synthetic_simulation(tmp_path_factory.mktemp("sims") / "synthetic-cup-bowl", frames=FRAMES)


def _tree_digest(folder: Path) -> dict[str, tuple[str, int]]:
    return {str(p.relative_to(folder)): (hashlib.sha1(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _render(sim_dir: Path, out: Path, n: int, seed: int, overrides: dict | None = None, negative_share: float = 0.0):
    """The record folders of `pourgen render` (in this process) with render variables fixed
    by ``overrides``; "negative" fixes the negative share at 1 or 0."""
    fixed = dict(overrides or {})
    if "negative" in fixed:
        negative_share = 1.0 if fixed.pop("negative") else 0.0
    config = load_section(RenderConfig, "render", values=dict(fixed, width=W, height=H, renders_per_sim=n,
                                                              negative_share=negative_share))
    summary = render_dataset([sim_dir], out, config, seed=seed, executor="inline", progress=False)
    assert not summary.failed, summary.report()
    return [out / job.record for job in plan_renders(seed, config, sims_from_records([sim_dir]))]


def test_record_layout_and_meta(sim_dir, tmp_path):
    before = _tree_digest(sim_dir)
    (path,) = _render(sim_dir, tmp_path, n=1, seed=3, overrides={"negative": False})
    assert _tree_digest(sim_dir) == before  # the simulation is only read
    record = RenderRecord.open(path)
    meta = record.meta
    assert meta["render_id"] == path.name and meta["sim_id"] == "synthetic-cup-bowl"
    assert meta["frames"] == FRAMES and len(meta["camera_poses"]) == FRAMES
    assert (meta["width"], meta["height"]) == (W, H)
    for key in ("viewpoint", "background_video", "pourer_texture", "target_texture", "reflectivity", "ior",
                "azimuth_deg", "pitch_deg", "distance_m"):
        assert key in meta["variables"]
    k = np.array(meta["intrinsics"]["K"])
    assert k.shape == (3, 3) and k[0, 0] == meta["intrinsics"]["fx"]
    pose = np.array(meta["camera_poses"][0])
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
    for frame in range(FRAMES):
        rgb = cv2.imread(str(record.frame_path("rgb", frame)), cv2.IMREAD_UNCHANGED)
        labels = cv2.imread(str(record.frame_path("labels", frame)), cv2.IMREAD_UNCHANGED)
        depth = cv2.imread(str(record.frame_path("depth", frame)), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
        assert labels.shape == (H, W, 4) and depth.shape == (H, W) and depth.dtype == np.uint16
    # The camera looks at the containers: the depth of their pixels is near the viewpoint distance.
    labels = cv2.imread(str(record.frame_path("labels", FRAMES - 1)), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(record.frame_path("depth", FRAMES - 1)), cv2.IMREAD_UNCHANGED)
    on_objects = labels[..., 3] > 0  # BGRA: the visible class is still channel 3
    assert on_objects.sum() > 20
    median_m = np.median(depth[on_objects]) / 1000.0
    assert abs(median_m - meta["variables"]["distance_m"]) < 0.15
    assert (labels[..., 3] == VISIBLE_LIQUID).any()  # the last frame has liquid in the bowl
    import imageio.v3 as iio

    preview = iio.imread(path / "preview.mp4", index=None)  # rgb beside labels, every frame
    assert preview.shape == (FRAMES, H, 2 * W, 3)


def test_same_seed_gives_byte_identical_pngs_and_skips_complete(sim_dir, tmp_path):
    a = _render(sim_dir, tmp_path / "a", n=2, seed=7)
    b = _render(sim_dir, tmp_path / "b", n=2, seed=7)
    assert [p.name for p in a] == [p.name for p in b]
    for pa, pb in zip(a, b):
        for kind in ("rgb", "labels", "depth"):
            for fa in sorted((pa / kind).iterdir()):
                assert fa.read_bytes() == (pb / kind / fa.name).read_bytes(), fa
    stamp = (a[0] / "meta.json").stat().st_mtime_ns
    assert _render(sim_dir, tmp_path / "a", n=2, seed=7) == a
    assert (a[0] / "meta.json").stat().st_mtime_ns == stamp  # complete records are skipped
    with pytest.raises(UserError, match="another config"):  # a folder holds the renders of one seed
        _render(sim_dir, tmp_path / "a", n=1, seed=8)


def test_incomplete_record_is_replaced(sim_dir, tmp_path):
    (path,) = _render(sim_dir, tmp_path, n=1, seed=1)
    (path / "meta.json").unlink()
    (path / "rgb" / "99999.png").write_bytes(b"junk")
    (again,) = _render(sim_dir, tmp_path, n=1, seed=1)
    assert again == path and (path / "meta.json").is_file()
    assert not (path / "rgb" / "99999.png").exists()


def test_negatives_have_no_liquid(sim_dir, tmp_path):
    paths = _render(sim_dir, tmp_path, n=1, seed=2, negative_share=1.0)
    meta = json.loads((paths[0] / "meta.json").read_text())
    assert meta["negative"] is True
    for f in (paths[0] / "labels").iterdir():
        labels = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        assert not labels[..., 0].any()  # BGRA: B (liquid) is channel 0
        assert not (labels[..., 3] == VISIBLE_LIQUID).any()


def test_overrides_fix_variables_and_bad_ones_are_user_errors(sim_dir, tmp_path):
    (path,) = _render(sim_dir, tmp_path, n=1, seed=0,
                      overrides={"ior": "water", "reflectivity": "none", "viewpoint": 5, "background_video": 2})
    variables = json.loads((path / "meta.json").read_text())["variables"]
    assert (variables["ior"], variables["reflectivity"], variables["viewpoint"]) == (1.33, 0.0, 5)
    for bad in ({"ior": "honey"}, {"viewpoint": 48}, {"colour": 1}, {"pourer_texture": "/no/such.png"}):
        with pytest.raises(UserError):
            _render(sim_dir, tmp_path, n=1, seed=0, overrides=bad)


def test_cli_without_egl_prints_one_line(sim_dir, tmp_path):
    env = {**os.environ, "POURGEN_LIBEGL": "libEGL_not_installed.so.1"}
    proc = subprocess.run([sys.executable, "-m", "pourgen", "render", str(sim_dir), "-o", str(tmp_path), "-n", "1"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and EGL_PACKAGES in lines[0], proc.stderr
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_negative_sequence_equals_matched_index_sequence_without_highlights(sim_dir, tmp_path):
    """End to end: with the same seed, a negative and a liquid of IOR 1.0, no reflection and
    no highlights give byte-identical rgb PNGs (the liquid is seen only through optics)."""
    fixed = {"viewpoint": 20, "background_video": 1}
    (neg,) = _render(sim_dir, tmp_path / "neg", n=1, seed=4, overrides={**fixed, "negative": True})
    (pos,) = _render(sim_dir, tmp_path / "pos", n=1, seed=4, overrides={**fixed, "negative": False, "ior": 1.0,
                                                                "reflectivity": "none", "highlights": False})
    liquid_seen = False
    for f in sorted((neg / "rgb").iterdir()):
        assert f.read_bytes() == (pos / "rgb" / f.name).read_bytes(), f.name
        labels = cv2.imread(str(pos / "labels" / f.name), cv2.IMREAD_UNCHANGED)
        liquid_seen |= bool((labels[..., 3] == VISIBLE_LIQUID).any())
    assert liquid_seen


def test_user_texture_environment_and_video_by_path(sim_dir, tmp_path):
    import imageio.v2 as imageio

    texture = tmp_path / "logo.png"
    cv2.imwrite(str(texture), np.full((600, 400, 3), (20, 200, 40), np.uint8))  # large: area-filtered
    env = tmp_path / "env.png"
    cv2.imwrite(str(env), np.full((32, 64, 3), 250, np.uint8))
    video = tmp_path / "bg.mp4"
    with imageio.get_writer(video, fps=30, codec="libx264", macro_block_size=1, ffmpeg_log_level="error") as w:
        for k in range(4):
            w.append_data(np.full((48, 64, 3), 60 * k, np.uint8))
    (path,) = _render(sim_dir, tmp_path / "out", n=1, seed=0, overrides={
        "pourer_texture": str(texture), "environment": str(env), "background_video": str(video),
        "viewpoint": 2, "negative": False})
    variables = json.loads((path / "meta.json").read_text())["variables"]
    assert variables["pourer_texture"] == str(texture.resolve())
    assert variables["background_video"] == str(video.resolve()) and variables["environment"] == str(env.resolve())
    rgb = cv2.imread(str(path / "rgb" / "00000.png"))
    labels = cv2.imread(str(path / "labels" / "00000.png"), cv2.IMREAD_UNCHANGED)
    pourer = rgb[labels[..., 3] == 1].astype(int)  # lit green: G well above R and B
    assert len(pourer) > 10 and (pourer[:, 1] > pourer[:, 0] + 40).mean() > 0.8
    backdrop = rgb[(labels[..., 3] == 0) & (cv2.imread(str(path / "depth" / "00000.png"), -1) == 0)]
    assert backdrop.max() < 30  # the video's first frame is black
    with pytest.raises(UserError):
        _render(sim_dir, tmp_path / "out", n=1, seed=0, overrides={"background_video": str(tmp_path / "no.mp4")})
