"""Datasets over a pourgen dataset: sequences from ``index.jsonl``, frames decoded from
``renders/<id>/{rgb,labels}/%05d.png`` (layouts in docs/dev/CONTRACTS.md).

Two tasks, as in the paper:

- ``detection``: the RGB image (resized to ``size``, area/linear filter, scaled to
  [-0.5, 0.5]) in, visible liquid (labels A == 3) out;
- ``tracking``: the segmented image in, 4 one-hot channels from labels A (pourer
  visible, target visible, liquid visible, background), all liquid out, visible or
  hidden (labels B > 0). Labels are resized with nearest neighbour only.

Samples are clips of ``clip_len`` frames (1 for the cnn), optionally cropped around a
positive pixel of the last frame's target for pre-training. Sample ``i`` is a pure
function of (seed, rank, i), so a resumed run sees the same data it would have seen.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from pourgen.errors import UserError
from pourgen.records import INDEX_NAME, VISIBLE_LIQUID, VISIBLE_NONE, VISIBLE_POURER, DatasetIndex
from pourgen.records import VISIBLE_TARGET as _VISIBLE_TARGET

TASKS = ("detection", "tracking")
# order of the tracking input channels
TRACKING_CLASSES = (VISIBLE_POURER, _VISIBLE_TARGET, VISIBLE_LIQUID, VISIBLE_NONE)


@dataclass(frozen=True)
class Sequence:
    """One rendered sequence listed in the dataset index."""

    render_id: str
    sim_id: str
    frames: int
    path: Path  # the RenderRecord folder
    negative: bool

    def frame_path(self, kind: str, frame: int) -> Path:
        return self.path / kind / f"{frame:05d}.png"


def read_sequences(dataset_dir: Path) -> list[Sequence]:
    """The sequences of ``dataset_dir``'s index, sorted by render id."""
    dataset_dir = Path(dataset_dir)
    if not (dataset_dir / INDEX_NAME).is_file():
        raise UserError(f"no dataset at {dataset_dir}: {INDEX_NAME} not found (run pourgen generate)")
    seqs = [
        Sequence(str(e["render_id"]), str(e["sim_id"]), int(e["frames"]), dataset_dir / e["path"],
                 bool(e.get("negative", False)))
        for e in DatasetIndex(dataset_dir).entries()
    ]
    seqs = [s for s in seqs if s.frames > 0]
    if not seqs:
        raise UserError(f"dataset {dataset_dir} lists no sequences with frames")
    return sorted(seqs, key=lambda s: s.render_id)


def split_sequences(seqs: list[Sequence], test_fraction: float, by: str,
                    seed: int) -> tuple[list[Sequence], list[Sequence]]:
    """(train, test): held-out whole sequences, or whole simulations when ``by="sim"``.

    Groups are shuffled by ``seed`` and ``ceil(test_fraction * n)`` of them (at least
    one, at most n - 1) are held out. Split by sequence, negatives and sequences with
    liquid are held out in that proportion each (at least one negative when there are
    two or more), so the test set shows how a network does without liquid.
    """
    key = (lambda s: s.sim_id) if by == "sim" else (lambda s: s.render_id)
    groups = sorted({key(s) for s in seqs})
    if len(groups) < 2:
        raise UserError(f"need at least 2 {'simulations' if by == 'sim' else 'sequences'} "
                        f"to hold some out for testing, the dataset has {len(groups)}")
    rng = np.random.default_rng(seed)
    negative = {s.render_id for s in seqs if s.negative} if by == "render" else set()
    strata = [[g for g in groups if g not in negative], [g for g in groups if g in negative]]
    test_groups: set[str] = set()
    for stratum in strata:
        if len(stratum) < 2:
            continue
        order = rng.permutation(len(stratum))
        n_test = min(len(stratum) - 1, max(1, int(np.ceil(test_fraction * len(stratum)))))
        test_groups |= {stratum[j] for j in order[:n_test]}
    if not test_groups:  # too few to stratify: hold out any one
        test_groups = {groups[int(rng.integers(len(groups)))]}
    train = [s for s in seqs if key(s) not in test_groups]
    test = [s for s in seqs if key(s) in test_groups]
    return train, test


