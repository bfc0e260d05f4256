"""`python -m platform.bench train`: training frames/s (collection AND updates) vs env-only frames/s.

Both in the same run, on the same env, interleaved (one training iteration, then the same number
of env-only steps with random actions, repeated), so machine noise hits both alike. The last
line is a JSON object: train_frames_per_s, env_frames_per_s, ratio, and the split of a training
iteration into collection (policy + env) and update (GAE + PPO epochs), and, for the choice of
collection loop, TorchRL's SyncDataCollector with the same actor and critic on the same env.

CPU figures (the process's CPU time over all its threads, ``time.process_time``): train_cpu_s and
env_cpu_s per iteration, and packing_bound_ratio = env-only wall time per iteration x cores / training
CPU per iteration, the most any scheduling of the same training work on this machine's cores could
reach (doing less work is the only way past it).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from platform import keys
from platform.bench.host import HostClock, usable_cpus
from platform.learning.trainer import Trainer
from platform.cli import OneLineArgumentParser
from platform.paths import CONFIG_DIR as CONF



def _parse(argv: list[str]) -> argparse.Namespace:
    p = OneLineArgumentParser(prog="python -m platform.bench train", description=__doc__)
    p.add_argument("--exp", default="locomotion", help="conf/exp preset (default: locomotion)")
    p.add_argument("--num-envs", type=int, default=None, help="B (default: the config's env.num_envs)")
    p.add_argument("--threads", type=int, default=None, help="MuJoCo threads (default: env.threads)")
    p.add_argument("--iterations", type=int, default=6, help="timed training iterations (after one warm-up)")
    p.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. algo.epochs=3")
    return p.parse_args(argv)


@torch.no_grad()
def _env_only(trainer: Trainer, steps: int) -> float:
    """Seconds for ``steps`` env steps of all B envs with uniform random actions (resets included)."""
    env = trainer.env
    td = trainer.rollout.td if trainer.rollout.td is not None else env.reset()
    spec = env.action_spec
    t0 = time.perf_counter()
    for _ in range(steps):
        td.set(keys.ACTION, spec.rand())
        _, td = env.step_and_maybe_reset(td)
    return time.perf_counter() - t0


@torch.no_grad()
def _torchrl_collector(trainer: Trainer, batches: int) -> float:
    """Frames/s of TorchRL's Collector (formerly SyncDataCollector) with the same actor + critic on the same env."""
    from tensordict.nn import TensorDictSequential
    from torchrl.collectors import Collector

    frames_per_batch = trainer.num_envs * trainer.tr.rollout_steps
    policy = TensorDictSequential(trainer.ac.actor, trainer.ac.critic)
    collector = Collector(trainer.env, policy, frames_per_batch=frames_per_batch,
                                  total_frames=frames_per_batch * (batches + 1))
    it = iter(collector)
    next(it)  # warm-up
    t0 = time.perf_counter()
    for _ in range(batches):
        next(it)
    elapsed = time.perf_counter() - t0
    collector.shutdown()
    return frames_per_batch * batches / elapsed


def run(args: argparse.Namespace) -> dict[str, float]:
    overrides = [f"+exp={args.exp}", "logger=none", "trainer.progress_bar=false", *args.overrides]
    if args.num_envs is not None:
        overrides.append(f"env.num_envs={args.num_envs}")
    if args.threads is not None:
        overrides.append(f"env.threads={args.threads}")
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=overrides)
    host = HostClock()
    cpus = usable_cpus()
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp))
        trainer._restart_env()
        trainer._iteration()  # warm-up
        train_s = env_s = collect_s = update_s = train_cpu = env_cpu = 0.0
        frames = 0
        for _ in range(args.iterations):
            cpu = time.process_time()
            m = trainer._iteration()
            train_cpu += time.process_time() - cpu
            train_s += m["iteration_s"]  # wall time (with trainer.overlap the update runs beside the collection)
            collect_s, update_s = collect_s + m["collect_s"], update_s + m["update_s"]
            frames += trainer.num_envs * trainer.tr.rollout_steps
            cpu = time.process_time()
            env_s += _env_only(trainer, trainer.tr.rollout_steps)
            env_cpu += time.process_time() - cpu
        torchrl_fps = _torchrl_collector(trainer, 2)
        trainer.ppo.close()
    return {
        "train_frames_per_s": frames / train_s,
        "env_frames_per_s": frames / env_s,
        "ratio": env_s / train_s,
        "collect_frames_per_s": frames / collect_s,
        "update_share": update_s / train_s,  # with trainer.overlap: the update thread's time over the wall time
        "train_cpu_s_per_iteration": train_cpu / args.iterations,
        "env_cpu_s_per_iteration": env_cpu / args.iterations,
        # no scheduling of the same work beats its CPU time spread over every core
        "packing_bound_ratio": (env_s / args.iterations) * cpus / (train_cpu / args.iterations),
        "overlap": bool(trainer.tr.overlap),
        "torchrl_collector_frames_per_s": torchrl_fps,
        "num_envs": trainer.num_envs,
        "rollout_steps": trainer.tr.rollout_steps,
        "epochs": trainer.acfg.epochs,
        "minibatches": trainer.acfg.minibatches,
        "critic": str(cfg.model.critic) + ("+privileged" if cfg.model.privileged_critic else ""),
        "parallel_critic": trainer.ppo.actor_loss is not None,
        "threads": int(cfg.env.threads),
        "frames": frames,
        **host.figures(),
    }


def main(argv: list[str]) -> None:
    result = run(_parse(argv))
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}))
