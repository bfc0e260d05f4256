"""`python -m platform.bench env`: the full batched env against raw MuJoCo stepping, in one run.

(a) the FULL environment: ``envs.factory.make_env`` from conf/config.yaml (randomization
``paper``, horizon 32), random actions, ``step_and_maybe_reset`` (resets included) under
``torch.inference_mode``; (b) raw stepping: one ``mujoco.rollout.Rollout(nthread=T)`` stepping
the same B models (the env's per-env randomized models) 4 physics steps per policy step under
fixed controls, no observations, rewards or resets. The two alternate in rounds so that machine
noise hits both alike. Progress goes to stderr; the last stdout line is one JSON object:
env_steps_per_s, raw_steps_per_s, ratio, num_envs, threads, obs_dim (env steps = B x policy steps).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable

import mujoco
import numpy as np
from mujoco import rollout
from tqdm import tqdm

from platform.bench.host import HostClock, usable_cpus
from platform.cli import OneLineArgumentParser
from platform.paths import CONFIG_DIR as CONF_DIR

WARMUP_STEPS = 20
ACTION_BANK = 64  # random actions drawn before timing and cycled through


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = OneLineArgumentParser(prog="python -m platform.bench env", description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=256, help="B, environments stepped together")
    parser.add_argument("--threads", type=int, default=2, help="T, MuJoCo stepping threads")
    parser.add_argument("--seconds", type=float, default=20.0, help="total timed seconds, both sides together")
    parser.add_argument("--rounds", type=int, default=10, help="alternations of (a) env and (b) raw")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--ceiling-resets", type=int, default=3, help="--subject ceiling: envs done and reset every step"
    )
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch intra-op threads (1: MuJoCo's T threads own the cores; torch's pool would compete)",
    )
    parser.add_argument(
        "--subject",
        choices=("env", "physics", "ceiling"),
        default="env",
        help=(
            "env: the full TorchRL env (the acceptance figure); physics: BatchedPhysics.step alone; "
            "ceiling: physics + partial resets inside a task-free TorchRL env (the best an env can do)"
        ),
    )
    args = parser.parse_args(argv)
    if not 0 <= args.ceiling_resets <= args.num_envs:
        parser.error(f"--ceiling-resets must lie in [0, --num-envs], got {args.ceiling_resets}")
    for key in ("num_envs", "threads", "rounds", "torch_threads"):
        if getattr(args, key) < 1:
            parser.error(f"--{key.replace('_', '-')} must be >= 1, got {getattr(args, key)}")
    if args.seconds <= 0:
        parser.error(f"--seconds must be > 0, got {args.seconds}")
    return args


def compose_config(num_envs: int, threads: int):  # noqa: ANN201 (omegaconf.DictConfig)
    """conf/config.yaml through Hydra's compose API, with the bench's overrides."""
    from hydra import compose, initialize_config_dir

    overrides = [
        f"env.num_envs={num_envs}",
        f"env.threads={threads}",
        "randomization=paper",
        "reference.horizon=32",
    ]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(config_name="config", overrides=overrides)


class EnvSide:
    """(a): the full TorchRL env, random actions, step_and_maybe_reset; one call = B env steps."""

    def __init__(self, cfg, seed: int) -> None:  # noqa: ANN001 (omegaconf.DictConfig)
        import torch

        from envs.demo_clips import demo_clips
        from envs.factory import make_env
        from platform import keys

        self._torch = torch
        self._action_key = keys.ACTION
        self.env = make_env(cfg, demo_clips(), seed=seed)
        self.physics = self.env.base_env.physics
        self.obs_dim = int(self.env.observation_spec[keys.OBSERVATION].shape[-1])
        torch.manual_seed(seed)
        with torch.inference_mode():
            self._actions = torch.stack([self.env.action_spec.rand() for _ in range(ACTION_BANK)])
            self._td = self.env.reset()
        self._i = 0
        self.resets = 0

    def step(self) -> None:
        with self._torch.inference_mode():
            self._td.set(self._action_key, self._actions[self._i % ACTION_BANK])
            self._i += 1
            out, self._td = self.env.step_and_maybe_reset(self._td)
        # bookkeeping outside the env's hot path, counted in its main-thread time: numpy's count (2 us)
        # rather than torch's sum (60-80 us a step on one thread)
        self.resets += int(np.count_nonzero(out["next", "done"].numpy()))

    def close(self) -> None:
        self.env.close()


class PhysicsSide:
    """BatchedPhysics.step alone (no task, no torch) under the raw side's fixed stand controls.

    Same models, same controls, same state as (b): the difference is the wrapper's own cost.
    """

    def __init__(self, cfg, seed: int) -> None:  # noqa: ANN001, ARG002 (omegaconf.DictConfig)
        from envs.physics import BatchedPhysics

        self.physics = BatchedPhysics(cfg.robot, int(cfg.env.num_envs), int(cfg.env.threads))
        stand = self.physics.stand_qpos[self.physics.index.joint_qpos]
        self._q_des = np.tile(stand, (self.physics.num_envs, 1))
        self.obs_dim = 0
        self.resets = 0

    def step(self) -> None:
        self.physics.step(self._q_des)

    def close(self) -> None:
        self.physics.close()


def _ceiling_env(cfg, resets_per_step: int):  # noqa: ANN001, ANN202 (DictConfig -> TransformedEnv)
    """A task-free TorchRL env: BatchedPhysics under stand controls, constant observations of the
    real size, ``resets_per_step`` envs done every step (reset with set_state). What remains of
    the full env's cost once the task's math is free: TorchRL's step/reset machinery + physics."""
    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded, Composite, Unbounded
    from torchrl.envs import EnvBase, TransformedEnv

    from envs.physics import BatchedPhysics
    from platform import keys

    class CeilingEnv(EnvBase):
        def __init__(self) -> None:
            physics = BatchedPhysics(cfg.robot, int(cfg.env.num_envs), int(cfg.env.threads))
            b = physics.num_envs
            super().__init__(batch_size=torch.Size([b]))
            self.physics = physics
            obs_dim = 30 + 19 * int(cfg.reference.pad_to)
            self.observation_spec = Composite({keys.OBSERVATION: Unbounded(shape=(b, obs_dim))}, shape=(b,))
            self.action_spec = Bounded(-1.0, 1.0, shape=(b, 12))
            self.reward_spec = Unbounded(shape=(b, 1))
            self._obs = torch.zeros(b, obs_dim)
            self._q_des = np.tile(physics.stand_qpos[physics.index.joint_qpos], (b, 1))
            self._qvel = np.zeros((b, physics.index.nv))
            self._stand = np.tile(physics.stand_qpos, (b, 1))
            self._i = 0

        def _outputs(self, done: torch.Tensor) -> TensorDict:
            out = {keys.OBSERVATION: self._obs.clone(), keys.REWARD: torch.zeros(self.batch_size[0], 1)}
            out.update({keys.DONE: done, keys.TERMINATED: done.clone(), keys.TRUNCATED: torch.zeros_like(done)})
            return TensorDict(out, batch_size=self.batch_size)

        def _step(self, tensordict: TensorDict) -> TensorDict:
            self.physics.step(self._q_des)
            done = torch.zeros(self.batch_size[0], 1, dtype=torch.bool)
            self._i += 1
            done[(self._i * 7 + np.arange(resets_per_step) * 13) % self.batch_size[0]] = True
            return self._outputs(done)

        def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:  # noqa: ANN003, ARG002
            mask = None if tensordict is None else tensordict.get("_reset", None)
            ids = np.arange(self.batch_size[0]) if mask is None else np.flatnonzero(mask.reshape(-1).numpy())
            self.physics.set_state(ids, self._stand[ids], self._qvel[ids])
            return self._outputs(torch.zeros(self.batch_size[0], 1, dtype=torch.bool))

        def _set_seed(self, seed: int | None) -> None:
            pass

    return TransformedEnv(CeilingEnv())


