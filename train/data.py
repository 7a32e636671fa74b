"""Datasets over a pourgen dataset: sequences from ``index.jsonl``, frames decoded from
``renders/<id>/{rgb,labels}/%05d.png`` (layouts in docs/dev/CONTRACTS.md).

Two tasks, as in the paper:

- ``detection``: the RGB image (resized to ``size``, area/linear filter, scaled to
  [-0.5, 0.5]) in, visible liquid (labels A == 3) out;
- ``tracking``: the segmented image in, 4 one-hot channels from labels A (pourer
  visible, target visible, liquid visible, background), all liquid out, visible or
  hidden (labels B > 0). Labels are shrunk by area (:func:`shrink_labels`): a pixel
  of the smaller grid is liquid (pourer, target) where at least half of its area is,
  and its visible class is the one covering most of it; nearest neighbour, which picks
  one source pixel of each block, turned a stream a few pixels wide into speckle.

Frames are decoded once into a memory-mapped cache (:class:`FrameStore`). The cnn and
mfcnn train on clips of 1 or ``frames`` frames (:class:`ClipDataset`), optionally
cropped around a positive pixel of the last frame's target for pre-training; the lstm
on whole sequences played from frame 0 in chunks (:class:`SequenceStreams`), as it is
tested. Sample ``i`` (step ``s``) is a pure function of (seed, rank, i), so a resumed
run sees the same data it would have seen.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from pourgen.errors import UserError
from pourgen.records import INDEX_NAME, VISIBLE_LIQUID, VISIBLE_NONE, VISIBLE_POURER, DatasetIndex, inside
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
        """The frame's PNG, refused (RecordError) where a symlink leads out of the record."""
        return inside(self.path, f"{kind}/{frame:05d}.png", "record file")


def read_sequences(dataset_dir: Path) -> list[Sequence]:
    """The sequences of ``dataset_dir``'s index, sorted by render id (an index entry that
    leads outside the dataset folder is refused: :meth:`DatasetIndex.entries`)."""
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


def sequence_fps(seqs: list[Sequence]) -> float | None:
    """Frames per second of the sequences (their render records' ``fps``: the
    simulation's over the frame stride), None if a record does not say. A UserError if
    two sequences differ (a time span in frames would then mean two durations)."""
    from pourgen.records import read_json

    rates = set()
    for s in seqs:
        meta = s.path / "meta.json"
        fps = read_json(meta).get("fps") if meta.is_file() else None
        if fps is None:
            return None
        rates.add(round(float(fps), 6))
    if len(rates) > 1:
        raise UserError(f"the dataset's sequences run at different frame rates ({sorted(rates)} fps)")
    return rates.pop() if rates else None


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


def fixed_split(seqs: list[Sequence], val_sims: tuple[str, ...], test_sims: tuple[str, ...]
                ) -> tuple[list[Sequence], list[Sequence], list[Sequence]]:
    """(train, validation, test) by simulation, as a config fixes it: the sequences of
    the simulations ``val_sims`` and ``test_sims`` name (ids or shell patterns such as
    ``"cup-*-slow"``), the rest for training. A name that matches no simulation, or a
    simulation on two sides, is a UserError: a sealed test set cannot be guessed at."""
    from fnmatch import fnmatchcase

    sims = sorted({s.sim_id for s in seqs})

    def side(names: tuple[str, ...], what: str) -> set[str]:
        chosen: set[str] = set()
        for name in names:
            hit = {sim for sim in sims if fnmatchcase(sim, name)}
            if not hit:
                raise UserError(f"data.{what} names {name!r}, which matches none of the dataset's "
                                f"{len(sims)} simulations")
            chosen |= hit
        return chosen

    val, test = side(val_sims, "val_sims"), side(test_sims, "test_sims")
    both = val & test
    if both:
        raise UserError(f"simulation {sorted(both)[0]} is named in both data.val_sims and data.test_sims")
    train = [s for s in seqs if s.sim_id not in val | test]
    if not train:
        raise UserError("data.val_sims and data.test_sims leave no simulation to train on")
    return (train, [s for s in seqs if s.sim_id in val], [s for s in seqs if s.sim_id in test])


