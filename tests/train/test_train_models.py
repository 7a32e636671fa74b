"""Every registered network: output shape, finite values, gradients, for both tasks."""

import pytest
import torch

from pourgen.errors import UserError
from train.models import MODELS, TASKS, build_model

torch.set_num_threads(2)

# small sizes that are not multiples of the trunk stride, to exercise the cropping
SIZES = {"detection": (45, 70), "tracking": (25, 33)}
SMALL = {"detection": (4, 4, 8, 8, 8), "tracking": (4, 8, 8)}


def _inputs(name, task, batch=2, frames=3):
    c = TASKS[task].in_channels
    h, w = SIZES[task]
    if name == "cnn":
        return torch.rand(batch, c, h, w)
    return torch.rand(batch, frames, c, h, w)


@pytest.mark.parametrize("task", sorted(TASKS))
@pytest.mark.parametrize("name", sorted(MODELS))
def test_shape_finite_backward(name, task):
    torch.manual_seed(0)
    kw = {"conv_channels": SMALL[task], "fc_channels": 8}
    if name == "mfcnn":
        kw["frames"] = 3
    if name == "lstm":
        kw["rec_channels"] = (4, 4, 4)
    model = build_model(name, task, **kw)
    x = _inputs(name, task)
    h, w = SIZES[task]
    if name == "lstm":
        prev = (torch.rand(2, 1, h, w) > 0.5).float()
        y = model(x, prev)
        assert y.shape == (2, 3, 1, h, w)
    else:
        y = model(x)
        assert y.shape == (2, 1, h, w)
    assert torch.isfinite(y).all()
    y.square().mean().backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_trunk_depth_is_the_papers():
    assert TASKS["detection"].conv_layers == 5
    assert TASKS["tracking"].conv_layers == 3
    model = build_model("cnn", "detection")
    convs = [m for m in model.trunk if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 5 and model.stride == 32


@pytest.mark.parametrize("name", sorted(MODELS))
def test_pooled_layers_set_the_output_grid(name):
    """With 3 of the 5 detection layers pooled, the trunk's grid is the input's / 8 (ceil),
    the output still one logit per pixel; a count outside 0..5 is a user error."""
    torch.manual_seed(0)
    kw = {"conv_channels": SMALL["detection"], "fc_channels": 8, "pooled_layers": 3}
    if name == "mfcnn":
        kw["frames"] = 3
    model = build_model(name, "detection", **kw)
    assert model.stride == 8
    pools = [m for m in model.trunk if isinstance(m, torch.nn.MaxPool2d)]
    assert len(pools) == 3
    h, w = SIZES["detection"]
    x = _inputs(name, "detection")
    feats = model.trunk(x.reshape(-1, *x.shape[-3:]))
    assert feats.shape[-2:] == (-(-h // 8), -(-w // 8))
    y = model(x)
    assert y.shape[-2:] == (h, w) and torch.isfinite(y).all()
    for bad in (-1, 6):
        with pytest.raises(UserError, match="pooled_layers"):
            build_model(name, "detection", conv_channels=SMALL["detection"], pooled_layers=bad)


def test_lstm_state_carries_over_chunks():
    """Running 4 frames at once equals running 2 + 2 with the state passed on."""
    torch.manual_seed(1)
    model = build_model("lstm", "tracking", conv_channels=(4, 8, 8), fc_channels=8,
                        rec_channels=(4, 4, 4)).eval()
    x = torch.rand(1, 4, 4, 25, 33)
    with torch.no_grad():
        whole = model(x)
        first, state, prev = model(x[:, :2], return_state=True)
        second = model(x[:, 2:], prev, state)
    assert torch.allclose(whole, torch.cat([first, second], dim=1), atol=1e-6)


def _small_lstm(seed=1):
    """A small lstm whose weights are scaled up, so that its feedback is strong."""
    torch.manual_seed(seed)
    model = build_model("lstm", "tracking", conv_channels=(4, 8, 8), fc_channels=8,
                        rec_channels=(4, 4, 4)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(3.0)
    return model


def test_lstm_reads_the_previous_prediction():
    """The prediction fed back changes what the network says (the feedback is wired)."""
    model = _small_lstm()
    x = torch.rand(2, 1, 4, 25, 33)
    with torch.no_grad():
        blank = model(x, torch.zeros(2, 1, 25, 33))
        full = model(x, torch.ones(2, 1, 25, 33))
    assert (blank - full).abs().max() > 1e-2


def test_lstm_feeds_each_step_its_own_last_prediction():
    """Step 2 of one unroll is step 1's state and probability map fed in by hand."""
    model = _small_lstm()
    x = torch.rand(2, 2, 4, 25, 33)
    with torch.no_grad():
        both = model(x)
        first, state, prev = model(x[:, :1], return_state=True)
        assert torch.allclose(prev, torch.sigmoid(first[:, -1]))
        second = model(x[:, 1:], torch.sigmoid(first[:, -1]), state)
        cut = model(x[:, 1:], torch.zeros_like(prev), state)
    assert torch.allclose(both[:, 1], second[:, 0], atol=1e-6)
    assert (both[:, 1] - cut[:, 0]).abs().max() > 1e-2


def test_lstm_start_flag_begins_a_fresh_sequence():
    model = _small_lstm()
    x = torch.rand(2, 3, 4, 25, 33)
    start = torch.tensor([[False, True, False], [False, False, False]])
    with torch.no_grad():
        out = model(x, start=start)
        fresh = model(x[:1, 1:])  # lane 0 from its step 1, zero state and prediction
        whole = model(x[1:])
    assert torch.allclose(out[:1, 1:], fresh, atol=1e-6)
    assert torch.allclose(out[1:], whole, atol=1e-6)


def test_lstm_initialised_from_cnn():
    cnn = build_model("cnn", "tracking", conv_channels=(4, 8, 8), fc_channels=8)
    lstm = build_model("lstm", "tracking", conv_channels=(4, 8, 8), fc_channels=8)
    copied = lstm.init_from(cnn.state_dict())
    assert any(k.startswith("trunk.") for k in copied) and "up.deconv.weight" in copied
    assert "fc1.0.weight" in copied and not any(k.startswith("rec.") for k in copied)
    own = lstm.state_dict()
    for k in copied:
        if not k.startswith("fc1."):
            assert torch.equal(own[k], cnn.state_dict()[k])
    # the cnn's first 1x1 layer is the LSTM's cell input from the trunk features
    g = own["cell.gates.weight"][16:24, :8]
    assert torch.equal(g, cnn.state_dict()["fc1.0.weight"])
    assert torch.equal(own["cell.gates.bias"][16:24], cnn.state_dict()["fc1.0.bias"])


def test_lstm_cell_starts_unsaturated():
    """Initialised from a cnn, the gates start at their biases: input = 1 - forget, so
    on a still scene the cell settles at its input g (|c| < 1, tanh(c) far from flat)
    instead of g i / (1 - f) (3.3 g with input 2 and forget 1), and h = o tanh(g)."""
    torch.manual_seed(0)
    cnn = build_model("cnn", "tracking", conv_channels=(4, 8, 8), fc_channels=8)
    with torch.no_grad():
        cnn.fc1[0].weight.mul_(20)  # large inputs: g near +-1 at many cells
    lstm = build_model("lstm", "tracking", conv_channels=(4, 8, 8), fc_channels=8)
    lstm.init_from(cnn.state_dict())
    bias = lstm.state_dict()["cell.gates.bias"]
    assert torch.allclose(bias[:8], torch.full((8,), -1.0)) and torch.allclose(bias[8:16], torch.ones(8))
    u = torch.randn(2, lstm.cell.gates.in_channels - 8, 5, 6)
    state = (torch.zeros(2, 8, 5, 6), torch.zeros(2, 8, 5, 6))
    with torch.no_grad():
        g = torch.tanh(lstm.cell.gates(torch.cat([u, state[0]], 1))[:, 16:24])  # first step
        for _ in range(40):
            state = lstm.cell(u, state)
    assert g.abs().max() > 0.9  # the test's inputs reach the cell's range
    assert state[1].abs().max() < 1.0
    # settled: c tracks g (the h-dependence of g is the only drift), h = sigmoid(1) tanh(c)
    assert torch.allclose(state[0], torch.sigmoid(torch.tensor(1.0)) * torch.tanh(state[1]), atol=1e-6)


def test_bad_names_are_user_errors():
    with pytest.raises(UserError, match="unknown model"):
        build_model("resnet", "detection")
    with pytest.raises(UserError, match="unknown task"):
        build_model("cnn", "segmentation")
    with pytest.raises(UserError, match="conv_channels"):
        build_model("cnn", "tracking", conv_channels=(4, 4, 4, 4, 4))
