"""Dispatch `python -m platform.bench <suite> [options]` to the suite's module."""

from __future__ import annotations

import importlib
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering (videos) unless the user chose a backend; before mujoco loads

from platform.cli import bad_input_as_one_line, config_errors  # noqa: E402
from platform.learning.checkpoint import CheckpointError  # noqa: E402
from platform.learning.logging import RunFileError  # noqa: E402
from platform.learning.run_lock import RunFolderInUse  # noqa: E402
from platform.learning.trainer import TrainingDiverged  # noqa: E402

SUITES = {
    "env": "platform.bench.env",  # batched env vs raw mujoco.rollout stepping
    "train": "platform.bench.train",  # training frames/s vs env-only frames/s
    "learn": "platform.bench.learn",  # train for M minutes, then evaluate tracking
    "skills": "platform.bench.skills",  # kick and jump success rates of a trained run
    "controller": "platform.bench.controller",  # the exported policy's controller: time per 100 Hz tick
    "sim2sim": "platform.bench.sim2sim",  # the exported policy on another Go1 model beside ours: falls, tracking, kick/jump
    "faults": "platform.bench.faults",  # SIGKILL a tiny training at random moments, resume it: its files stay contiguous
    "lstm": "platform.bench.lstm",  # one training pass of the policy's LSTM on this CPU (why the update costs what it does)
}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in SUITES:
        sys.exit(f"usage: python -m platform.bench {{{','.join(SUITES)}}} [options]  (got {argv[:1] or 'nothing'})")
    bad_input = (ValueError, FileNotFoundError, CheckpointError, RunFileError, RunFolderInUse, TrainingDiverged,
                 *config_errors())
    with bad_input_as_one_line(f"python -m platform.bench {argv[0]}", bad_input):
        importlib.import_module(SUITES[argv[0]]).main(argv[1:])


if __name__ == "__main__":
    main()
