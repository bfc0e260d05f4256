"""`python -m platform.bench controller POLICY_DIR [--steps 5000] [--warmup 200]`: the controller's time per tick.

Runs the exported policy's controller (platform/deploy) on the project's model, on one core (the
process pinned to CPU 0, onnxruntime on one thread), through the play command's default script over
and over (so the state machine re-plans at every command, as it does live), and times each tick:

- ``policy``: the one onnxruntime call (observation in, action and LSTM state out);
- ``step``: what the controller computes per tick: the queued commands into the state machine, the
  reference window, the observation, the policy, q_des and the write, plus one evaluation of the PD
  law (a motor driver runs it; the simulator runs it at every physics step). The physics itself is
  not counted: on a robot it is the world.

The budget of a tick is 10 ms (100 Hz). Prints one JSON line last: ``{"policy_p50_us", "policy_p99_us",
"step_p50_us", "step_p99_us", "steps", ...}``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from platform.bench.host import HostClock
from platform.deploy.controller import Controller
from platform.deploy.spec import load_spec
from platform.play import DEFAULT_SCRIPT, Script, make_robot
from platform.cli import OneLineArgumentParser


def bench_controller(policy_dir: Path, steps: int, warmup: int, script: str = DEFAULT_SCRIPT) -> dict[str, Any]:
    """Time ``steps`` ticks after ``warmup`` untimed ones (module docstring)."""
    spec = load_spec(policy_dir)
    robot = make_robot(spec)
    controller = Controller(policy_dir, robot, threads=1)
    skills = [c for c in controller.commands if c in controller.library.skills]
    states = [c for c in controller.commands if c not in skills]
    policy_us, step_us = [], []
    runner = None
    for i in range(warmup + steps):
        if runner is None:
            runner = Script(script, states, skills, spec.control_hz)
            controller.reset(command=runner.first)
            runner.start()
        due = runner.due(controller.steps + 1, controller.sm.skill_done)
        if due is False:
            runner = None
            continue
        if due is not None:
            controller.command(due)
        tick = controller.step()
        t0 = time.perf_counter()
        robot.pd_torque()
        pd_s = time.perf_counter() - t0
        if i >= warmup:
            policy_us.append(tick.policy_s * 1e6)
            step_us.append((tick.compute_s + pd_s) * 1e6)
    p = lambda values, q: round(float(np.percentile(values, q)), 1)  # noqa: E731
    return {
        "policy_p50_us": p(policy_us, 50), "policy_p99_us": p(policy_us, 99),
        "step_p50_us": p(step_us, 50), "step_p99_us": p(step_us, 99),
        "policy_max_us": p(policy_us, 100), "step_max_us": p(step_us, 100),
        "steps": len(step_us), "budget_us": 1e6 / spec.control_hz, "threads": 1,
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = OneLineArgumentParser(prog="python -m platform.bench controller", description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", type=Path, help="an exported policy folder (python -m platform.export)")
    parser.add_argument("--steps", type=int, default=5000, help="timed ticks (default 5000: 50 s of control)")
    parser.add_argument("--warmup", type=int, default=200, help="untimed ticks first (default 200)")
    parser.add_argument("--cpu", type=int, default=0, help="the CPU the process is pinned to (default 0)")
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.steps < 1 or args.warmup < 0:
        raise ValueError(f"--steps must be >= 1 and --warmup >= 0, got {args.steps}, {args.warmup}")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})
    clock = HostClock()
    result = bench_controller(args.policy, args.steps, args.warmup)
    result.update(clock.figures())  # host_busy_share: whether anything else ran beside it
    print(f"policy p50 {result['policy_p50_us']} us, p99 {result['policy_p99_us']} us; "
          f"step p50 {result['step_p50_us']} us, p99 {result['step_p99_us']} us (budget {result['budget_us']:.0f} us)")
    print(json.dumps(result))
