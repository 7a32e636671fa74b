"""A trained network run over a whole sequence as it would run online.

The cnn frame by frame; the mfcnn on the window of its last ``frames`` frames (the
first frame repeated before the sequence starts); the lstm from frame 0 with a zero
"previous prediction" and its state carried through the sequence. Evaluation and the
validation during training both read it: one way to predict a sequence.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
import torch

from pourgen.errors import UserError
from train.data import FrameStore, Sequence

RESETS = ("state", "prediction", "both")  # the lstm's memory ablations


@torch.no_grad()
def predict_sequence(model: torch.nn.Module, seq: Sequence, store: FrameStore,
                     chunk: int = 16, reset: str | None = None
                     ) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """Yields (frame, probability (H, W), target (H, W) bool, input (C, H, W)) for every
    frame of ``seq`` in order, ``chunk`` frames through the network at a time (the
    lstm's state and last prediction carried from chunk to chunk). ``reset``: the
    network's memory taken away before every frame: the lstm's "state", its fed-back
    "prediction" or "both" zeroed (frames then go through one at a time); "both" for any
    network, every frame seen alone (the mfcnn's window filled with the frame itself,
    the cnn unchanged: it has no memory to take)."""
    kind = model.kind
    if reset is not None:
        if reset not in RESETS or (kind != "recurrent" and reset != "both"):
            raise UserError(f"reset = {reset!r}: one of {', '.join(RESETS)} for the lstm, 'both' for "
                            "the others")
        chunk = 1
    size = store.size
    state, prev, window = None, None, []
    for first in range(0, seq.frames, chunk):
        frames = range(first, min(first + chunk, seq.frames))
        xs, ys = store.frames(seq, frames)  # (n, C, H, W), (n, H, W)
        x = torch.from_numpy(xs)
        if kind == "frame":
            logits = model(x)[:, 0]  # (n, H, W)
        elif kind == "window":
            feats = model.encode(x)  # (n, F, h, w)
            if reset == "both":  # the frame alone: no earlier frames in its window
                window = []
            if not window:
                window = [feats[:1]] * (model.frames - 1)  # the first frame repeated before it
            window = window + list(feats.split(1))
            stacks = [torch.cat(window[j : j + model.frames]) for j in range(len(frames))]
            window = window[len(frames):]
            logits = model.head(torch.stack(stacks), size[::-1])[:, 0]  # (n, H, W)
        else:
            if reset in ("state", "both"):
                state = None
            if reset in ("prediction", "both"):
                prev = None
            out, state, prev = model(x[None], prev, state, return_state=True)
            logits = out[0, :, 0]  # (n, H, W)
        probs = torch.sigmoid(logits).numpy()
        for j, k in enumerate(frames):
            yield k, probs[j], ys[j], xs[j]
