"""Training runs: pre-training on crops, then full images, as in the paper.

- ``cnn`` and ``mfcnn``: ``optim.crop_steps`` iterations on crops around visible
  liquid (the task's target), then ``optim.full_steps`` on full images. The crop-phase
  weights are kept as ``crop.pt``.
- ``lstm``: initialised from a crop-trained ``cnn``'s trained (not averaged) weights
  (``optim.init_from``, or one trained first under ``OUT/cnn_crop``), then
  ``optim.full_steps`` iterations as it is tested:
  ``optim.streams`` lanes each play whole training sequences from frame 0
  (:class:`train.data.SequenceStreams`), ``optim.batch`` of them (a group) trained per
  iteration in turn, ``optim.unroll`` frames each; each group's LSTM state and the
  network's own previous prediction are carried (detached) from one of its iterations
  to the next and zeroed where a sequence starts. Gradients flow through
  ``optim.unroll`` steps; the state spans whole sequences.

The loss is binary cross-entropy on logits with ``pos_weight`` = (1 - p) / p (p: the
training split's positive pixel rate) unless set. With ``optim.average``, checkpoints
hold an exponential moving average of the weights (what evaluation and the lstm's
initialisation read; the trained weights ride along for resuming). Checkpoints (``last.pt`` every
``optim.checkpoint_every`` iterations, ``final.pt`` at the end) carry the resolved
config, the split, the phase and the iteration (and the lstm's carried state), as
tensors and plain data that load without running code (:mod:`train.checkpoint`), and
resume exactly: sample ``i`` of a phase is a pure function of (seed, rank, i); a resumed
run may change only the keys :data:`RESUME_RULES` names. They carry the training wall
time summed over every call (``wall_time_s``). With
``optim.snapshot_every``, the full phase also keeps its weights every that many
iterations as ``OUT/snapshots/full_<step>.pt``, for the curve of test AP over training.
The split (:func:`split_of`) is the one the config fixes by simulation
(``data.val_sims``, ``data.test_sims``: a sealed test set, the same for every seed) or
drawn by the seed. With ``data.val_fraction`` (or ``data.val_sims``), a validation set is
held out of the training simulations: each snapshot (and the last weights, kept as a snapshot too) is scored
there (AP at slack 0, ``OUT/val.json``), and ``final.pt`` holds the best-scoring one, so
the number of iterations a network is scored at is chosen without the test set.
Frames are decoded once into the dataset's cache (:class:`train.data.FrameStore`).
TensorBoard logs go to ``OUT/tb``. When launched by ``torchrun`` (WORLD_SIZE > 1) the
model is wrapped in DistributedDataParallel and only rank 0 writes.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator, Mapping

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader

from pourgen import __version__
from pourgen.errors import UserError
from pourgen.records import read_json, write_json
from train.checkpoint import CHECKPOINT_FORMAT, load_checkpoint
from train.checkpoint import save_checkpoint as _save
from train.config import (
    Overrides,
    TrainConfig,
    build_network,
    config_from_dict,
    config_to_dict,
    load_train_config,
    resolve_time_spans,
)
from train.data import (
    ClipDataset,
    FrameStore,
    IndexRange,
    Sequence,
    SequenceStreams,
    fixed_split,
    read_sequences,
    sequence_fps,
    split_sequences,
    target_prior,
    worker_init,
)
from train.models import MODELS
from train.scoring import validation_ap

log = logging.getLogger("train")

TAKEN = "taken"  # the resumed run goes on with the value given now
KEPT = "kept"  # the resumed run keeps its checkpoint's value
#: how a resumed run treats a config key whose value differs from its checkpoint's: a
#: resumed run may change only how long it trains and how it reports and runs; a change
#: of any other key is refused
RESUME_RULES: dict[str, str] = {
    "optim.crop_steps": TAKEN,  # how long it trains
    "optim.full_steps": TAKEN,
    "optim.log_every": TAKEN,  # how often it reports, saves and keeps snapshots
    "optim.checkpoint_every": TAKEN,
    "optim.snapshot_every": TAKEN,
    "data.workers": TAKEN,  # where it runs
    "device": TAKEN,
    "threads": TAKEN,
    "optim.init_from": KEPT,  # the weights it started from are the ones it was trained from
}
#: the keys of :data:`RESUME_RULES` that change what a finished run would have become
#: (how long it trains, which snapshots it could choose from): a finished run trained
#: with other values is not reused
FINISHED_RULES = ("optim.crop_steps", "optim.full_steps", "optim.snapshot_every")


@dataclass(frozen=True)
class Dist:
    """Where this process runs: rank, world size, torch device."""

    rank: int
    world: int
    device: torch.device
    owns_group: bool = False  # this call started the process group and ends it

    @property
    def main(self) -> bool:
        return self.rank == 0


def _setup_dist(cfg: TrainConfig) -> Dist:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    want_cuda = cfg.device == "cuda" or (cfg.device == "auto" and torch.cuda.is_available())
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise UserError("device = cuda but no CUDA device is available (use device = auto or cpu)")
    if world > 1:
        owns = not dist.is_initialized()
        if owns:
            dist.init_process_group("nccl" if want_cuda else "gloo")
        local = int(os.environ.get("LOCAL_RANK", "0"))
        device = torch.device(f"cuda:{local}") if want_cuda else torch.device("cpu")
        if want_cuda:
            torch.cuda.set_device(device)
        return Dist(dist.get_rank(), world, device, owns)
    return Dist(0, 1, torch.device("cuda") if want_cuda else torch.device("cpu"))


Carry = tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor]  # ((h, c), previous prediction)
Carries = list["Carry | None"]  # one per group of lanes (SequenceStreams.group)


def _loss(model: nn.Module, kind: str, batch: dict[str, torch.Tensor], criterion: nn.Module,
          device: torch.device) -> torch.Tensor:
    """The loss of a cnn (frame) or mfcnn (window) clip batch."""
    x = batch["x"].to(device, non_blocking=True)  # (B, L, C, h, w)
    y = batch["y"].to(device, non_blocking=True)  # (B, L, 1, h, w)
    if kind == "frame":
        return criterion(model(x[:, -1]), y[:, -1])  # (B, 1, h, w)
    return criterion(model(x), y[:, -1])  # last frame of the window


def recurrent_loss(model: nn.Module, batch: dict[str, torch.Tensor], carry: Carry | None,
                   criterion: nn.Module, device: torch.device) -> tuple[torch.Tensor, Carry]:
    """The loss of one chunk of each lane of a group (:meth:`SequenceStreams.batch`), fed
    the state and previous prediction ``carry`` left by the group's chunk before (None =
    zeros); returns it with the carry for the group's next chunk, detached (gradients
    stop at chunk edges)."""
    x = batch["x"].to(device, non_blocking=True)  # (B, U, C, h, w)
    y = batch["y"].to(device, non_blocking=True)  # (B, U, 1, h, w)
    start = batch["start"].to(device, non_blocking=True)  # (B, U) bool
    state, prev = carry if carry is not None else (None, None)
    logits, state, prev = model(x, prev, state, start=start, return_state=True)
    return criterion(logits, y), ((state[0].detach(), state[1].detach()), prev.detach())


@torch.no_grad()
def warm_carry(model: nn.Module, streams: SequenceStreams, device: torch.device) -> Carries:
    """The carries at step 0, per group: every lane run over the frames before its offset."""
    out: Carries = []
    for g in range(streams.groups):
        w = streams.warmup(g)
        if w["x"].shape[1] == 0:
            out.append(None)
            continue
        _, state, prev = model(w["x"].to(device), start=w["start"].to(device), return_state=True)
        out.append((state, prev))
    return out


def _carry_to_cpu(carries: Carries | None) -> list[dict[str, torch.Tensor] | None] | None:
    if carries is None:
        return None
    return [None if c is None else {"h": c[0][0].cpu(), "c": c[0][1].cpu(), "prev": c[1].cpu()}
            for c in carries]


def _carry_from(stored: list[Mapping[str, torch.Tensor] | None] | None, device: torch.device) -> Carries:
    return [None if c is None else ((c["h"].to(device), c["c"].to(device)), c["prev"].to(device))
            for c in stored or []]


def _diff(stored: dict[str, Any], given: dict[str, Any], prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(stored) | set(given)):
        a, b = stored.get(k), given.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            keys += _diff(a, b, f"{prefix}{k}.")
        elif a != b:
            keys.append(f"{prefix}{k}")
    return keys


def resumed_config(ckpt: Mapping[str, Any], cfg: TrainConfig, model: str, task: str, where: Path
                   ) -> TrainConfig:
    """The config a run resumed from ``ckpt`` (read from ``where``) goes on with, given
    ``cfg`` now: the checkpoint's, with the keys :data:`RESUME_RULES` takes from ``cfg``;
    a UserError when ``cfg`` changes any other key, or the network or the task."""
    given = config_to_dict(cfg)
    changed = _diff(ckpt["config"], given)
    refused = [k for k in changed if k not in RESUME_RULES]
    if refused or (ckpt["model"], ckpt["task"]) != (model, task):
        raise UserError(f"cannot resume {where}: it was a {ckpt['model']} {ckpt['task']} run and "
                        f"differs in {', '.join(refused) or 'model/task'}")
    merged = config_to_dict(config_from_dict(ckpt["config"]))
    for key in changed:
        if RESUME_RULES[key] == TAKEN:
            *sections, name = key.split(".")
            node, value = merged, given
            for section in sections:
                node, value = node[section], value[section]
            node[name] = value[name]
    return config_from_dict(merged)


def check_finished(ckpt: Mapping[str, Any], cfg: TrainConfig, model: str, task: str, where: Path) -> None:
    """A UserError unless the finished run ``ckpt`` (read from ``where``) is what
    training ``model`` on ``task`` with ``cfg`` would give: the same network and task and
    every key the same but how it reported and ran (:data:`RESUME_RULES` less
    :data:`FINISHED_RULES`)."""
    changed = _diff(ckpt["config"], config_to_dict(cfg))
    refused = [k for k in changed if k not in RESUME_RULES or k in FINISHED_RULES]
    if refused or (ckpt["model"], ckpt["task"]) != (model, task):
        raise UserError(f"{where} is a finished {ckpt['model']} {ckpt['task']} run that differs in "
                        f"{', '.join(refused) or 'model/task'}: train into another folder, or remove "
                        "the run to train it again")


def train(config: Path | str | Mapping[str, Any] | None, dataset_dir: Path, out_dir: Path,
          model: str, task: str, overrides: Overrides | list[str] | None = None,
          resume: bool = False, label: str = "") -> Path:
    """Train network ``model`` on ``task`` over ``dataset_dir``; returns ``OUT/final.pt``.

    ``config``: a TOML path, a mapping, or None (defaults); ``overrides``: by dotted key,
    as ``--set`` texts or as :func:`train.config.parse_sets` parsed them; time spans in
    seconds (``model.window_s``, ``optim.unroll_s``) are converted to frames at the
    dataset's frame rate. With ``resume``, continues from ``OUT/last.pt`` (a finished run
    returns at once where it was trained as asked, :func:`check_finished`;
    :data:`RESUME_RULES` says what may change); without it, an
    ``out_dir`` that already holds a run is an error. ``label``: the name the run is
    scored under (default ``model``; e.g. ``cnn_frames``, a cnn given the lstm's labelled
    frames per update).
    """
    if model not in MODELS:
        raise UserError(f"unknown model {model!r}: allowed models are {', '.join(MODELS)}")
    cfg = load_train_config(config, task, overrides)
    cfg = resolve_time_spans(cfg, sequence_fps(read_sequences(dataset_dir)))
    out_dir = Path(out_dir)
    final, last = out_dir / "final.pt", out_dir / "last.pt"
    ckpt = None
    if resume and final.is_file():
        check_finished(load_checkpoint(final), cfg, model, task, final)
        return final
    if resume and last.is_file():
        ckpt = load_checkpoint(last)
        cfg = resumed_config(ckpt, cfg, model, task, last)
    elif not resume and (final.is_file() or last.is_file()):
        raise UserError(f"{out_dir} already holds a training run: resume it or choose another output")
    return _run(cfg, Path(dataset_dir), out_dir, model, task, ckpt, label or model)


def split_of(cfg: TrainConfig, seqs: list) -> tuple[list, list, list]:
    """(train, validation, test) sequences of ``cfg``: the simulations ``data.val_sims``
    / ``data.test_sims`` name when the config fixes them, else drawn by the seed
    (``data.test_fraction``, then ``data.val_fraction`` of the rest)."""
    if cfg.data.test_sims or cfg.data.val_sims:
        train_seqs, val_seqs, test_seqs = fixed_split(seqs, cfg.data.val_sims, cfg.data.test_sims)
        if not test_seqs:
            raise UserError("data.val_sims without data.test_sims: fix both or neither")
    else:
        train_seqs, test_seqs = split_sequences(seqs, cfg.data.test_fraction, cfg.data.split_by, cfg.seed)
        val_seqs = []
        if cfg.data.val_fraction > 0:
            train_seqs, val_seqs = split_sequences(train_seqs, cfg.data.val_fraction,
                                                   cfg.data.split_by, cfg.seed + 1)
    if val_seqs and not cfg.optim.snapshot_every:
        raise UserError("a validation set (data.val_fraction or data.val_sims) needs "
                        "optim.snapshot_every > 0: the snapshots are what it chooses between")
    return train_seqs, val_seqs, test_seqs


@dataclass(frozen=True)
class Split:
    """The sequences a run trains on, chooses its weights by and is tested on."""

    train: list[Sequence]
    val: list[Sequence]
    test: list[Sequence]

    def ids(self) -> dict[str, list[str]]:
        return {"train": [s.render_id for s in self.train], "test": [s.render_id for s in self.test],
                "val": [s.render_id for s in self.val]}


def _run_split(cfg: TrainConfig, dataset_dir: Path, ckpt: Mapping[str, Any] | None) -> Split:
    """The run's split: :func:`split_of` for a new run; a resumed run keeps its own, even
    if the dataset has grown (a UserError if one of its sequences is gone)."""
    seqs = read_sequences(dataset_dir)
    split = Split(*split_of(cfg, seqs))
    if ckpt is None:
        return split
    by_id = {s.render_id: s for s in seqs}
    kept = ckpt["split"]["train"] + ckpt["split"]["test"] + ckpt["split"].get("val", [])
    lost = [i for i in kept if i not in by_id]
    if lost:
        raise UserError(f"cannot resume: sequence {lost[0]} of the run's split is not in {dataset_dir}")
    return Split(*([by_id[i] for i in ckpt["split"].get(side, [])] for side in ("train", "val", "test")))


def _phases(cfg: TrainConfig, kind: str) -> list[tuple[str, int, int, tuple[int, ...] | None]]:
    """(phase, steps, batch, crop size) of each phase in order: crops, then full images
    (the lstm only the latter: it starts from the crop-trained cnn instead)."""
    phases = [("crop", cfg.optim.crop_steps, cfg.optim.crop_batch, tuple(cfg.data.crop_size)),
              ("full", cfg.optim.full_steps, cfg.optim.batch, None)]
    return phases[1:] if kind == "recurrent" else phases


def _run(cfg: TrainConfig, dataset_dir: Path, out_dir: Path, name: str, task: str,
         ckpt: dict[str, Any] | None, label: str = "") -> Path:
    """Train (or go on training, from ``ckpt``) through every phase; returns ``final.pt``."""
    torch.set_num_threads(cfg.threads)
    where = _setup_dist(cfg)
    split = _run_split(cfg, dataset_dir, ckpt)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = FrameStore.for_dataset(dataset_dir, task, tuple(cfg.data.size), cfg.threads)
    for s in split.train:  # decode (or map) every training frame once, before any worker forks
        store.arrays(s)
    init_from = ""
    if MODELS[name].kind == "recurrent":
        init_from = cfg.optim.init_from or ""
        if not init_from:  # the paper: the lstm starts from the crop-trained cnn
            init_from = str(_crop_trained_cnn(cfg, dataset_dir, out_dir / "cnn_crop", task))
            cfg = replace(cfg, optim=replace(cfg.optim, init_from=init_from))
    run = _Training.start(cfg, where, name, task, label, dataset_dir, out_dir, store, split, ckpt,
                          init_from)
    carry, run.started = None, time.time()
    for phase in _phases(cfg, run.kind):
        carry = run.train_phase(*phase, carry)
    run.finish(carry)
    return out_dir / "final.pt"


def _network(cfg: TrainConfig, name: str, task: str, init_from: str, ckpt: Mapping[str, Any] | None,
             where: Dist) -> tuple[nn.Module, torch.optim.Optimizer]:
    """The network (seeded; from the lstm's cnn, or from ``ckpt``) on its device, and its
    optimizer."""
    torch.manual_seed(cfg.seed)
    net = build_network(name, task, cfg)
    if ckpt is None and init_from:
        # the cnn's trained weights, not the moving average its checkpoint is scored by:
        # early in training the average still holds much of the random initialisation
        # (0.99 ** 200 = 13 % of it after 200 crop steps)
        start_from = load_checkpoint(Path(init_from))
        copied = net.init_from(start_from.get("trained_state_dict") or start_from["state_dict"])
        log.info("lstm initialised from %s (%d tensors)", init_from, len(copied))
    net.to(where.device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay)
    if ckpt is not None:
        net.load_state_dict(ckpt.get("trained_state_dict") or ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
    return net, opt


def _loss_weighting(cfg: TrainConfig, net: nn.Module, store: FrameStore, split: Split, init_from: str,
                    ckpt: Mapping[str, Any] | None) -> tuple[float, float]:
    """(pos_weight, positive rate) of the loss: the checkpoint's, or from the training
    split's positive rate, the network's output then started at the best constant."""
    if ckpt is not None:
        return float(ckpt["pos_weight"]), float(ckpt["positive_rate"])
    _, positive_rate = target_prior(store, split.train)  # over every training frame
    pos_weight = cfg.optim.pos_weight or min(
        cfg.optim.max_pos_weight, (1 - positive_rate) / max(positive_rate, 1e-6))
    if not init_from:  # (the lstm keeps the output layer of the cnn it starts from)
        # start at the best constant prediction of the weighted loss, w p / (w p + 1 - p)
        wp = pos_weight * positive_rate
        net.init_output_prior(wp / (wp + 1 - positive_rate))
    return pos_weight, positive_rate


@dataclass
class _Training:
    """One run's state while it trains: the network and its optimizer, the moving
    average of its weights, where it writes, and the validation scores so far."""

    cfg: TrainConfig
    where: Dist
    name: str
    task: str
    out_dir: Path
    store: FrameStore
    split: Split
    ckpt: dict[str, Any] | None
    module: nn.Module  # the network itself (net: wrapped for DistributedDataParallel)
    net: nn.Module
    opt: torch.optim.Optimizer
    criterion: nn.Module
    averaged: dict[str, torch.Tensor] | None  # the moving average of the weights (optim.average > 0)
    writer: Any  # TensorBoard's, on rank 0
    base: dict[str, Any]  # what every checkpoint of the run holds
    wall_before: float  # training seconds of earlier calls
    called: float  # when this call started
    scorer: nn.Module | None  # a CPU copy of the network that the validation set scores
    val_scores: dict[str, float] = field(default_factory=dict)  # snapshot step -> validation AP
    started: float = 0.0  # when the first phase started (for the logs)

    @property
    def kind(self) -> str:
        return MODELS[self.name].kind

    @classmethod
    def start(cls, cfg: TrainConfig, where: Dist, name: str, task: str, label: str, dataset_dir: Path,
              out_dir: Path, store: FrameStore, split: Split, ckpt: dict[str, Any] | None,
              init_from: str) -> "_Training":
        """The run set up to train: network, optimizer, loss, average, logs, counters."""
        net, opt = _network(cfg, name, task, init_from, ckpt, where)
        pos_weight, positive_rate = _loss_weighting(cfg, net, store, split, init_from, ckpt)
        criterion = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight, device=where.device))
        module, averaged = net, None
        if cfg.optim.average > 0:
            averaged = {k: v.detach().clone() for k, v in module.state_dict().items()}
            if ckpt is not None:
                averaged = {k: v.to(where.device) for k, v in ckpt["state_dict"].items()}
        if where.world > 1:
            net = nn.parallel.DistributedDataParallel(
                net, device_ids=[where.device.index] if where.device.type == "cuda" else None)
        writer = None
        if where.main:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(str(out_dir / "tb"))
            write_json(out_dir / "config.json", {"model": name, "task": task, "config": config_to_dict(cfg)})
        base = {"format": CHECKPOINT_FORMAT, "model": name, "task": task, "label": label or name,
                "config": config_to_dict(cfg), "dataset_dir": str(dataset_dir), "split": split.ids(),
                "pos_weight": pos_weight, "positive_rate": positive_rate,
                "version": __version__, "torch": str(torch.__version__), "init_from": init_from or None}
        # training wall time over every call that worked on this run (a resumed run adds on)
        wall_before = float(ckpt.get("wall_time_s") or 0.0) if ckpt is not None else 0.0
        called = time.time()
        val_scores: dict[str, float] = {}
        if split.val and ckpt is not None and (out_dir / "val.json").is_file():
            val_scores = read_json(out_dir / "val.json")["ap"]
        scorer = build_network(name, task, cfg) if split.val else None
        return cls(cfg, where, name, task, out_dir, store, split, ckpt, module, net, opt, criterion,
                   averaged, writer, base, wall_before, called, scorer, val_scores)

    def wall_time(self) -> float:
        return round(self.wall_before + time.time() - self.called, 1)

    def weights(self) -> dict[str, torch.Tensor]:
        """The weights checkpoints are scored by: the moving average, else the trained ones."""
        return self.module.state_dict() if self.averaged is None else self.averaged

    def checkpoint(self, path: Path, phase: str, step: int, done: bool, carry: Carries | None = None,
                   optimizer: bool = True) -> None:
        if self.where.main:
            path.parent.mkdir(parents=True, exist_ok=True)
            weights = self.module.state_dict()
            _save(path, {**self.base, "state_dict": weights if self.averaged is None else self.averaged,
                         "trained_state_dict": None if self.averaged is None else weights,
                         "optimizer": self.opt.state_dict() if optimizer else None,
                         "phase": phase, "step": step, "done": done,
                         "carry": _carry_to_cpu(carry), "wall_time_s": self.wall_time()})

    def validate(self, step: int) -> None:
        """Score the weights at ``step`` on the validation set, into ``OUT/val.json``."""
        if self.scorer is None or not self.where.main:
            return
        self.scorer.load_state_dict({k: v.cpu() for k, v in self.weights().items()})
        self.val_scores[str(step)] = round(validation_ap(self.scorer, self.split.val, self.store), 6)
        log.info("%s %s validation AP %.4f at %d", self.task, self.name, self.val_scores[str(step)], step)
        write_json(self.out_dir / "val.json", {"sequences": [s.render_id for s in self.split.val],
                                               "ap": self.val_scores})

    def first_step(self, phase: str, steps: int) -> int | None:
        """Where ``phase`` starts: 0, the checkpoint's step when resuming in it, None when
        a resumed run is past it."""
        if self.ckpt is None:
            return 0
        order = [p[0] for p in _phases(self.cfg, self.kind)]
        if order.index(phase) < order.index(self.ckpt["phase"]):
            return None
        return min(int(self.ckpt["step"]), steps) if phase == self.ckpt["phase"] else 0

    def batches(self, phase: str, first: int, steps: int, batch_size: int, crop: tuple[int, ...] | None
                ) -> tuple[Iterator[tuple[int, dict[str, torch.Tensor]]], Carries | None]:
        """(step, batch) from ``first`` to ``steps`` of ``phase``, and the lstm's carries
        at ``first`` (None for the others)."""
        cfg, where = self.cfg, self.where
        if self.kind == "recurrent":
            streams = SequenceStreams(self.store, self.split.train, cfg.optim.streams or batch_size,
                                      cfg.optim.unroll, seed=cfg.seed + 1, rank=where.rank,
                                      batch=batch_size)
            resumed = self.ckpt is not None and self.ckpt["phase"] == phase and first > 0
            carry = (_carry_from(self.ckpt.get("carry"), where.device) if resumed
                     else warm_carry(self.net, streams, where.device))
            return ((step, streams.batch(step)) for step in range(first, steps)), carry
        clip = 1 if self.kind == "frame" else cfg.model.frames
        data = ClipDataset(self.store, self.split.train, clip, seed=cfg.seed + (phase == "full"),
                           rank=where.rank, pad_start=(self.kind == "window"), crop=crop)
        loader = DataLoader(data, batch_size=batch_size,
                            sampler=IndexRange(first * batch_size, steps * batch_size),
                            num_workers=cfg.data.workers, worker_init_fn=worker_init,
                            pin_memory=where.device.type == "cuda")
        return enumerate(loader, start=first), None

    def update(self, batch: dict[str, torch.Tensor], carry: Carries | None) -> float:
        """One optimizer step on ``batch`` (the lstm's group carry moved on in place); its loss."""
        if self.kind == "recurrent":
            g = batch["group"]
            loss, carry[g] = recurrent_loss(self.net, batch, carry[g], self.criterion, self.where.device)
        else:
            loss = _loss(self.net, self.kind, batch, self.criterion, self.where.device)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.optim.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.net.parameters(), self.cfg.optim.grad_clip)
        self.opt.step()
        if self.averaged is not None:
            decay = self.cfg.optim.average
            with torch.no_grad():
                for k, v in self.module.state_dict().items():
                    self.averaged[k].mul_(decay).add_(v.detach(), alpha=1 - decay)
        return float(loss.detach())

    def train_phase(self, phase: str, steps: int, batch_size: int, crop: tuple[int, ...] | None,
                    carry: Carries | None) -> Carries | None:
        """Train ``phase`` to ``steps`` (logging, snapshots, checkpoints on the way); the
        carries it ends with (``carry`` as given when a resumed run is past it)."""
        first = self.first_step(phase, steps)
        if first is None:
            return carry
        self.net.train()
        batches, carry = self.batches(phase, first, steps, batch_size, crop)
        o, last = self.cfg.optim, self.out_dir / "last.pt"
        for step, batch in batches:
            loss_value, done_steps = self.update(batch, carry), step + 1
            if self.writer is not None and (done_steps % o.log_every == 0 or done_steps == steps):
                self.writer.add_scalar(f"{phase}/loss", loss_value, done_steps)
                log.info("%s %s %s step %d/%d loss %.4f (%.0f s)", self.task, self.name, phase,
                         done_steps, steps, loss_value, time.time() - self.started)
            at_end = done_steps == steps
            # (the last weights are a snapshot too when the validation set chooses; scored
            # before last.pt moves past them, so a resumed run has every score)
            if phase == "full" and o.snapshot_every and (done_steps % o.snapshot_every == 0 and not at_end
                                                         or at_end and self.split.val):
                self.checkpoint(self.out_dir / "snapshots" / f"full_{done_steps:06d}.pt", phase,
                                done_steps, at_end, optimizer=False)
                self.validate(done_steps)
            if done_steps % o.checkpoint_every == 0 and done_steps < steps:
                self.checkpoint(last, phase, done_steps, False, carry)
        self.checkpoint(last, phase, steps, True, carry)
        if phase == "crop":
            self.checkpoint(self.out_dir / "crop.pt", phase, steps, True)
        return carry

    def finish(self, carry: Carries | None) -> None:
        """``final.pt``: the snapshot the validation set scored best (earliest of ties),
        else the last weights; then the other ranks may go on."""
        if self.writer is not None:
            self.writer.close()
        scores, out_dir = self.val_scores, self.out_dir
        if self.split.val and self.where.main and self.cfg.optim.full_steps > 0:  # (not a crop-only run)
            best = max(sorted(scores, key=int), key=lambda k: scores[k])
            chosen = load_checkpoint(out_dir / "snapshots" / f"full_{int(best):06d}.pt")
            _save(out_dir / "final.pt", {**chosen, "done": True, "carry": None, "wall_time_s": self.wall_time(),
                                         "selected": {"step": int(best), "val_ap": scores[best],
                                                      "last_step": self.cfg.optim.full_steps}})
            log.info("%s %s: final.pt holds the weights at %s (validation AP %.4f)", self.task, self.name,
                     best, scores[best])
        else:
            self.checkpoint(out_dir / "final.pt", "full", self.cfg.optim.full_steps, True, carry)
        if self.where.world > 1:
            dist.barrier()  # the others wait until rank 0 has written
            if self.where.owns_group:
                dist.destroy_process_group()


def _crop_trained_cnn(cfg: TrainConfig, dataset_dir: Path, out_dir: Path, task: str) -> Path:
    """A cnn trained on crops only (the lstm's starting point), resumed if present."""
    crop = out_dir / "crop.pt"
    if crop.is_file():
        return crop
    cnn_cfg = replace(cfg, optim=replace(cfg.optim, full_steps=0, init_from=""))
    ckpt = load_checkpoint(out_dir / "last.pt") if (out_dir / "last.pt").is_file() else None
    _run(cnn_cfg, dataset_dir, out_dir, "cnn", task, ckpt)
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        dist.barrier()
    return crop
