"""The paper's three fully convolutional networks, registered by name.

All three share one trunk: ``n`` convolution layers, each followed by a ReLU and a 2x2
max-pool (5 layers for detection, 3 for tracking), then two 1x1 convolutions with ReLUs
and a deconvolution (transposed convolution) back to the input size, giving one logit
per pixel (liquid or not).

- ``cnn``: one frame in, one heatmap out.
- ``mfcnn``: ``frames`` consecutive frames (32 in the paper) through the shared trunk,
  concatenated channel-wise before the 1x1 layers; it predicts the last frame.
- ``lstm``: the CNN with its first 1x1 layer replaced by an LSTM built of 1x1
  convolutions (gates as in Greff et al. 2015, Fig. 1, with peepholes). Its recurrent
  input holds, besides the cell state and its own output, the network's previous
  prediction (a probability map) through 3 convolution layers. Every sequence starts
  from a zero state and a zero previous prediction, in training as in testing (the
  paper fed the ground truth at the first training step; a network trained so learns
  to copy a truth it never gets at test).

``pooled_layers`` (default: all) pools after the first that many trunk layers only: on
inputs smaller than the paper's the later layers then keep a finer grid (at a quarter of
the paper's width, 3 pooled layers of 5 give the bottleneck the paper's 5 pools gave its
full-size images).

Pools use ``ceil_mode`` so the bottleneck covers the whole image for any size; the
deconvolution upsamples by the trunk's stride and is cropped to the input size. For
detection the trunk downsamples by 32 while the prediction branch has 3 layers; its
pools are 4, 4 and 2 wide so both reach the same grid (ceil divisions compose).

Layer widths and kernel sizes are not given in the paper; they are arguments here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import nn

from pourgen.errors import UserError


@dataclass(frozen=True)
class TaskSpec:
    """What a task feeds the networks and how deep their trunk is."""

    in_channels: int  # 3 (RGB) for detection, 4 (one-hot visible classes) for tracking
    conv_layers: int  # 5 for detection, 3 for tracking (the paper's numbers)
    default_channels: tuple[int, ...]


TASKS: dict[str, TaskSpec] = {
    "detection": TaskSpec(in_channels=3, conv_layers=5, default_channels=(32, 64, 128, 128, 256)),
    "tracking": TaskSpec(in_channels=4, conv_layers=3, default_channels=(32, 64, 128)),
}

MODELS: dict[str, Callable[..., nn.Module]] = {}


def register(name: str) -> Callable[[type], type]:
    """Class decorator adding a network to :data:`MODELS` under ``name``."""

    def add(cls: type) -> type:
        MODELS[name] = cls
        cls.registry_name = name
        return cls

    return add


def task_spec(task: str) -> TaskSpec:
    if task not in TASKS:
        raise UserError(f"unknown task {task!r}: allowed tasks are {', '.join(TASKS)}")
    return TASKS[task]


def build_model(name: str, task: str, **kw) -> nn.Module:
    """The network ``name`` (one of :data:`MODELS`) for ``task`` (detection | tracking).

    ``kw`` go to the network: ``conv_channels`` (one width per trunk layer; its length
    must be the task's layer count), ``fc_channels``, ``kernel_size``, and ``frames``
    (mfcnn) or ``rec_channels`` (lstm).
    """
    if name not in MODELS:
        raise UserError(f"unknown model {name!r}: allowed models are {', '.join(MODELS)}")
    spec = task_spec(task)
    channels = tuple(kw.pop("conv_channels", None) or spec.default_channels)
    if len(channels) != spec.conv_layers:
        raise UserError(
            f"model.conv_channels has {len(channels)} entries; task {task} uses "
            f"{spec.conv_layers} convolution layers"
        )
    return MODELS[name](in_channels=spec.in_channels, conv_channels=channels, **kw)


def conv_stack(in_channels: int, channels: tuple[int, ...], kernel_size: int,
               pools: tuple[int, ...]) -> nn.Sequential:
    """Convolution + ReLU + max-pool per entry of ``channels`` (pool widths ``pools``; a
    width of 1 keeps the layer's grid, an identity in the pool's place)."""
    layers: list[nn.Module] = []
    c_in = in_channels
    for c_out, pool in zip(channels, pools, strict=True):
        layers += [
            nn.Conv2d(c_in, c_out, kernel_size, padding=kernel_size // 2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(pool, pool, ceil_mode=True) if pool > 1 else nn.Identity(),
        ]
        c_in = c_out
    return nn.Sequential(*layers)


class Upsample(nn.Module):
    """Deconvolution by ``stride`` to one logit per pixel, cropped to the input size."""

    def __init__(self, in_channels: int, stride: int):
        super().__init__()
        # kernel 2s, padding s/2: an (h, w) grid becomes exactly (h*s, w*s).
        self.deconv = nn.ConvTranspose2d(in_channels, 1, 2 * stride, stride, stride // 2)
        # start as bilinear upsampling of a random projection of the channels (as FCNs
        # initialise their deconvolutions): smooth maps, no checkerboard from the start
        k = 2 * stride
        ramp = 1 - torch.abs(torch.arange(k, dtype=torch.float32) - (k - 1) / 2) / stride
        with torch.no_grad():
            mix = torch.randn(in_channels, 1, 1, 1) / in_channels**0.5
            self.deconv.weight.copy_(mix * (ramp[:, None] * ramp[None, :]))
            self.deconv.bias.zero_()

    def forward(self, z: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        # z: (N, F, h, w) -> (N, 1, h*s, w*s) -> (N, 1, H, W)
        return self.deconv(z)[..., : size[0], : size[1]]


class _FCNBase(nn.Module):
    """Trunk, 1x1 layers and deconvolution shared by the three networks."""

    kind = "frame"  # how the loop feeds it: frame | window | recurrent

    def __init__(self, in_channels: int, conv_channels: tuple[int, ...], fc_channels: int = 128,
                 kernel_size: int = 3, pooled_layers: int = 0):
        super().__init__()
        if kernel_size % 2 != 1:
            raise UserError(f"model.kernel_size = {kernel_size}: must be odd")
        layers = len(conv_channels)
        pooled = pooled_layers or layers
        if not 1 <= pooled <= layers:
            raise UserError(f"model.pooled_layers = {pooled_layers}: must be 0 (every layer) "
                            f"or 1 to {layers}, the trunk's layer count")
        self.stride = 2**pooled
        pools = (2,) * pooled + (1,) * (layers - pooled)
        self.trunk = conv_stack(in_channels, conv_channels, kernel_size, pools)
        self.feat_channels = conv_channels[-1]
        self.fc_channels = fc_channels
        self.fc2 = nn.Sequential(nn.Conv2d(fc_channels, fc_channels, 1), nn.ReLU(inplace=True))
        self.up = Upsample(fc_channels, self.stride)

    def init_output_prior(self, probability: float) -> None:
        """Set the output bias so the untrained network predicts ``probability`` at every
        pixel (the prior initialisation of focal-loss detectors, Lin et al. 2017): with
        rare liquid, a zero bias would start every pixel at 0.5 and spend the first
        iterations pushing the background down."""
        q = min(max(float(probability), 1e-6), 1 - 1e-6)
        with torch.no_grad():
            self.up.deconv.bias.fill_(float(torch.logit(torch.tensor(q, dtype=torch.float64))))


@register("cnn")
class CNN(_FCNBase):
    """Single-frame FCN: x (B, C, H, W) -> logits (B, 1, H, W)."""

    kind = "frame"

    def __init__(self, in_channels: int, conv_channels: tuple[int, ...], fc_channels: int = 128,
                 kernel_size: int = 3, pooled_layers: int = 0):
        super().__init__(in_channels, conv_channels, fc_channels, kernel_size, pooled_layers)
        self.fc1 = nn.Sequential(
            nn.Conv2d(self.feat_channels, fc_channels, 1), nn.ReLU(inplace=True)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.trunk(x)  # (B, F, H/s, W/s), s = 2**layers
        z = self.fc2(self.fc1(z))  # (B, fc, H/s, W/s)
        return self.up(z, x.shape[-2:])  # (B, 1, H, W)


@register("mfcnn")
class MFCNN(_FCNBase):
    """Multi-frame FCN: x (B, T, C, H, W) -> logits (B, 1, H, W) of the last frame."""

    kind = "window"

    def __init__(self, in_channels: int, conv_channels: tuple[int, ...], fc_channels: int = 128,
                 kernel_size: int = 3, frames: int = 32, pooled_layers: int = 0):
        super().__init__(in_channels, conv_channels, fc_channels, kernel_size, pooled_layers)
        if frames < 1:
            raise UserError(f"model.frames = {frames}: must be >= 1")
        self.frames = frames
        self.fc1 = nn.Sequential(
            nn.Conv2d(frames * self.feat_channels, fc_channels, 1), nn.ReLU(inplace=True)
        )

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Per-frame trunk features: x (N, C, H, W) -> (N, F, H/s, W/s)."""
        return self.trunk(x)

    def head(self, feats: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Logits of the last frame: feats (B, T, F, h, w) -> (B, 1, H, W)."""
        b, t, f, h, w = feats.shape
        z = feats.reshape(b, t * f, h, w)  # frames concatenated channel-wise, oldest first
        return self.up(self.fc2(self.fc1(z)), size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c, h, w = x.shape
        if t != self.frames:
            raise ValueError(f"mfcnn expects {self.frames} frames, got {t}")
        feats = self.encode(x.reshape(b * t, c, h, w))  # (B*T, F, h', w')
        return self.head(feats.reshape(b, t, *feats.shape[1:]), (h, w))


class ConvLSTMCell(nn.Module):
    """LSTM whose affine maps are 1x1 convolutions, with peephole connections.

    Greff et al. (2015) Fig. 1 "vanilla" LSTM, applied at every pixel of the bottleneck:
    i, f = sigmoid(W x + R h + p * c_prev); g = tanh(W x + R h); c = f*c_prev + i*g;
    o = sigmoid(W x + R h + p * c); h = o * tanh(c).
    """

    def __init__(self, in_channels: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(in_channels + hidden, 4 * hidden, 1)
        self.peep_i = nn.Parameter(torch.zeros(1, hidden, 1, 1))
        self.peep_f = nn.Parameter(torch.zeros(1, hidden, 1, 1))
        self.peep_o = nn.Parameter(torch.zeros(1, hidden, 1, 1))
        with torch.no_grad():  # forget gate open at the start: remember by default
            self.gates.bias[hidden : 2 * hidden].fill_(1.0)

    def forward(self, u: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]):
        # u: (B, I, h, w); state: h, c each (B, hidden, h, w)
        h_prev, c_prev = state
        a = self.gates(torch.cat([u, h_prev], dim=1))  # (B, 4*hidden, h, w)
        ai, af, ag, ao = a.chunk(4, dim=1)
        i = torch.sigmoid(ai + self.peep_i * c_prev)
        f = torch.sigmoid(af + self.peep_f * c_prev)
        c = f * c_prev + i * torch.tanh(ag)
        o = torch.sigmoid(ao + self.peep_o * c)
        return o * torch.tanh(c), c


def _rec_pools(stride: int) -> tuple[int, int, int]:
    """Pool widths of the 3-layer prediction branch whose product is the trunk stride."""
    pools = {8: (2, 2, 2), 16: (2, 2, 4), 32: (4, 4, 2), 64: (4, 4, 4)}
    if stride not in pools:
        raise UserError(f"the lstm needs 3 to 6 pooled trunk layers, got stride {stride}")
    return pools[stride]


@register("lstm")
class LSTMCNN(_FCNBase):
    """Recurrent FCN: x (B, T, C, H, W), prev (B, 1, H, W) -> logits (B, T, 1, H, W)."""

    kind = "recurrent"

    def __init__(self, in_channels: int, conv_channels: tuple[int, ...], fc_channels: int = 128,
                 kernel_size: int = 3, rec_channels: tuple[int, ...] = (16, 32, 32),
                 pooled_layers: int = 0):
        super().__init__(in_channels, conv_channels, fc_channels, kernel_size, pooled_layers)
        rec_channels = tuple(rec_channels)
        if len(rec_channels) != 3:
            raise UserError(
                f"model.rec_channels = {list(rec_channels)}: needs 3 widths (the paper's 3 layers)"
            )
        self.rec = conv_stack(1, rec_channels, kernel_size, _rec_pools(self.stride))
        self.cell = ConvLSTMCell(self.feat_channels + rec_channels[-1], fc_channels)

    def zero_state(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, _, h, w = feats.shape
        z = feats.new_zeros(b, self.fc_channels, h, w)
        return z, z.clone()

    def forward(self, x: torch.Tensor, prev: torch.Tensor | None = None,
                state: tuple[torch.Tensor, torch.Tensor] | None = None,
                start: torch.Tensor | None = None, return_state: bool = False):
        """Unroll over T steps, feeding each step the previous step's prediction.

        x: (B, T, C, H, W); prev: (B, 1, H, W) the probability map fed at the first step
        (None = zeros, as at the start of a sequence); state: (h, c) carried from an
        earlier call, each (B, fc, H/s, W/s) (None = zeros); start: (B, T) bool, where
        a new sequence begins: state and previous prediction are zeroed before that
        step. Returns logits (B, T, 1, H, W), and with ``return_state`` also (state,
        last probability map) to continue with.
        """
        b, t, c, hh, ww = x.shape
        feats = self.trunk(x.reshape(b * t, c, hh, ww))  # (B*T, F, h, w): frames independent
        feats = feats.reshape(b, t, *feats.shape[1:])  # (B, T, F, h, w)
        if prev is None:
            prev = x.new_zeros(b, 1, hh, ww)
        if state is None:
            state = self.zero_state(feats[:, 0])
        logits = []
        for step in range(t):
            if start is not None and bool(start[:, step].any()):
                keep = (~start[:, step]).to(x.dtype).view(b, 1, 1, 1)
                prev, state = prev * keep, (state[0] * keep, state[1] * keep)
            r = self.rec(prev)  # (B, R, h, w)
            state = self.cell(torch.cat([feats[:, step], r], dim=1), state)  # h, c: (B, fc, h, w)
            out = self.up(self.fc2(state[0]), (hh, ww))  # (B, 1, H, W)
            logits.append(out)
            prev = torch.sigmoid(out)
        y = torch.stack(logits, dim=1)  # (B, T, 1, H, W)
        if return_state:
            return y, state, prev
        return y

    def init_from(self, cnn_state: dict[str, torch.Tensor], forget_bias: float = 1.0,
                  output_bias: float = 1.0) -> list[str]:
        """Start from a trained ``cnn``: its trunk, second 1x1 layer and deconvolution
        copied, and its first 1x1 layer (trunk features -> ``fc`` channels, the layer the
        LSTM replaces) as the LSTM's cell input g = tanh(W x + b) from the trunk features.

        The input, forget and output gates start at their biases alone (their weights
        zeroed; training grows them): forget f = sigmoid(``forget_bias``), input i = 1 - f
        (bias -``forget_bias``), so c = f c_prev + (1 - f) g is a moving average of g over
        about 1 / (1 - f) frames (3.7 at bias 1) and stays within |g| < 1, where tanh(c)
        is not saturated (input 2 and forget 1 made c settle at 3.3 g, tanh(c) flat at 1
        for most of the cells); output o = sigmoid(``output_bias``). On a still scene the
        initialised network then settles at h = o tanh(g), following the cnn's
        ReLU(W x + b) where it is positive. The prediction branch and the gates' input
        from it keep their fresh initialisation. Returns the names of the copied tensors
        (``fc1`` ones included).
        """
        own = self.state_dict()
        shared = ("trunk", "fc2", "up")
        copied = {k: v for k, v in cnn_state.items()
                  if k.split(".")[0] in shared and k in own and own[k].shape == v.shape}
        self.load_state_dict(copied, strict=False)
        names = sorted(copied)
        w, bias = cnn_state.get("fc1.0.weight"), cnn_state.get("fc1.0.bias")
        hid, feat = self.fc_channels, self.feat_channels
        if w is not None and tuple(w.shape) == (hid, feat, 1, 1):
            with torch.no_grad():
                gates = self.cell.gates  # rows: input, forget, cell input, output (hid each)
                g = slice(2 * hid, 3 * hid)
                gates.weight[g, :feat].copy_(w)
                gates.bias[g].copy_(bias)
                for rows, b in ((slice(0, hid), -forget_bias), (slice(hid, 2 * hid), forget_bias),
                                (slice(3 * hid, 4 * hid), output_bias)):
                    gates.weight[rows].zero_()
                    gates.bias[rows].fill_(b)
            names += ["fc1.0.weight", "fc1.0.bias"]
        return names