def _read(path: Path, flags: int) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise UserError(f"cannot read image {path} (missing or corrupt)")
    return img


def read_labels(seq: Sequence, frame: int, size: tuple[int, int]) -> np.ndarray:
    """Label PNG as (H, W, 4) uint8 in RGBA order, resized to ``size`` = (W, H) nearest."""
    lab = _read(seq.frame_path("labels", frame), cv2.IMREAD_UNCHANGED)
    if lab.ndim != 3 or lab.shape[2] != 4:
        raise UserError(f"{seq.frame_path('labels', frame)}: labels must be RGBA, got {lab.shape}")
    if (lab.shape[1], lab.shape[0]) != tuple(size):
        lab = cv2.resize(lab, tuple(size), interpolation=cv2.INTER_NEAREST)
    return lab[..., [2, 1, 0, 3]]  # cv2 decodes BGRA


def read_rgb(seq: Sequence, frame: int, size: tuple[int, int]) -> np.ndarray:
    """RGB PNG as (H, W, 3) uint8, resized to ``size`` = (W, H) (area filter when shrinking)."""
    img = _read(seq.frame_path("rgb", frame), cv2.IMREAD_COLOR)
    if (img.shape[1], img.shape[0]) != tuple(size):
        shrink = img.shape[1] > size[0]
        img = cv2.resize(img, tuple(size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return img[..., ::-1]


def target_of(labels: np.ndarray, task: str) -> np.ndarray:
    """(H, W) bool: visible liquid (detection) or all liquid (tracking)."""
    if task == "detection":
        return labels[..., 3] == VISIBLE_LIQUID
    return labels[..., 2] > 0


def tracking_input(labels: np.ndarray) -> np.ndarray:
    """(4, H, W) float32 one-hot of the visible class, channels as TRACKING_CLASSES."""
    a = labels[..., 3]
    return np.stack([a == c for c in TRACKING_CLASSES]).astype(np.float32)


def load_frame(seq: Sequence, frame: int, task: str,
               size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(input (C, H, W) float32, target (H, W) bool) of one frame."""
    labels = read_labels(seq, frame, size)
    if task == "detection":
        x = np.ascontiguousarray(read_rgb(seq, frame, size).transpose(2, 0, 1), np.float32)
        x = x / 255.0 - 0.5  # centred for the first ReLU layer
    else:
        x = tracking_input(labels)
    return x, target_of(labels, task)


def load_frames(seq: Sequence, frames: range, task: str,
                size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(inputs (n, C, H, W) float32, targets (n, H, W) bool) of consecutive frames."""
    xs, ys = zip(*(load_frame(seq, k, task, size) for k in frames), strict=True)
    return np.stack(xs), np.stack(ys)


def target_statistics(seqs: list[Sequence], task: str, size: tuple[int, int], n_frames: int,
                      seed: int) -> tuple[np.ndarray, float]:
    """(per-pixel positive rate (H, W) float32, overall positive fraction) over up to
    ``n_frames`` frames drawn evenly from ``seqs`` (all frames if there are fewer)."""
    pairs = [(s, k) for s in seqs for k in range(s.frames)]
    rng = np.random.default_rng(seed)
    if len(pairs) > n_frames:
        pairs = [pairs[j] for j in np.sort(rng.choice(len(pairs), n_frames, replace=False))]
    total = np.zeros((size[1], size[0]), np.float64)
    for s, k in pairs:
        total += target_of(read_labels(s, k, size), task)
    prior = (total / len(pairs)).astype(np.float32)
    return prior, float(prior.mean())


class ClipDataset(Dataset):
    """Random clips: sample ``i`` -> {"x": (L, C, h, w), "y": (L, 1, h, w), "prev": (1, h, w)}.

    ``x`` are inputs, ``y`` the targets of every clip frame and ``prev`` the target of
    the frame before the clip (zeros when the clip starts at frame 0): the lstm's first
    recurrent input in training. ``pad_start`` lets a clip end before frame L-1 by
    repeating frame 0 (the mfcnn's view of a sequence's start); otherwise clips lie
    inside the sequence (clamped to its length). With ``crop`` = (w, h), the clip is
    cut to a window around a positive pixel of its last target, when one is found in
    a few draws. Its length is nominal (2**31 - 1): samplers pick the indices.
    """

    def __init__(self, seqs: list[Sequence], task: str, size: tuple[int, int], clip_len: int,
                 seed: int, rank: int = 0, pad_start: bool = False,
                 crop: tuple[int, int] | None = None, tries: int = 20):
        if not seqs:
            raise UserError("no training sequences")
        self.seqs, self.task, self.size = seqs, task, tuple(size)
        self.clip_len, self.seed, self.rank = clip_len, seed, rank
        self.pad_start, self.crop, self.tries = pad_start, crop, tries
        lengths = np.array([s.frames for s in seqs], np.float64)
        self.weights = lengths / lengths.sum()  # every frame equally likely

    def __len__(self) -> int:
        return 2**31 - 1

    def _clip(self, rng: np.random.Generator) -> tuple[Sequence, list[int], int]:
        seq = self.seqs[rng.choice(len(self.seqs), p=self.weights)]
        n = self.clip_len
        if self.pad_start or seq.frames < n:
            end = int(rng.integers(0, seq.frames)) if self.pad_start else seq.frames - 1
            frames = [max(0, end - n + 1 + j) for j in range(n)]
            frames = [min(f, seq.frames - 1) for f in frames]
        else:
            start = int(rng.integers(0, seq.frames - n + 1))
            frames = list(range(start, start + n))
        return seq, frames, frames[0] - 1

    def _window(self, target: np.ndarray, rng: np.random.Generator) -> tuple[int, int] | None:
        ys, xs = np.nonzero(target)
        if len(ys) == 0:
            return None
        j = int(rng.integers(len(ys)))
        cw, ch = self.crop
        # the positive pixel lands anywhere in the middle half of the window
        x0 = xs[j] - int(rng.integers(cw // 4, cw - cw // 4))
        y0 = ys[j] - int(rng.integers(ch // 4, ch - ch // 4))
        w, h = self.size
        return int(np.clip(x0, 0, max(0, w - cw))), int(np.clip(y0, 0, max(0, h - ch)))

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng([self.seed, self.rank, int(i)])
        for attempt in range(self.tries if self.crop else 1):
            seq, frames, before = self._clip(rng)
            xs, ys = load_frames(seq, frames, self.task, self.size)
            if self.crop is None:
                break
            window = self._window(ys[-1], rng)
            if window is not None or attempt == self.tries - 1:
                break
        prev = (target_of(read_labels(seq, before, self.size), self.task) if before >= 0
                else np.zeros(ys.shape[1:], bool))
        if self.crop is not None:
            cw, ch = self.crop
            if window is None:  # no liquid found: a random window
                w, h = self.size
                window = (int(rng.integers(0, max(1, w - cw + 1))), int(rng.integers(0, max(1, h - ch + 1))))
            x0, y0 = window
            xs = xs[..., y0 : y0 + ch, x0 : x0 + cw]
            ys = ys[..., y0 : y0 + ch, x0 : x0 + cw]
            prev = prev[y0 : y0 + ch, x0 : x0 + cw]
        return {
            "x": torch.from_numpy(np.ascontiguousarray(xs)),  # (L, C, h, w)
            "y": torch.from_numpy(ys[:, None].astype(np.float32)),  # (L, 1, h, w)
            "prev": torch.from_numpy(prev[None].astype(np.float32)),  # (1, h, w)
        }


class IndexRange(Sampler):
    """Yields ``start, start+1, ..., stop-1``: sample indices of one training phase."""

    def __init__(self, start: int, stop: int):
        self.start, self.stop = start, stop

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.start, self.stop))

    def __len__(self) -> int:
        return self.stop - self.start


def worker_init(_worker_id: int) -> None:
    """DataLoader workers decode with one OpenCV thread each (the cores are the workers)."""
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