class CeilingSide(EnvSide):
    """The task-free env of :func:`_ceiling_env`, driven like (a)."""

    def __init__(self, cfg, seed: int, resets_per_step: int = 3) -> None:  # noqa: ANN001, ARG002 (DictConfig)
        import torch

        from platform import keys

        self._torch = torch
        self._action_key = keys.ACTION
        self.env = _ceiling_env(cfg, resets_per_step=resets_per_step)
        self.physics = self.env.base_env.physics
        self.obs_dim = int(self.env.observation_spec[keys.OBSERVATION].shape[-1])
        with torch.inference_mode():
            self._actions = torch.stack([self.env.action_spec.rand() for _ in range(ACTION_BANK)])
            self._td = self.env.reset()
        self._i = 0
        self.resets = 0


class RawSide:
    """(b): mujoco.rollout on the same B models, 4 substeps per call, fixed controls."""

    def __init__(self, physics) -> None:  # noqa: ANN001 (envs.physics.BatchedPhysics)
        self.models = physics.models()
        b, substeps = len(self.models), physics.substeps
        model = self.models[0]
        self.datas = [mujoco.MjData(model) for _ in range(physics.threads)]
        self.rollout = rollout.Rollout(nthread=physics.threads)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, physics.index.stand_key)
        nstate = mujoco.mj_stateSize(model, spec)
        state = np.empty(nstate)
        mujoco.mj_getState(model, data, state, spec)
        self.state0 = np.tile(state, (b, 1))
        self.control = np.tile(model.key_ctrl[physics.index.stand_key], (b, substeps, 1))
        self.states = np.empty((b, substeps, nstate))
        self.sensordata = np.empty((b, substeps, model.nsensordata))
        self.substeps = substeps

    def step(self) -> None:
        self.rollout.rollout(
            self.models,
            self.datas,
            self.state0,
            self.control,
            skip_checks=True,
            nstep=self.substeps,
            state=self.states,
            sensordata=self.sensordata,
        )
        self.state0[:] = self.states[:, -1]  # continue from the final state next call

    def close(self) -> None:
        self.rollout.close()


