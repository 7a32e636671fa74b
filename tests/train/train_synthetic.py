"""A tiny synthetic pouring dataset, written as real RenderRecords with an index.

Each sequence (mirrored at random, positions jittered): a smooth random background
texture, an opaque cup (the pourer) that tilts about its lip and comes back upright, an
opaque bowl (the target), and a liquid that starts hidden in the cup, pours as a stream
while the cup is tilted far enough (visible between cup and bowl, refracting the
background: a shifted, lightened copy), and collects hidden behind the bowl's front.
Negatives tilt the cup the same way with no liquid. Knowing whether the bowl holds
liquid after the cup is upright again needs memory of the stream: the tracking task is
not solvable from one frame.

Labels follow CONTRACTS.md: R pourer, G target, B liquid (amodal), A visible class.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pourgen.records import (
    LABEL_VALUES,
    VISIBLE_LIQUID,
    VISIBLE_POURER,
    VISIBLE_TARGET,
    DatasetIndex,
    write_json,
    write_meta,
)
from pourgen.rng import generator


def _tilt_deg(frames: int, rng: np.random.Generator) -> np.ndarray:
    """Cup tilt per frame: upright, tilt up, hold, back upright (the 'partial' pour)."""
    start = int(rng.integers(1, 3))
    ramp = max(2, int(frames * 0.3))
    hold = max(1, int(frames * rng.uniform(0.1, 0.2)))
    top = rng.uniform(95.0, 115.0)
    t = np.arange(frames, dtype=np.float64)
    up = np.clip((t - start) / ramp, 0, 1)
    down = np.clip((t - start - ramp - hold) / ramp, 0, 1)
    return top * (up - down)


def _cup_polygon(pivot, w, h, deg, inset=0.0):
    """Corners (4, 2) of the cup rotated clockwise by ``deg`` about its top-right lip."""
    th = np.deg2rad(deg)
    u = np.array([-w + inset, -inset, -inset, -w + inset])
    v = np.array([inset, inset, h - inset, h - inset])
    x = pivot[0] + u * np.cos(th) - v * np.sin(th)
    y = pivot[1] + u * np.sin(th) + v * np.cos(th)
    return np.stack([x, y], 1)


def _fill(poly: np.ndarray, shape) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(poly * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return m.astype(bool)


def render_sequence(rng: np.random.Generator, frames: int, width: int, height: int,
                    negative: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(rgb frames (H, W, 3) uint8, label frames (H, W, 4) uint8 RGBA)."""
    shape = (height, width)
    low = rng.uniform(0.15, 0.85, (6, 8, 3)).astype(np.float32)
    bg = cv2.resize(low, (width, height), interpolation=cv2.INTER_CUBIC)
    bg = np.clip(bg + rng.normal(0, 0.08, (height, width, 3)).astype(np.float32), 0, 1)
    # what the liquid shows: the background displaced and lightened, a faint highlight
    refracted = np.roll(bg, (2, 3), axis=(0, 1)) * 0.7 + 0.3

    flip = rng.random() < 0.5  # pour to the left instead
    bx0 = int(width * rng.uniform(0.5, 0.62))
    bx1 = bx0 + int(width * 0.32)
    by0 = int(height * rng.uniform(0.58, 0.68))
    by1 = by0 + int(height * 0.3)
    bowl = np.zeros(shape, bool)
    bowl[by0:by1, bx0:bx1] = True
    bowl_color = rng.uniform(0.1, 0.9, 3).astype(np.float32)
    cup_color = rng.uniform(0.1, 0.9, 3).astype(np.float32)
    pivot = (width * rng.uniform(0.26, 0.38), height * rng.uniform(0.18, 0.32))
    cw, ch = width * 0.16, height * 0.36
    tilt = _tilt_deg(frames, rng)

    inner_area = _fill(_cup_polygon(pivot, cw, ch, 0.0, inset=1.0), shape).sum()
    fill = rng.choice([0.3, 0.6, 0.9])
    cup_volume = 0.0 if negative else fill * inner_area  # in pixels of area
    bowl_volume = 0.0
    rate = inner_area * 0.12  # area poured per frame
    pour_from_deg = 100.0 * (1.0 - fill) + 10.0  # a fuller cup pours sooner

    rgbs, labels = [], []
    ys_grid = np.broadcast_to(np.arange(height)[:, None], shape)
    for k in range(frames):
        cup = _fill(_cup_polygon(pivot, cw, ch, tilt[k]), shape)
        inner = _fill(_cup_polygon(pivot, cw, ch, tilt[k], inset=1.0), shape)
        stream = np.zeros(shape, bool)
        if cup_volume > 0 and tilt[k] >= pour_from_deg:
            poured = min(rate, cup_volume)
            cup_volume -= poured
            bowl_volume += poured
            level_y = by1 - 1 - bowl_volume / (bx1 - bx0 - 2)
            m = np.zeros(shape, np.uint8)
            end = ((bx0 + bx1) // 2, int(max(level_y, by0)))
            mid = (int((pivot[0] + end[0]) / 2) + 1, int(pivot[1] + 0.35 * (end[1] - pivot[1])))
            pts = np.array([[int(pivot[0]), int(pivot[1])], mid, end], np.int32)
            cv2.polylines(m, [pts], False, 1, thickness=max(2, round(width / 24)))
            stream = m.astype(bool)
        # liquid left in the cup: the lowest inner pixels holding its area
        in_cup = np.zeros(shape, bool)
        n_cup = int(round(cup_volume))
        if n_cup > 0:
            idx = np.flatnonzero(inner)
            order = np.argsort(-ys_grid.ravel()[idx], kind="stable")
            in_cup.ravel()[idx[order[:n_cup]]] = True
        in_bowl = np.zeros(shape, bool)
        rows = int(round(bowl_volume / (bx1 - bx0 - 2)))
        if rows > 0:
            in_bowl[max(by0 + 1, by1 - 1 - rows) : by1 - 1, bx0 + 1 : bx1 - 1] = True
        liquid = in_cup | in_bowl | stream

        visible = np.zeros(shape, np.uint8)
        visible[stream] = VISIBLE_LIQUID
        visible[cup] = VISIBLE_POURER
        visible[bowl] = VISIBLE_TARGET
        img = bg * rng.uniform(0.93, 1.07) + rng.normal(0, 0.03, bg.shape).astype(np.float32)
        img[visible == VISIBLE_LIQUID] = refracted[visible == VISIBLE_LIQUID]
        img[cup] = cup_color * (0.75 + 0.25 * bg[cup])
        img[bowl] = bowl_color * (0.75 + 0.25 * bg[bowl])
        rgb = (np.clip(img, 0, 1) * 255).astype(np.uint8)
        lab = np.stack([cup * 255, bowl * 255, liquid * 255, visible], -1).astype(np.uint8)
        rgbs.append(np.ascontiguousarray(rgb[:, ::-1] if flip else rgb))
        labels.append(np.ascontiguousarray(lab[:, ::-1] if flip else lab))
    return rgbs, labels


def write_synthetic_dataset(root: Path, sequences: int = 12, frames: int = 24, width: int = 64,
                            height: int = 48, negative_every: int = 4, seed: int = 0) -> Path:
    """Write ``sequences`` RenderRecords under ``root/renders`` and ``root/index.jsonl``.

    Every ``negative_every``-th sequence has no liquid. Returns ``root``.
    """
    root = Path(root)
    index = DatasetIndex(root)
    for i in range(sequences):
        rid = f"syn{i:03d}"
        negative = i % negative_every == negative_every - 1
        rgbs, labels = render_sequence(generator(seed, "synthetic", i), frames, width, height,
                                       negative)
        rdir = root / "renders" / rid
        (rdir / "rgb").mkdir(parents=True, exist_ok=True)
        (rdir / "labels").mkdir(parents=True, exist_ok=True)
        for k, (rgb, lab) in enumerate(zip(rgbs, labels, strict=True)):
            cv2.imwrite(str(rdir / "rgb" / f"{k:05d}.png"), rgb[..., ::-1])
            cv2.imwrite(str(rdir / "labels" / f"{k:05d}.png"), lab[..., [2, 1, 0, 3]])
        write_meta(rdir, {"render_id": rid, "sim_id": f"synsim{i:03d}", "seed": seed,
                          "negative": negative, "width": width, "height": height,
                          "frames": frames, "fps": 10.0, "label_values": LABEL_VALUES, "synthetic": True})
        index.append({"render_id": rid, "sim_id": f"synsim{i:03d}", "frames": frames,
                      "path": f"renders/{rid}", "negative": negative})
    write_json(root / "dataset.json", {"name": "synthetic", "seed": seed, "sequences": sequences})
    return root
