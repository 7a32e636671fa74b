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
resume exactly: sample ``i`` of a phase is a pure function of (seed, rank, i); they
carry the training wall time summed over every call (``wall_time_s``). With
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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader

from pourgen import __version__
from pourgen.errors import UserError
from pourgen.records import read_json, write_json
from train.checkpoint import CHECKPOINT_FORMAT, load_checkpoint
from train.checkpoint import save_checkpoint as _save
from train.config import TrainConfig, config_from_dict, config_to_dict, load_train_config, resolve_time_spans
from train.data import (
    ClipDataset,
    FrameStore,
    IndexRange,
    SequenceStreams,
    fixed_split,
    read_sequences,
    sequence_fps,
    split_sequences,
    target_prior,
    worker_init,
)
from train.models import MODELS, build_model

log = logging.getLogger("train")

# a resumed run may change only how long it trains
RESUMABLE_CHANGES = ("optim.crop_steps", "optim.full_steps", "optim.log_every", "optim.init_from",
                     "optim.checkpoint_every", "optim.snapshot_every", "data.workers", "device",
                     "threads")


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


def model_kwargs(name: str, cfg: TrainConfig) -> dict[str, Any]:
    """The keyword arguments of :func:`train.models.build_model` for ``name`` under ``cfg``."""
    m = cfg.model
    kw: dict[str, Any] = {"conv_channels": m.conv_channels, "fc_channels": m.fc_channels,
                          "kernel_size": m.kernel_size, "pooled_layers": m.pooled_layers}
    if name == "mfcnn":
        kw["frames"] = m.frames
    if name == "lstm":
        kw["rec_channels"] = m.rec_channels
    return kw


def model_from_checkpoint(ckpt: Mapping[str, Any]) -> nn.Module:
    """The network stored in a loaded checkpoint, weights restored, in eval mode."""
    cfg = config_from_dict(ckpt["config"])
    model = build_model(ckpt["model"], ckpt["task"], **model_kwargs(ckpt["model"], cfg))
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()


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


@torch.no_grad()
def validation_ap(model: nn.Module, seqs: list, store: FrameStore) -> float:
    """AP at slack 0 of ``model`` (on the CPU, eval mode) over every frame of ``seqs``,
    each sequence played from its first frame as at test."""
    from train.evaluate import predict_sequence  # (evaluate imports this module)
    from train.metrics import SlackPR

    pr = SlackPR(0)
    model.eval()
    for seq in seqs:
        for _, prob, truth, _ in predict_sequence(model, seq, store):
            pr.update(prob, truth)
    return pr.curve(0).average_precision()


def _diff(stored: dict[str, Any], given: dict[str, Any], prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(stored) | set(given)):
        a, b = stored.get(k), given.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            keys += _diff(a, b, f"{prefix}{k}.")
        elif a != b:
            keys.append(f"{prefix}{k}")
    return keys


def train(config: Path | str | Mapping[str, Any] | None, dataset_dir: Path, out_dir: Path,
          model: str, task: str, overrides: Mapping[str, Any] | list[str] | None = None,
          resume: bool = False, label: str = "") -> Path:
    """Train network ``model`` on ``task`` over ``dataset_dir``; returns ``OUT/final.pt``.

    ``config``: a TOML path, a mapping, or None (defaults); ``overrides``: dotted keys;
    time spans in seconds (``model.window_s``, ``optim.unroll_s``) are converted to
    frames at the dataset's frame rate. With ``resume``, continues from ``OUT/last.pt``
    (a finished run returns at once); without it, an ``out_dir`` that already holds a
    run is an error. ``label``: the name the run is scored under (default ``model``;
    e.g. ``cnn_frames``, a cnn given the lstm's labelled frames per update).
    """
    if model not in MODELS:
        raise UserError(f"unknown model {model!r}: allowed models are {', '.join(MODELS)}")
    cfg = load_train_config(config, task, overrides)
    cfg = resolve_time_spans(cfg, sequence_fps(read_sequences(dataset_dir)))
    out_dir = Path(out_dir)
    final, last = out_dir / "final.pt", out_dir / "last.pt"
    ckpt = None
    if resume and final.is_file():
        return final
    if resume and last.is_file():
        ckpt = load_checkpoint(last)
        changed = [k for k in _diff(ckpt["config"], config_to_dict(cfg)) if k not in RESUMABLE_CHANGES]
        if changed or (ckpt["model"], ckpt["task"]) != (model, task):
            raise UserError(f"cannot resume {last}: it was a {ckpt['model']} {ckpt['task']} run and "
                            f"differs in {', '.join(changed) or 'model/task'}")
        stored = config_from_dict(ckpt["config"])
        cfg = replace(stored, optim=replace(stored.optim, crop_steps=cfg.optim.crop_steps,
                                            full_steps=cfg.optim.full_steps,
                                            log_every=cfg.optim.log_every,
                                            checkpoint_every=cfg.optim.checkpoint_every),
                      data=replace(stored.data, workers=cfg.data.workers),
                      device=cfg.device, threads=cfg.threads)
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


