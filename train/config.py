"""The training configuration: frozen dataclasses, loaded from TOML with overrides.

A config file has tables ``[data]``, ``[model]``, ``[optim]`` (and top-level ``seed``,
``device``, ``threads``), plus optional ``[detection.*]`` / ``[tracking.*]`` tables whose
keys apply only to that task. Values resolve in this order, later winning: the
dataclass defaults, the task's built-in defaults (:data:`TASK_DEFAULTS`: the paper's
input sizes and unroll lengths), the file's shared tables, the file's task tables, the
overrides (``{"optim.lr": 1e-4}`` or ``["optim.lr=1e-4"]``). Unknown keys and bad
values are a :class:`~pourgen.errors.UserError`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from pourgen.config import _check, apply_overrides, from_mapping, parse_override, read_config_file, setting, to_dict
from pourgen.errors import UserError
from train.models import TASKS, build_model

CONFIG_DIR = Path(__file__).parent / "configs"  # shipped configs, also reachable by bare name

TASK_DEFAULTS: dict[str, dict[str, dict[str, Any]]] = {
    "detection": {"data": {"size": [400, 300], "crop_size": [160, 120]}, "optim": {"unroll": 32}},
    "tracking": {"data": {"size": [130, 100], "crop_size": [64, 48]}, "optim": {"unroll": 180}},
}


@dataclass(frozen=True)
class DataConfig:
    size: tuple[int, ...] = setting((400, 300), doc="network input (width, height) in pixels", lo=8)
    crop_size: tuple[int, ...] = setting((160, 120), doc="pre-training crop (width, height)", lo=8)
    test_fraction: float = setting(0.2, doc="share of sequences (or sims) held out", lo=0.0, hi=0.9,
                                   lo_open=True)
    split_by: str = setting("sim", doc="hold out whole simulations (or whole sequences: renders "
                            "of one pour then lie on both sides)", choices=("render", "sim"))
    val_fraction: float = setting(0.0, doc="share of the training simulations (or sequences) held "
                                  "out to choose the weights by: final.pt is then the snapshot "
                                  "(optim.snapshot_every) with the highest AP on them, slack 0 "
                                  "(0 = the last weights)", lo=0.0, hi=0.9)
    val_sims: tuple[str, ...] = setting((), doc="simulations (ids or shell patterns) held out to "
                                        "choose by, fixed: with data.test_sims they replace the "
                                        "seeded split (every seed then trains on the same pours)")
    test_sims: tuple[str, ...] = setting((), doc="simulations (ids or shell patterns) sealed for the "
                                         "final test (python -m train.compare --final); empty = "
                                         "drawn by the seed with data.test_fraction")
    workers: int = setting(2, doc="DataLoader worker processes (0 = decode in the loop)", lo=0)

    def __post_init__(self) -> None:
        _check(self, "data")
        for name in ("size", "crop_size"):
            if len(getattr(self, name)) != 2:
                raise UserError(f"data.{name} = {list(getattr(self, name))}: expected [width, height]")


@dataclass(frozen=True)
class ModelConfig:
    conv_channels: tuple[int, ...] = setting((), doc="trunk widths, one per layer (empty = task default)",
                                             lo=1)
    fc_channels: int = setting(128, doc="width of the 1x1 layers and of the LSTM", lo=1)
    kernel_size: int = setting(3, doc="trunk convolution kernel size (odd)", lo=1)
    frames: int = setting(32, doc="mfcnn input frames (32 in the paper)", lo=1)
    window_s: float = setting(0.0, doc="mfcnn window in seconds of the sequence, converted to "
                              "model.frames with the dataset's frame rate (fps / frame_stride; "
                              "the paper's 32 frames at 30 fps = 1.07 s); 0 = model.frames", lo=0.0)
    rec_channels: tuple[int, ...] = setting((16, 32, 32), doc="lstm prediction-branch widths (3)", lo=1)
    pooled_layers: int = setting(0, doc="trunk layers followed by a 2x2 max-pool, the first ones "
                                 "(0 = every layer, the paper's; fewer keep a finer output grid "
                                 "on small inputs)", lo=0)

    def __post_init__(self) -> None:
        _check(self, "model")


@dataclass(frozen=True)
class OptimConfig:
    lr: float = setting(1e-3, doc="Adam learning rate", lo=0.0, lo_open=True)
    weight_decay: float = setting(0.0, doc="Adam weight decay", lo=0.0)
    crop_steps: int = setting(60000, doc="pre-training iterations on crops (cnn, mfcnn)", lo=0)
    full_steps: int = setting(60000, doc="iterations on full images", lo=0)
    crop_batch: int = setting(8, doc="clips per crop batch", lo=1)
    batch: int = setting(4, doc="clips per full-image batch", lo=1)
    unroll: int = setting(32, doc="lstm frames per iteration and lane, the gradient's reach; the "
                          "state runs on over whole sequences (32 / 180 in the paper)", lo=1)
    unroll_s: float = setting(0.0, doc="lstm unroll (the gradient's reach) in seconds of the "
                              "sequence, converted to optim.unroll with the dataset's frame rate "
                              "(the paper's 32 / 180 frames at 30 fps = 1.07 / 6 s); 0 = optim.unroll",
                              lo=0.0)
    streams: int = setting(0, doc="lstm: training sequences played side by side, optim.batch of them "
                           "trained per iteration in turn (0 = optim.batch; a multiple of it)", lo=0)
    pos_weight: float = setting(0.0, doc="weight of liquid pixels in the loss (0 = (1-p)/p from "
                                "the training split's positive rate p)", lo=0.0)
    max_pos_weight: float = setting(100.0, doc="cap on the automatic pos_weight", lo=1.0)
    average: float = setting(0.0, doc="decay of the exponential moving average of the weights that "
                             "checkpoints keep for testing (0 = the last weights; 0.99 averages about "
                             "the last 100 iterations)", lo=0.0, hi=0.9999)
    grad_clip: float = setting(5.0, doc="gradient norm clip (0 = off)", lo=0.0)
    init_from: str = setting("", doc="lstm: crop-trained cnn checkpoint (empty = train one first)")
    log_every: int = setting(20, doc="iterations between loss logs", lo=1)
    checkpoint_every: int = setting(500, doc="iterations between resumable checkpoints", lo=1)
    snapshot_every: int = setting(0, doc="full-phase iterations between kept weight snapshots "
                                  "(for the test-AP curve; 0 = none)", lo=0)

    def __post_init__(self) -> None:
        _check(self, "optim")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs, resolved for one task."""

    seed: int = setting(0, doc="seed of the split, the sampling and the initial weights", lo=0)
    device: str = setting("auto", doc="auto picks cuda when present", choices=("auto", "cpu", "cuda"))
    threads: int = setting(2, doc="torch CPU threads", lo=1)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def __post_init__(self) -> None:
        _check(self, "")