def timed(step: Callable[[], None], seconds: float) -> tuple[int, float, float, float]:
    """Call ``step`` for about ``seconds`` wall time; return (calls, wall seconds, CPU seconds,
    main-thread CPU seconds).

    CPU seconds are the process's, summed over all its threads (time.process_time); main-thread
    CPU is the calling thread's alone (time.thread_time).
    """
    calls, start, cpu_start, main_start = 0, time.perf_counter(), time.process_time(), time.thread_time()
    while True:
        step()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls, elapsed, time.process_time() - cpu_start, time.thread_time() - main_start


class PhysicsClock:
    """Main-thread CPU seconds spent inside ``physics.step`` (wraps the instance's step, for timing only).

    The main thread's CPU outside the physics call is the env's own work (task, transforms,
    TorchRL), the figure least disturbed by other processes on a shared machine. ``physics`` may be
    any object with a ``step`` method: ``BatchedPhysics._batch`` clocks MuJoCo's C call alone.
    """

    def __init__(self, physics) -> None:  # noqa: ANN001 (envs.physics.BatchedPhysics, or its mujoco.batch.Batch)
        self.seconds = 0.0
        step = physics.step

        def clocked(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            start = time.thread_time()
            try:
                return step(*args, **kwargs)
            finally:
                self.seconds += time.thread_time() - start

        physics.step = clocked


def cpu_figures(totals: dict[str, list], threads: int, cpus: int) -> dict[str, float]:
    """CPU ms per policy step of each side, the ratio they predict on an idle machine, and the most any
    overlap of the env's work could reach.

    On a shared machine wall time depends on the neighbours' load; CPU time much less. If the
    env's CPU beyond raw stepping is single-threaded Python (it is: the task and TorchRL), an idle
    T-core machine would give ratio = (raw_cpu / T) / (raw_cpu / T + (env_cpu - raw_cpu)).
    ``packing_bound_ratio``: a step takes at least its CPU time spread over every one of the ``cpus``
    cores, so no scheme that overlaps the env's work with the physics, without doing less of it, can beat
    raw wall time per step / (env_cpu / cpus).
    """
    env_cpu = 1e3 * totals["env"][2] / totals["env"][0]
    raw_cpu = 1e3 * totals["raw"][2] / totals["raw"][0]
    raw_wall = 1e3 * totals["raw"][1] / totals["raw"][0]
    physics = raw_cpu / threads
    return {
        "env_cpu_ms_per_step": round(env_cpu, 3),
        "raw_cpu_ms_per_step": round(raw_cpu, 3),
        "idle_ratio_estimate": round(physics / (physics + max(env_cpu - raw_cpu, 0.0)), 4),
        "packing_bound_ratio": round(raw_wall * cpus / env_cpu, 4),
    }


def run(args: argparse.Namespace) -> dict:
    """Build both sides, alternate them in rounds, return the figures (steps = B x policy steps)."""
    import torch

    torch.set_num_threads(args.torch_threads)
    host = HostClock()
    cfg = compose_config(args.num_envs, args.threads)
    if args.subject == "ceiling":
        env = CeilingSide(cfg, args.seed, resets_per_step=args.ceiling_resets)
    else:
        env = {"env": EnvSide, "physics": PhysicsSide}[args.subject](cfg, args.seed)
    raw = RawSide(env.physics)
    clock = PhysicsClock(env.physics)
    c_clock = PhysicsClock(env.physics._batch)  # MuJoCo's batch step call inside it
    for _ in range(WARMUP_STEPS):
        env.step()
        raw.step()
    env.resets, clock.seconds, c_clock.seconds = 0, 0.0, 0.0
    per_side = args.seconds / (2 * args.rounds)
    totals = {"env": [0, 0.0, 0.0, 0.0], "raw": [0, 0.0, 0.0, 0.0]}
    progress = tqdm(range(args.rounds), desc="bench env", file=sys.stderr, unit="round")
    for _ in progress:
        for name, side in (("env", env), ("raw", raw)):
            for i, value in enumerate(timed(side.step, per_side)):
                totals[name][i] += value
        rates = {k: args.num_envs * c / max(t, 1e-9) for k, (c, t, *_) in totals.items()}
        progress.set_postfix(env=f"{rates['env']:.0f}/s", raw=f"{rates['raw']:.0f}/s")
    env_rate = args.num_envs * totals["env"][0] / totals["env"][1]
    raw_rate = args.num_envs * totals["raw"][0] / totals["raw"][1]
    result = {
        "env_steps_per_s": round(env_rate, 1),
        "raw_steps_per_s": round(raw_rate, 1),
        "ratio": round(env_rate / raw_rate, 4),
        "num_envs": args.num_envs,
        "threads": args.threads,
        "obs_dim": env.obs_dim,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "resets_per_s": round(env.resets / totals["env"][1], 1),
        **cpu_figures(totals, args.threads, usable_cpus()),
        # the env's own work per policy step: main-thread CPU outside BatchedPhysics.step
        "env_main_thread_ms_outside_physics": round(1e3 * (totals["env"][3] - clock.seconds) / totals["env"][0], 3),
        # the same outside MuJoCo's C call: BatchedPhysics.step's own Python (controls, divergence flags) counted
        "env_main_thread_ms_outside_mujoco": round(1e3 * (totals["env"][3] - c_clock.seconds) / totals["env"][0], 3),
        "substeps": env.physics.substeps,
        "subject": args.subject,
        "torch_threads": args.torch_threads,
        **host.figures(),
    }
    env.close()
    raw.close()
    return result


def main(argv: list[str] | None = None) -> None:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    print(json.dumps(run(args)), flush=True)


if __name__ == "__main__":
    main()