def _run(cfg: TrainConfig, dataset_dir: Path, out_dir: Path, name: str, task: str,
         ckpt: dict[str, Any] | None, label: str = "") -> Path:
    torch.set_num_threads(cfg.threads)
    where = _setup_dist(cfg)
    seqs = read_sequences(dataset_dir)
    train_seqs, val_seqs, test_seqs = split_of(cfg, seqs)
    if ckpt is not None:  # a resumed run keeps its split, even if the dataset has grown
        by_id = {s.render_id: s for s in seqs}
        kept = ckpt["split"]["train"] + ckpt["split"]["test"] + ckpt["split"].get("val", [])
        lost = [i for i in kept if i not in by_id]
        if lost:
            raise UserError(f"cannot resume: sequence {lost[0]} of the run's split is not in {dataset_dir}")
        train_seqs = [by_id[i] for i in ckpt["split"]["train"]]
        test_seqs = [by_id[i] for i in ckpt["split"]["test"]]
        val_seqs = [by_id[i] for i in ckpt["split"].get("val", [])]
    size = tuple(cfg.data.size)
    kind = MODELS[name].kind
    out_dir.mkdir(parents=True, exist_ok=True)
    store = FrameStore.for_dataset(dataset_dir, task, size, cfg.threads)
    for s in train_seqs:  # decode (or map) every training frame once, before any worker forks
        store.arrays(s)
    last = out_dir / "last.pt"

    init_from = ""
    if kind == "recurrent":
        init_from = cfg.optim.init_from or ""
        if not init_from:  # the paper: the lstm starts from the crop-trained cnn
            init_from = str(_crop_trained_cnn(cfg, dataset_dir, out_dir / "cnn_crop", task))
            cfg = replace(cfg, optim=replace(cfg.optim, init_from=init_from))

    torch.manual_seed(cfg.seed)
    net = build_model(name, task, **model_kwargs(name, cfg))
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
        pos_weight = float(ckpt["pos_weight"])
        positive_rate = float(ckpt["positive_rate"])
    else:
        _, positive_rate = target_prior(store, train_seqs)  # over every training frame
        pos_weight = cfg.optim.pos_weight or min(
            cfg.optim.max_pos_weight, (1 - positive_rate) / max(positive_rate, 1e-6))
        if not init_from:  # (the lstm keeps the output layer of the cnn it starts from)
            # start at the best constant prediction of the weighted loss, w p / (w p + 1 - p)
            wp = pos_weight * positive_rate
            net.init_output_prior(wp / (wp + 1 - positive_rate))
    criterion = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight, device=where.device))
    module = net
    decay = cfg.optim.average
    averaged = None  # the moving average of the weights, when optim.average > 0
    if decay > 0:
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
        write_json(out_dir / "config.json", {"model": name, "task": task,
                                             "config": config_to_dict(cfg)})
    base = {"format": CHECKPOINT_FORMAT, "model": name, "task": task, "label": label or name,
            "config": config_to_dict(cfg), "dataset_dir": str(dataset_dir),
            "split": {"train": [s.render_id for s in train_seqs],
                      "test": [s.render_id for s in test_seqs],
                      "val": [s.render_id for s in val_seqs]},
            "pos_weight": pos_weight, "positive_rate": positive_rate,
            "version": __version__, "torch": str(torch.__version__), "init_from": init_from or None}

    # training wall time over every call that worked on this run (a resumed run adds on)
    wall_before = float(ckpt.get("wall_time_s") or 0.0) if ckpt is not None else 0.0
    called = time.time()

    def wall_time() -> float:
        return round(wall_before + time.time() - called, 1)

    def checkpoint(path: Path, phase: str, step: int, done: bool, carry: Carries | None = None,
                   optimizer: bool = True) -> None:
        if where.main:
            path.parent.mkdir(parents=True, exist_ok=True)
            weights = module.state_dict()
            _save(path, {**base, "state_dict": weights if averaged is None else averaged,
                         "trained_state_dict": None if averaged is None else weights,
                         "optimizer": opt.state_dict() if optimizer else None,
                         "phase": phase, "step": step, "done": done,
                         "carry": _carry_to_cpu(carry), "wall_time_s": wall_time()})

    val_file = out_dir / "val.json"
    val_scores: dict[str, float] = {}  # snapshot step -> validation AP
    if val_seqs and ckpt is not None and val_file.is_file():
        val_scores = read_json(val_file)["ap"]

    scorer = build_model(name, task, **model_kwargs(name, cfg)) if val_seqs else None

    def validate(step: int) -> None:
        if scorer is None or not where.main:
            return
        scorer.load_state_dict({k: v.cpu() for k, v in
                                (module.state_dict() if averaged is None else averaged).items()})
        val_scores[str(step)] = round(validation_ap(scorer, val_seqs, store), 6)
        log.info("%s %s validation AP %.4f at %d", task, name, val_scores[str(step)], step)
        write_json(val_file, {"sequences": [s.render_id for s in val_seqs], "ap": val_scores})

    phases = [("crop", cfg.optim.crop_steps, cfg.optim.crop_batch, tuple(cfg.data.crop_size)),
              ("full", cfg.optim.full_steps, cfg.optim.batch, None)]
    if kind == "recurrent":  # starts from the crop-trained cnn instead
        phases = phases[1:]
    order = [p[0] for p in phases]
    start = time.time()
    for phase, steps, batch_size, crop in phases:
        first = 0
        if ckpt is not None:  # resuming: skip earlier phases, continue the current one
            if order.index(phase) < order.index(ckpt["phase"]):
                continue
            if phase == ckpt["phase"]:
                first = min(int(ckpt["step"]), steps)
        net.train()
        if kind == "recurrent":
            streams = SequenceStreams(store, train_seqs, cfg.optim.streams or batch_size,
                                      cfg.optim.unroll, seed=cfg.seed + 1, rank=where.rank,
                                      batch=batch_size)
            resumed = ckpt is not None and ckpt["phase"] == phase and first > 0
            carry = (_carry_from(ckpt.get("carry"), where.device) if resumed
                     else warm_carry(net, streams, where.device))
            batches = ((step, streams.batch(step)) for step in range(first, steps))
        else:
            carry = None
            clip = 1 if kind == "frame" else cfg.model.frames
            data = ClipDataset(store, train_seqs, clip, seed=cfg.seed + (phase == "full"),
                               rank=where.rank, pad_start=(kind == "window"), crop=crop)
            loader = DataLoader(data, batch_size=batch_size,
                                sampler=IndexRange(first * batch_size, steps * batch_size),
                                num_workers=cfg.data.workers, worker_init_fn=worker_init,
                                pin_memory=where.device.type == "cuda")
            batches = enumerate(loader, start=first)
        for step, batch in batches:
            if kind == "recurrent":
                g = batch["group"]
                loss, carry[g] = recurrent_loss(net, batch, carry[g], criterion, where.device)
            else:
                loss = _loss(net, kind, batch, criterion, where.device)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.optim.grad_clip > 0:
                nn.utils.clip_grad_norm_(net.parameters(), cfg.optim.grad_clip)
            opt.step()
            if averaged is not None:
                with torch.no_grad():
                    for k, v in module.state_dict().items():
                        averaged[k].mul_(decay).add_(v.detach(), alpha=1 - decay)
            loss_value, done_steps = float(loss.detach()), step + 1
            if writer is not None and (done_steps % cfg.optim.log_every == 0 or done_steps == steps):
                writer.add_scalar(f"{phase}/loss", loss_value, done_steps)
                log.info("%s %s %s step %d/%d loss %.4f (%.0f s)", task, name, phase, done_steps,
                         steps, loss_value, time.time() - start)
            every, at_end = cfg.optim.snapshot_every, done_steps == steps
            # (the last weights are a snapshot too when the validation set chooses; scored
            # before last.pt moves past them, so a resumed run has every score)
            if phase == "full" and every and (done_steps % every == 0 and not at_end
                                              or at_end and val_seqs):
                checkpoint(out_dir / "snapshots" / f"full_{done_steps:06d}.pt", phase,
                           done_steps, at_end, optimizer=False)
                validate(done_steps)
            if done_steps % cfg.optim.checkpoint_every == 0 and done_steps < steps:
                checkpoint(last, phase, done_steps, False, carry)
        checkpoint(last, phase, steps, True, carry)
        if phase == "crop":
            checkpoint(out_dir / "crop.pt", phase, steps, True)
    if writer is not None:
        writer.close()
    if val_seqs and where.main and cfg.optim.full_steps > 0:  # (not a crop-only run)
        best = max(sorted(val_scores, key=int), key=lambda k: val_scores[k])  # earliest of ties
        chosen = load_checkpoint(out_dir / "snapshots" / f"full_{int(best):06d}.pt")
        _save(out_dir / "final.pt", {**chosen, "done": True, "carry": None, "wall_time_s": wall_time(),
                                     "selected": {"step": int(best), "val_ap": val_scores[best],
                                                  "last_step": cfg.optim.full_steps}})
        log.info("%s %s: final.pt holds the weights at %s (validation AP %.4f)", task, name, best,
                 val_scores[best])
    else:
        checkpoint(out_dir / "final.pt", "full", cfg.optim.full_steps, True, carry)
    if where.world > 1:
        dist.barrier()  # the others wait until rank 0 has written
        if where.owns_group:
            dist.destroy_process_group()
    return out_dir / "final.pt"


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