def _merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


# overrides by key: a dotted name ("optim.lr") or the path :func:`parse_sets` parsed
Overrides = Mapping[str | tuple[str, ...], Any]


def parse_sets(texts: list[str] | tuple[str, ...]) -> dict[tuple[str, ...], Any]:
    """``--set section.key=value`` texts parsed, once, into overrides keyed by their path:
    ``["optim.lr=1e-4"]`` -> ``{("optim", "lr"): 1e-4}``; what :func:`load_train_config`
    applies as it is."""
    return {tuple(parts): value for parts, value in map(parse_override, texts)}


def _dotted(overrides: Overrides) -> dict[str, Any]:
    """``{"a.b": v}``, ``{("a", "b"): v}`` (or already nested ``{"a": {"b": v}}``) as a
    nested mapping; later keys win."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = list(key) if isinstance(key, tuple) else str(key).split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UserError(f"override {key!r}: {part!r} is a value, not a section")
        node[parts[-1]] = value
    return out


def load_train_config(config: Path | str | Mapping[str, Any] | None, task: str,
                      overrides: Overrides | list[str] | tuple[str, ...] | None = None
                      ) -> TrainConfig:
    """The resolved :class:`TrainConfig` of ``task`` from a file path, the name of a
    shipped config (``smoke``, ``paper_detection``, ``paper_tracking``) or a mapping."""
    if task not in TASKS:
        raise UserError(f"unknown task {task!r}: allowed tasks are {', '.join(TASKS)}")
    if config is None:
        raw: dict[str, Any] = {}
    elif isinstance(config, Mapping):
        raw = copy.deepcopy(dict(config))
    else:
        path = Path(config)
        if not path.is_file() and (CONFIG_DIR / f"{config}.toml").is_file():
            path = CONFIG_DIR / f"{config}.toml"  # "smoke", "paper_detection", ...
        raw = read_config_file(path)
    per_task = {t: raw.pop(t, {}) for t in TASKS}
    data = _merge(TASK_DEFAULTS[task], raw)
    data = _merge(data, per_task[task])
    if isinstance(overrides, (list, tuple)):
        data = apply_overrides(data, list(overrides))
    elif overrides:
        data = _merge(data, _dotted(overrides))
    where = f"{config}: " if isinstance(config, (str, Path)) else ""
    try:
        cfg = from_mapping(TrainConfig, data)
    except UserError as exc:
        raise UserError(f"{where}{exc}") from None
    if not cfg.model.conv_channels:
        cfg = replace(cfg, model=replace(cfg.model, conv_channels=TASKS[task].default_channels))
    return cfg


def frames_of(seconds: float, fps: float) -> int:
    """The whole number of frames (at least 1) nearest ``seconds`` at ``fps`` frames/s."""
    return max(1, int(round(seconds * fps)))


def resolve_time_spans(cfg: TrainConfig, fps: float | None) -> TrainConfig:
    """``cfg`` with ``model.window_s`` and ``optim.unroll_s`` (when set) converted to
    ``model.frames`` and ``optim.unroll`` at the sequences' ``fps`` (the simulation's
    frame rate over the render's frame_stride): a span in seconds means the same time
    of the pour whatever the stride. A UserError when seconds are asked for and the
    dataset does not say its frame rate."""
    m, o = cfg.model, cfg.optim
    if not (m.window_s or o.unroll_s):
        return cfg
    if not fps:
        raise UserError("model.window_s / optim.unroll_s need the sequences' frame rate, which the "
                        "dataset's render records do not give (set model.frames / optim.unroll)")
    if m.window_s:
        m = replace(m, frames=frames_of(m.window_s, fps))
    if o.unroll_s:
        o = replace(o, unroll=frames_of(o.unroll_s, fps))
    return replace(cfg, model=m, optim=o)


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


def build_network(name: str, task: str, cfg: TrainConfig) -> Any:
    """Network ``name`` for ``task`` with the sizes ``cfg`` gives (weights from the torch
    random state)."""
    return build_model(name, task, **model_kwargs(name, cfg))


def config_to_dict(cfg: TrainConfig) -> dict[str, Any]:
    return to_dict(cfg)


def config_from_dict(data: Mapping[str, Any]) -> TrainConfig:
    """A TrainConfig back from :func:`config_to_dict` (as stored in checkpoints)."""
    return from_mapping(TrainConfig, data)
