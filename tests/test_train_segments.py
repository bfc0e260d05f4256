"""The training-mode LSTM (platform/learning/segments.py): the same outputs and gradients as
TorchRL's pad backend, on trajectories that restart mid-row and start from recorded hidden states."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import LSTMModule, set_recurrent_mode

from platform.learning.segments import SegmentLSTMModule, segment_index

KEYS = dict(in_keys=["x", ("rs", "h"), ("rs", "c"), "is_init"], out_keys=["y", ("next", "rs", "h"), ("next", "rs", "c")])


def test_segment_index_cuts_rows_at_every_episode_start() -> None:
    # rows [F F T F] and [F F F F]: segments [0 1], [2 3], [4 5 6 7] (flattened steps); L = 4
    is_init = torch.tensor([[False, False, True, False], [False, False, False, False]])
    pad_index, seg_of, pos_in, starts = segment_index(is_init)
    assert starts.tolist() == [0, 2, 4]
    assert seg_of.tolist() == [0, 0, 1, 1, 2, 2, 2, 2]
    assert pos_in.tolist() == [0, 1, 0, 1, 0, 1, 2, 3]
    assert pad_index.shape == (3, 4)
    assert pad_index[:, :2].tolist() == [[0, 1], [2, 3], [4, 5]] and pad_index[2].tolist() == [4, 5, 6, 7]


def _modules() -> tuple[SegmentLSTMModule, LSTMModule]:
    torch.manual_seed(0)
    ours = SegmentLSTMModule(input_size=5, hidden_size=8, num_layers=2, **KEYS)
    theirs = LSTMModule(input_size=5, hidden_size=8, num_layers=2, recurrent_backend="pad", **KEYS)
    theirs.lstm.load_state_dict(ours.lstm.state_dict())
    return ours, theirs


def _batch(b: int = 4, t: int = 7) -> TensorDict:
    g = torch.Generator().manual_seed(1)
    is_init = torch.rand(b, t, 1, generator=g) < 0.25
    is_init[0, 0] = True  # row 0 starts an episode; the others continue from a recorded state
    h = torch.randn(b, t, 2, 8, generator=g) * (~is_init).unsqueeze(-1)  # zero at starts, as a rollout records
    c = torch.randn(b, t, 2, 8, generator=g) * (~is_init).unsqueeze(-1)
    return TensorDict({"x": torch.randn(b, t, 5, generator=g), "is_init": is_init, "rs": {"h": h, "c": c}}, [b, t])


def test_outputs_and_gradients_equal_torchrl_pad_backend() -> None:
    ours, theirs = _modules()
    batch = _batch()
    assert batch["is_init"][:, 1:].any()  # the split path is exercised
    with set_recurrent_mode(True):
        y_ours = ours(batch.clone())["y"]
        y_theirs = theirs(batch.clone())["y"]
    assert torch.allclose(y_ours, y_theirs, atol=1e-6)
    (y_ours * torch.arange(8.0)).sum().backward()
    (y_theirs * torch.arange(8.0)).sum().backward()
    for (name, p), q in zip(ours.lstm.named_parameters(), theirs.lstm.parameters()):
        assert torch.allclose(p.grad, q.grad, atol=1e-5), name


def test_sequential_mode_equals_torchrl() -> None:
    ours, theirs = _modules()
    step = _batch()[:, 2]  # (B,) one step, with some is_init rows
    a, b = ours(step.clone()), theirs(step.clone())
    for key in ("y", ("next", "rs", "h"), ("next", "rs", "c")):
        assert torch.allclose(a[key], b[key], atol=1e-6), key


@pytest.mark.skipif(
    not torch.ops.mkldnn._is_mkldnn_bf16_supported(),
    reason="needs a CPU with native bf16 (AVX-512-BF16 / AMX): oneDNN has no bf16 LSTM elsewhere, and "
    "model.precision=bf16 falls back to float32 there (policy.use_bf16)",
)
def test_bf16_autocast_stays_close_and_returns_float32() -> None:
    ours, _ = _modules()
    fast = SegmentLSTMModule(input_size=5, hidden_size=8, num_layers=2, autocast_dtype=torch.bfloat16, **KEYS)
    fast.lstm.load_state_dict(ours.lstm.state_dict())
    batch = _batch()
    with set_recurrent_mode(True):
        y32, y16 = ours(batch.clone())["y"], fast(batch.clone())["y"]
    assert y16.dtype == torch.float32
    assert (y16 - y32).abs().max() < 0.03  # bf16 keeps 8 mantissa bits: |h| < 1, errors ~1e-2
