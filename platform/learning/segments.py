"""Recurrent-mode LSTM for training: one unpacked ``nn.LSTM`` call over gathered episode segments.

TorchRL's ``LSTMModule`` (pad backend) splits a (b, T) batch at every ``is_init`` and runs the pieces
as a *packed* sequence. On the CPU a packed ``nn.LSTM`` falls back to ATen's per-step loop, whose
backward (``SliceBackward``, ``AddmmBackward`` per time step) made one PPO gradient step ~100 ms at
b = 64, T = 24 (profile in platform/learning/README.md). An *unpacked* ``nn.LSTM`` runs oneDNN's fused
RNN kernel (``mkldnn_rnn_layer`` and its backward), several times faster, and padding at the END of a
segment does not change the outputs at its valid steps (an LSTM is causal), so packing buys nothing
when the final hidden state is not needed (training never reads it).

:class:`SegmentLSTMModule` is an ``LSTMModule`` whose sequential mode (collection) computes what
TorchRL's does without reshaping the tensordict, and whose recurrent mode (the loss) does:

1. segments: a new segment starts at t = 0 of every row and at every ``is_init``;
2. one gather of the inputs into a (S, L, D) tensor (L = the longest segment; the tail of a shorter
   segment holds arbitrary frames, never read back);
3. one ``nn.LSTM`` call from each segment's recorded hidden state (zero where ``is_init``, exactly as
   sequential mode zeroes it), optionally under bf16 autocast (``model.precision: bf16``: the AMX /
   AVX-512-BF16 units of the CPU; weights, gradients and the optimizer stay float32);
4. one gather of the outputs back to (b, T, H).

Recurrent-mode outputs equal the sequential-mode outputs step by step (a test), as TorchRL's do.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.modules import LSTMModule


def segment_index(is_init: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where each step of a (b, T) batch goes when rows are cut at ``is_init`` into padded segments.

    Args:
        is_init: (b, T) bool; True where an episode starts (t = 0 always starts a segment).

    Returns:
        pad_index: (S, L) int64 into the flattened b * T steps; padding points at step 0 (an LSTM is
            causal: what fills a segment's tail never reaches its valid outputs, which alone are read).
        seg_of: (b * T,) int64 segment of each flattened step.
        pos_in: (b * T,) int64 position of each step inside its segment.
        starts: (S,) int64 flattened index of each segment's first step.

    Example: is_init rows [F F T F], [F F F F] -> segments [0 1], [2 3], [4 5 6 7]: S = 3, L = 4.
    """
    b, steps = is_init.shape
    start = is_init.clone()
    start[:, 0] = True
    flat = start.reshape(-1)
    starts = flat.nonzero().flatten()
    seg_of = torch.cumsum(flat.long(), 0) - 1
    pos_in = torch.arange(b * steps) - starts[seg_of]
    length = int(pos_in.max()) + 1
    pad_index = torch.zeros((starts.numel(), length), dtype=torch.int64)
    pad_index[seg_of, pos_in] = torch.arange(b * steps)
    return pad_index, seg_of, pos_in, starts


class SegmentLSTMModule(LSTMModule):
    """``LSTMModule`` with a fast recurrent mode and a lean sequential step (module docstring);
    inputs its fast paths do not cover (other batch shapes, no recurrent state) go to TorchRL's.

    Args:
        autocast_dtype: None (float32) or torch.bfloat16: the recurrent-mode LSTM under CPU autocast.
        **kwargs: as ``torchrl.modules.LSTMModule``.
    """

    def __init__(self, *args, autocast_dtype: torch.dtype | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.autocast_dtype = autocast_dtype

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.recurrent_mode:
            if tensordict.ndim == 1 and self.in_keys[1] in tensordict.keys(include_nested=True):
                return self._step(tensordict)
            return super().forward(tensordict)
        if tensordict.ndim != 2:
            return super().forward(tensordict)
        value_key, h_key, c_key, init_key = self.in_keys
        x = tensordict.get(value_key)  # (b, T, D)
        b, steps = x.shape[:2]
        is_init = tensordict.get(init_key).reshape(b, steps)
        h_all, c_all = tensordict.get(h_key, None), tensordict.get(c_key, None)  # (b, T, layers, H)
        if h_all is None:
            shape = (b, steps, self.lstm.num_layers, self.lstm.hidden_size)
            h_all, c_all = x.new_zeros(shape), x.new_zeros(shape)
        if not bool(is_init[:, 1:].any()):
            y = self._run(x, h_all[:, 0], c_all[:, 0], is_init[:, 0])
        else:
            pad_index, seg_of, pos_in, starts = segment_index(is_init)
            flat_x = x.reshape(b * steps, -1)
            h0 = h_all.reshape(b * steps, *h_all.shape[2:])[starts]
            c0 = c_all.reshape(b * steps, *c_all.shape[2:])[starts]
            y_pad = self._run(flat_x[pad_index], h0, c0, is_init.reshape(-1)[starts])
            y = y_pad[seg_of, pos_in].reshape(b, steps, -1)
        tensordict.set(self.out_keys[0], y)
        return tensordict

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Sequential mode on a (B,) batch, as TorchRL's but with no reshaping of the tensordict.

        x (B, D); hidden (B, layers, H) zeroed where is_init (B, 1); writes out (B, H) and the next
        hidden (B, layers, H) under out_keys[1:].
        """
        x = tensordict.get(self.in_keys[0])
        keep = (~tensordict.get(self.in_keys[3]).reshape(-1)).to(x.dtype).reshape(1, -1, 1)
        tensordict.set(self.out_keys[0], self.step_state(tensordict, x, keep))
        return tensordict

    def step_state(self, tensordict: TensorDictBase, x: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """One sequential step of x (B, D) from the state in tensordict, zeroed where keep (1, B, 1) is 0;
        writes the next state (B, layers, H) under out_keys[1:] and returns the output (B, H)."""
        h = tensordict.get(self.in_keys[1]).transpose(0, 1) * keep  # (layers, B, H), a new contiguous tensor
        c = tensordict.get(self.in_keys[2]).transpose(0, 1) * keep
        y, (h, c) = self.lstm(x.unsqueeze(1), (h, c))
        tensordict.set(self.out_keys[1], h.transpose(0, 1))
        tensordict.set(self.out_keys[2], c.transpose(0, 1))
        return y.squeeze(1)

    def _run(self, x: torch.Tensor, h0: torch.Tensor, c0: torch.Tensor, zero: torch.Tensor) -> torch.Tensor:
        """nn.LSTM on x (S, L, D) from (h0, c0) (S, layers, H), zeroed where ``zero`` (S,); -> (S, L, H)."""
        keep = (~zero).to(h0.dtype).reshape(-1, 1, 1)
        hidden = ((h0 * keep).transpose(0, 1).contiguous(), (c0 * keep).transpose(0, 1).contiguous())
        if self.autocast_dtype is None:
            return self.lstm(x, hidden)[0]
        with torch.autocast("cpu", dtype=self.autocast_dtype):
            y = self.lstm(x, hidden)[0]
        return y.float()
