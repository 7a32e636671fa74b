"""What one training update costs each network: labelled frames and FLOPs.

The three networks see different amounts of data per update at one ``optim.batch``: the
cnn one labelled frame per clip, the mfcnn ``model.frames`` input frames per labelled
one, the lstm ``optim.unroll`` labelled frames per lane. A comparison that gives them
the same batch gives them different budgets; these figures say how different, and the
equal-frames cnn (``cnn_frames`` in :mod:`train.compare`: a cnn whose batch is the
lstm's labelled frames per update) takes the frame count out of the comparison.

FLOPs are counted by :class:`torch.utils.flop_counter.FlopCounterMode` over one forward
and backward pass of an update's batch (convolutions, transposed convolutions and
matrix products, 2 per multiply-add; element-wise work such as the LSTM's gates is not
counted), on shape-only (``meta``) tensors, so nothing is computed.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode

from train.config import TrainConfig, build_network
from train.models import MODELS, task_spec


def update_shape(name: str, cfg: TrainConfig) -> tuple[int, int, int]:
    """(clips, input frames per clip, labelled frames per clip) of one full-image update."""
    kind = MODELS[name].kind
    if kind == "frame":
        return cfg.optim.batch, 1, 1
    if kind == "window":
        return cfg.optim.batch, cfg.model.frames, 1
    return cfg.optim.batch, cfg.optim.unroll, cfg.optim.unroll


def update_budget(name: str, task: str, cfg: TrainConfig) -> dict[str, Any]:
    """{"labelled_frames", "input_frames", "flops"} of one full-image update of network
    ``name`` on ``task`` under ``cfg`` (sizes and widths as trained)."""
    clips, frames, labelled = update_shape(name, cfg)
    w, h = cfg.data.size
    channels = task_spec(task).in_channels
    with torch.device("meta"):
        net = build_network(name, task, cfg)
        if MODELS[name].kind == "frame":
            x = torch.zeros(clips, channels, h, w)
        else:
            x = torch.zeros(clips, frames, channels, h, w)
    counter = FlopCounterMode(display=False)
    with counter:
        out = net(x)
        out.sum().backward()
    return {"labelled_frames": clips * labelled, "input_frames": clips * frames,
            "flops": int(counter.get_total_flops())}