def _read(path: Path, flags: int) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise UserError(f"cannot read image {path} (missing or corrupt)")
    return img


def shrink_labels(lab: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """RGBA labels (H, W, 4) uint8 at ``size`` = (W, H): each of R, G, B (pourer, target,
    liquid; > 0 where present) is set (255) where it covers at least half of the new
    pixel's area, and A (the visible class) is visible liquid where that covers at least
    half of it, else the class covering most of it (the lower class value on a tie).
    Growing, nearest neighbour (every new pixel lies in one old)."""
    if (lab.shape[1], lab.shape[0]) == tuple(size):
        return lab
    if size[0] > lab.shape[1] or size[1] > lab.shape[0]:
        return cv2.resize(lab, tuple(size), interpolation=cv2.INTER_NEAREST)
    out = np.empty((size[1], size[0], 4), np.uint8)
    for c in range(3):
        share = cv2.resize((lab[..., c] > 0).astype(np.float32), tuple(size), interpolation=cv2.INTER_AREA)
        out[..., c] = np.where(share >= 0.5 - 1e-6, 255, 0)
    classes = np.unique(lab[..., 3])
    shares = np.stack([cv2.resize((lab[..., 3] == v).astype(np.float32), tuple(size),
                                  interpolation=cv2.INTER_AREA) for v in classes])
    out[..., 3] = classes[np.argmax(shares, axis=0)]
    if VISIBLE_LIQUID in classes:  # visible liquid where at least half of the pixel is
        liquid = shares[int(np.flatnonzero(classes == VISIBLE_LIQUID)[0])] >= 0.5 - 1e-6
        out[..., 3][liquid] = VISIBLE_LIQUID
    return out


def read_labels(seq: Sequence, frame: int, size: tuple[int, int]) -> np.ndarray:
    """Label PNG as (H, W, 4) uint8 in RGBA order, shrunk to ``size`` = (W, H) by area
    (:func:`shrink_labels`)."""
    lab = _read(seq.frame_path("labels", frame), cv2.IMREAD_UNCHANGED)
    if lab.ndim != 3 or lab.shape[2] != 4:
        raise UserError(f"{seq.frame_path('labels', frame)}: labels must be RGBA, got {lab.shape}")
    return shrink_labels(lab[..., [2, 1, 0, 3]], size)  # cv2 decodes BGRA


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


class FrameStore:
    """Every frame of a task at one input size, decoded from the PNGs once.

    Per sequence, three arrays are cached as ``.npy`` files under ``cache_dir``
    (``<dataset>/.cache/train/<task>-<W>x<H>/`` by default) and read memory-mapped, so
    runs, DataLoader workers and evaluations share one decoded copy:
    ``<id>.visible.npy`` (n, H, W) uint8 the visible class (labels A),
    ``<id>.target.npy`` (n, H, W) bool the task's target, and for detection
    ``<id>.rgb.npy`` (n, H, W, 3) uint8. A file appears whole or not at all (written
    to a temporary name, then renamed), so concurrent runs can build the same cache.
    """

    def __init__(self, task: str, size: tuple[int, int], cache_dir: Path | None = None,
                 threads: int = 2):
        if task not in TASKS:
            raise UserError(f"unknown task {task!r}: allowed tasks are {', '.join(TASKS)}")
        self.task, self.size, self.threads = task, (int(size[0]), int(size[1])), threads
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self._arrays: dict[str, dict[str, np.ndarray]] = {}

    @classmethod
    def for_dataset(cls, dataset_dir: Path, task: str, size: tuple[int, int],
                    threads: int = 2) -> "FrameStore":
        # ("area": labels shrunk by area; caches of the nearest-neighbour labels are left alone)
        folder = Path(dataset_dir) / ".cache" / "train" / f"{task}-{size[0]}x{size[1]}-area"
        return cls(task, size, folder, threads)

    def __getstate__(self) -> dict:
        # DataLoader workers get the store without its arrays and map the cache themselves
        return {**self.__dict__, "_arrays": {}}

    def _names(self) -> tuple[str, ...]:
        return ("visible", "target", "rgb") if self.task == "detection" else ("visible", "target")

    def _decode(self, seq: Sequence) -> dict[str, np.ndarray]:
        def one(k: int) -> tuple[np.ndarray, ...]:
            labels = read_labels(seq, k, self.size)
            out = (labels[..., 3], target_of(labels, self.task))
            return out + ((read_rgb(seq, k, self.size),) if self.task == "detection" else ())

        from concurrent.futures import ThreadPoolExecutor  # cv2 decodes without the GIL

        with ThreadPoolExecutor(max(1, self.threads)) as pool:
            frames = list(pool.map(one, range(seq.frames)))
        return {name: np.ascontiguousarray(np.stack([f[j] for f in frames]))
                for j, name in enumerate(self._names())}

    def arrays(self, seq: Sequence) -> dict[str, np.ndarray]:
        """{"visible", "target"[, "rgb"]} of ``seq``: every frame, decoded once."""
        got = self._arrays.get(seq.render_id)
        if got is not None:
            return got
        paths = {n: self.cache_dir / f"{seq.render_id}.{n}.npy" for n in self._names()} \
            if self.cache_dir is not None else {}
        if paths and all(p.is_file() for p in paths.values()):
            try:
                got = {n: np.load(p, mmap_mode="r") for n, p in paths.items()}
            except (OSError, ValueError):
                got = None  # a foreign or damaged cache file: decode again
            if got is not None and any(a.shape[0] != seq.frames for a in got.values()):
                got = None
        if got is None:
            got = self._decode(seq)
            if paths:
                self.cache_dir.mkdir(parents=True, exist_ok=True)
                for n, p in paths.items():
                    tmp = p.with_name(f"{p.name}.{os.getpid()}.tmp")
                    with open(tmp, "wb") as f:
                        np.save(f, got[n])
                    os.replace(tmp, p)
        self._arrays[seq.render_id] = got
        return got

    def frames(self, seq: Sequence, frames: list[int] | range) -> tuple[np.ndarray, np.ndarray]:
        """(inputs (n, C, H, W) float32, targets (n, H, W) bool) of ``frames`` of ``seq``,
        as :func:`load_frame` gives them."""
        a = self.arrays(seq)
        idx = np.asarray(list(frames), np.int64)
        if self.task == "detection":
            x = a["rgb"][idx].transpose(0, 3, 1, 2).astype(np.float32) / 255.0 - 0.5
        else:
            vis = a["visible"][idx]
            x = np.stack([vis == c for c in TRACKING_CLASSES], axis=1).astype(np.float32)
        return np.ascontiguousarray(x), np.asarray(a["target"][idx])

    def visible_liquid(self, seq: Sequence) -> np.ndarray:
        """(n, H, W) bool: the liquid a camera sees in every frame of ``seq``."""
        return np.asarray(self.arrays(seq)["visible"]) == VISIBLE_LIQUID


def target_prior(store: FrameStore, seqs: list[Sequence]) -> tuple[np.ndarray, float]:
    """(per-pixel positive rate (H, W) float32, overall positive fraction) over every
    frame of ``seqs``."""
    total = np.zeros((store.size[1], store.size[0]), np.float64)
    n = 0
    for s in seqs:
        t = store.arrays(s)["target"]
        total += np.asarray(t).sum(0)
        n += t.shape[0]
    prior = (total / max(n, 1)).astype(np.float32)
    return prior, float(prior.mean())


class ClipDataset(Dataset):
    """Random clips: sample ``i`` -> {"x": (L, C, h, w), "y": (L, 1, h, w)}.

    ``x`` are inputs, ``y`` the targets of every clip frame. ``pad_start`` lets a clip
    end before frame L-1 by repeating frame 0 (the mfcnn's view of a sequence's start);
    otherwise clips lie inside the sequence (clamped to its length). With ``crop`` =
    (w, h), the clip is cut to a window around a positive pixel of its last target, when
    one is found in a few draws. Its length is nominal (2**31 - 1): samplers pick the
    indices.
    """

    def __init__(self, store: FrameStore, seqs: list[Sequence], clip_len: int,
                 seed: int, rank: int = 0, pad_start: bool = False,
                 crop: tuple[int, int] | None = None, tries: int = 20):
        if not seqs:
            raise UserError("no training sequences")
        self.store, self.seqs, self.size = store, seqs, store.size
        self.clip_len, self.seed, self.rank = clip_len, seed, rank
        self.pad_start, self.crop, self.tries = pad_start, crop, tries
        lengths = np.array([s.frames for s in seqs], np.float64)
        self.weights = lengths / lengths.sum()  # every frame equally likely

    def __len__(self) -> int:
        return 2**31 - 1

    def _clip(self, rng: np.random.Generator) -> tuple[Sequence, list[int]]:
        seq = self.seqs[rng.choice(len(self.seqs), p=self.weights)]
        n = self.clip_len
        if self.pad_start or seq.frames < n:
            end = int(rng.integers(0, seq.frames)) if self.pad_start else seq.frames - 1
            frames = [max(0, end - n + 1 + j) for j in range(n)]
            frames = [min(f, seq.frames - 1) for f in frames]
        else:
            start = int(rng.integers(0, seq.frames - n + 1))
            frames = list(range(start, start + n))
        return seq, frames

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
            seq, frames = self._clip(rng)
            xs, ys = self.store.frames(seq, frames)
            if self.crop is None:
                break
            window = self._window(ys[-1], rng)
            if window is not None or attempt == self.tries - 1:
                break
        if self.crop is not None:
            cw, ch = self.crop
            if window is None:  # no liquid found: a random window
                w, h = self.size
                window = (int(rng.integers(0, max(1, w - cw + 1))), int(rng.integers(0, max(1, h - ch + 1))))
            x0, y0 = window
            xs = xs[..., y0 : y0 + ch, x0 : x0 + cw]
            ys = ys[..., y0 : y0 + ch, x0 : x0 + cw]
        return {
            "x": torch.from_numpy(np.ascontiguousarray(xs)),  # (L, C, h, w)
            "y": torch.from_numpy(ys[:, None].astype(np.float32)),  # (L, 1, h, w)
        }


class SequenceStreams:
    """The recurrent network's training data: whole sequences played from frame 0, as at test.

    ``lanes`` streams run side by side. Each plays training sequences one after
    another, every one from its first frame to its last (sequence ``e`` of lane ``l``
    drawn by (seed, rank, l, e), every sequence equally likely). The lanes form
    ``groups = lanes / batch`` groups of ``batch`` (lane ``l`` in group ``l % groups``),
    trained in turn: step ``s`` takes the next ``unroll`` frames of every lane of group
    ``s % groups``. The network carries each group's state and its own previous
    prediction from one of the group's steps to the next, and starts both from zeros
    where a new sequence begins (``start``), as it does at test. Lane ``l`` starts
    ``l / lanes`` of the way into its first sequence (its state warmed up on the frames
    before, :meth:`warmup`), so the lanes do not all see a sequence's same phase. With
    one group, consecutive steps see the same ``batch`` pours advance by ``unroll``
    frames, so a stretch without liquid in a few pours drives many updates in a row;
    more groups spread consecutive steps over ``lanes`` pours at no cost per step.
    Step ``s`` is a pure function of (seed, rank, s), so a resumed run sees the same data.
    """

    def __init__(self, store: FrameStore, seqs: list[Sequence], lanes: int, unroll: int,
                 seed: int, rank: int = 0, batch: int | None = None):
        if not seqs:
            raise UserError("no training sequences")
        batch = lanes if batch is None else batch
        if batch < 1 or lanes % batch:
            raise UserError(f"{lanes} sequence streams cannot be trained {batch} at a time "
                            "(optim.streams must be a multiple of optim.batch)")
        self.store, self.seqs, self.lanes, self.unroll = store, seqs, lanes, unroll
        self.per_step, self.groups = batch, lanes // batch
        self.seed, self.rank = seed, rank
        self._episodes: list[list[int]] = [[] for _ in range(lanes)]  # sequence per episode
        self._ends: list[list[int]] = [[] for _ in range(lanes)]  # stream position after each

    def _episode(self, lane: int, e: int) -> int:
        while len(self._episodes[lane]) <= e:
            k = len(self._episodes[lane])
            j = int(np.random.default_rng([self.seed, self.rank, lane, k]).integers(len(self.seqs)))
            end = (self._ends[lane][-1] if self._ends[lane] else 0) + self.seqs[j].frames
            self._episodes[lane].append(j)
            self._ends[lane].append(end)
        return self._episodes[lane][e]

    def offset(self, lane: int) -> int:
        """Stream position of lane ``lane`` at step 0: a share of its first sequence."""
        return (self.seqs[self._episode(lane, 0)].frames * lane) // self.lanes

    def _at(self, lane: int, pos: int) -> tuple[int, int]:
        """(sequence index, frame) at stream position ``pos`` of ``lane``."""
        e = 0
        while True:
            j = self._episode(lane, e)
            if pos < self._ends[lane][e]:
                return j, pos - (self._ends[lane][e] - self.seqs[j].frames)
            e += 1

    def _lane_frames(self, lane: int, first: int, n: int) -> dict[str, np.ndarray]:
        pieces, starts, pos = [], [], first
        while pos < first + n:
            j, k = self._at(lane, pos)
            take = min(first + n - pos, self.seqs[j].frames - k)
            x, y = self.store.frames(self.seqs[j], range(k, k + take))
            pieces.append((x, y))
            starts += [k == 0] + [False] * (take - 1)
            pos += take
        return {"x": np.concatenate([p[0] for p in pieces]),
                "y": np.concatenate([p[1] for p in pieces]), "start": np.array(starts)}

    def group(self, g: int) -> list[int]:
        """The lanes of group ``g``, trained together at steps ``g``, ``g + groups``, ..."""
        return list(range(g, self.lanes, self.groups))

    def batch(self, step: int) -> dict[str, torch.Tensor]:
        """{"x": (B, U, C, H, W), "y": (B, U, 1, H, W), "start": (B, U) bool, "group": int}
        of ``step``: the next ``unroll`` frames of each lane of group ``step % groups``."""
        g, turn = step % self.groups, step // self.groups
        lanes = [self._lane_frames(l, self.offset(l) + turn * self.unroll, self.unroll)
                 for l in self.group(g)]
        return {"x": torch.from_numpy(np.stack([d["x"] for d in lanes])),
                "y": torch.from_numpy(np.stack([d["y"] for d in lanes])[:, :, None].astype(np.float32)),
                "start": torch.from_numpy(np.stack([d["start"] for d in lanes])), "group": g}

    def warmup(self, g: int = 0) -> dict[str, torch.Tensor]:
        """The frames before step 0 of every lane of group ``g``, as one batch padded at
        the front: {"x": (B, W, C, H, W), "start": (B, W) bool} with W the largest offset
        (0: nothing to warm up). A lane with a shorter warm-up is padded with copies of its
        first frame and starts (``start``) where its sequence does, so its padding is
        forgotten."""
        lanes = self.group(g)
        width = max(self.offset(l) for l in lanes)
        xs, starts = [], []
        for lane in lanes:
            n = self.offset(lane)
            seq = self.seqs[self._episode(lane, 0)]
            x, _ = self.store.frames(seq, [0] * (width - n) + list(range(n)))
            start = np.zeros(width, bool)
            if width:
                start[width - n if n else 0] = True
            xs.append(x)
            starts.append(start)
        return {"x": torch.from_numpy(np.stack(xs)), "start": torch.from_numpy(np.stack(starts))}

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
