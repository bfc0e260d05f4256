"""`python -m platform.bench lstm [--repeats N]`: what one training pass of the policy's LSTM costs on this CPU.

The PPO update's arithmetic is mostly one 2 x 64 ``nn.LSTM`` (input 64: the projection's width) run forward and
backward over a minibatch's padded segments (75 x 24 at the defaults). On one torch thread, float32, with the
variants alternated ``--repeats`` times in one process (so machine noise hits all alike), this times:

- the minibatch's shape, and the same frames with no recurrence (1,800 segments of 1 step);
- 38 / 75 / 150 / 300 segments of 24 steps (is the time linear in the frames?);
- ATen's LSTM (oneDNN disabled) against oneDNN's;
- the same cell as a Python loop (one input GEMM for all steps, then an ``addmm`` and the gates per step).

The last line printed is a JSON object of medians in ms and the achieved GFLOP/s of the minibatch shape
(forward 2 layers x 2 x 4H x (D + H) per frame, backward twice that). platform/learning/README.md quotes it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import torch
from platform.cli import OneLineArgumentParser

HIDDEN, INPUT, STEPS = 64, 64, 24


def _pass(lstm: torch.nn.LSTM, segments: int, steps: int) -> Callable[[], None]:
    x = torch.randn(segments, steps, INPUT, requires_grad=True)
    h0 = torch.zeros(lstm.num_layers, segments, HIDDEN)

    def run() -> None:
        y, _ = lstm(x, (h0, h0))
        y.sum().backward()

    return run


def _aten(run: Callable[[], None]) -> Callable[[], None]:
    def aten() -> None:
        torch.backends.mkldnn.enabled = False
        try:
            run()
        finally:
            torch.backends.mkldnn.enabled = True

    return aten


def _python_loop(lstm: torch.nn.LSTM, segments: int, steps: int) -> Callable[[], None]:
    """The LSTM's arithmetic as a Python loop over steps, with the same weights."""
    x = torch.randn(segments, steps, INPUT, requires_grad=True)

    def run() -> None:
        inp = x
        for layer in range(lstm.num_layers):
            w_ih, w_hh = getattr(lstm, f"weight_ih_l{layer}"), getattr(lstm, f"weight_hh_l{layer}")
            bias = getattr(lstm, f"bias_ih_l{layer}") + getattr(lstm, f"bias_hh_l{layer}")
            gates_x = torch.addmm(bias, inp.reshape(segments * steps, -1), w_ih.t()).reshape(segments, steps, -1)
            h = c = x.new_zeros(segments, HIDDEN)
            outs = []
            for t in range(steps):
                i, f, g, o = torch.addmm(gates_x[:, t], h, w_hh.t()).chunk(4, 1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
                outs.append(h)
            inp = torch.stack(outs, 1)
        inp.sum().backward()

    return run


def run(repeats: int) -> dict[str, float]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _measure(repeats)
    finally:
        torch.set_num_threads(threads)


def _measure(repeats: int) -> dict[str, float]:
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(INPUT, HIDDEN, 2, batch_first=True)
    minibatch = _pass(lstm, 75, STEPS)
    cases: dict[str, Callable[[], None]] = {
        "minibatch_75x24_ms": minibatch,
        "no_recurrence_1800x1_ms": _pass(lstm, 1800, 1),
        **{f"segments_{s}x24_ms": _pass(lstm, s, STEPS) for s in (38, 150, 300)},
        "aten_75x24_ms": _aten(minibatch),
        "python_loop_75x24_ms": _python_loop(lstm, 75, STEPS),
    }
    for case in cases.values():  # warm-up: oneDNN's primitives, allocator
        case()
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, case in cases.items():
            t0 = time.perf_counter()
            case()
            times[name].append(time.perf_counter() - t0)
    result = {name: round(statistics.median(v) * 1e3, 3) for name, v in times.items()}
    flop_per_frame = 3 * 2 * (2 * 4 * HIDDEN * (INPUT + HIDDEN))  # forward + backward (2x), 2 layers
    result["minibatch_gflop_per_s"] = round(flop_per_frame * 75 * STEPS / result["minibatch_75x24_ms"] / 1e6, 2)
    result["repeats"] = repeats
    return result


def main(argv: list[str]) -> None:
    p = OneLineArgumentParser(prog="python -m platform.bench lstm", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=15, help="timed rounds of every variant (default 15)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    print(json.dumps(run(args.repeats)))
