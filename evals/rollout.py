"""Closed-loop tracking rollouts: a policy in a batched env, every step recorded as numpy arrays.

Each of the B environments contributes exactly ONE episode: the one that starts at the reset
before the first step. When an environment's episode ends (``done``) the env resets it (TorchRL's
``step_and_maybe_reset``), but everything recorded after that end is masked out (``alive`` is
False), never mixed into the metrics. The step on which an episode ends is still counted (its
values are what the robot did on that step, e.g. the fall itself).

Time alignment: entry ``t`` holds the ``("next", ...)`` values of step ``t``: the robot state after
the action of step ``t`` and the reference frame x_ref that this step's reward compared it against
(``keys.REFERENCE``), so ``velocity[:, t]`` and ``velocity_ref[:, t]`` belong together.

Body pose: where the env exposes its physics (``env.base_env.physics``, envs.physics.BatchedPhysics),
every step also records the trunk's world position and quaternion and the four feet's heights, read
from the physics state after the step and BEFORE the auto-reset overwrites a done row (step, read,
then maybe_reset), so the last step of an episode (a fall, the landing) is the robot's own. Foot
height = the foot sphere's lowest point above the ground, z = 0 (centre from the leg kinematics of
the simulated joint angles, minus the env's own, possibly randomized, sphere radius), as
``python -m platform.motion stats`` reports a clip's ``max_foot_height_m``. Envs without physics
leave these arrays NaN.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.envs.utils import step_mdp
from tqdm import trange

from platform import keys
from platform.motion.kinematics import feet_in_world
from evals.tracking import TrackingLog, concat_logs, pitch_up_rad  # noqa: F401 (re-exported: the rollout's log)

Actor = Callable[[TensorDictBase], TensorDictBase]


_RECORDED = {  # TrackingLog field -> (key in the step's "next" tensordict, trailing shape, dtype)
    "velocity": (keys.BASE_VELOCITY, (3,), torch.float32),
    "reference": (keys.REFERENCE, (19,), torch.float32),
    "robot_state": (keys.ROBOT_STATE, (30,), torch.float32),
    "foot_contact": (keys.FOOT_CONTACT, (4,), torch.bool),
    "reward": (keys.REWARD, (), torch.float32),
    "terminated": (keys.TERMINATED, (), torch.bool),
    "truncated": (keys.TRUNCATED, (), torch.bool),
    "clip_index": (keys.CLIP_INDEX, (), torch.int64),
    "clip_time": (keys.CLIP_TIME, (), torch.int64),
}
_OPTIONAL = ("clip_index", "clip_time")


_BODY = {"trunk_pos": (3,), "trunk_quat": (4,), "foot_height": (4,)}  # TrackingLog field -> trailing shape


class BodyReader:
    """Reads the trunk pose and foot heights of all B envs from envs.physics.BatchedPhysics.

    Call it right after a step, before any reset: the physics' live qpos then holds the state
    after the step. Feet: leg kinematics (platform.motion.kinematics, the MJCF's geometry) of the
    simulated joint angles; the sphere radius is each env's own (randomization scales sizes).
    """

    def __init__(self, physics: Any) -> None:
        index = physics.index
        self.physics = physics
        self.root_pos, self.root_quat = index.root_qpos[:3], index.root_qpos[3:7]
        self.joint_qpos = index.joint_qpos
        self.foot_geoms = index.foot_geoms

    def __call__(self) -> dict[str, np.ndarray]:
        """{"trunk_pos": (B, 3) m, "trunk_quat": (B, 4) w x y z, "foot_height": (B, 4) m}."""
        qpos = self.physics.qpos
        pos, quat = qpos[:, self.root_pos], qpos[:, self.root_quat]
        feet = feet_in_world(pos, quat, qpos[:, self.joint_qpos])  # (B, 4, 3) sphere centres
        radius = self.physics.geom_size[:, self.foot_geoms, 0]  # (B, 4)
        return {"trunk_pos": pos, "trunk_quat": quat, "foot_height": feet[..., 2] - radius}


def body_reader(env: EnvBase) -> BodyReader | None:
    """A BodyReader over ``env``'s physics (``env.base_env.physics`` or ``env.physics``), or None."""
    physics = getattr(getattr(env, "base_env", env), "physics", None)
    needed = ("qpos", "geom_size", "index")
    return BodyReader(physics) if physics is not None and all(hasattr(physics, n) for n in needed) else None


def _buffers(num_steps: int, batch: int) -> dict[str, torch.Tensor]:
    """Preallocated (T, B, ...) buffers, filled with ``copy_`` during the rollout."""
    out = {
        name: torch.zeros((num_steps, batch, *shape), dtype=dtype) for name, (_, shape, dtype) in _RECORDED.items()
    }
    for name in _OPTIONAL:
        out[name].fill_(-1)
    for name, shape in _BODY.items():
        out[name] = torch.full((num_steps, batch, *shape), float("nan"), dtype=torch.float64)
    out["action"] = torch.zeros((num_steps, batch, 12))
    out["alive"] = torch.zeros((num_steps, batch), dtype=torch.bool)
    return out


def _record(buf: dict[str, torch.Tensor], t: int, step: TensorDictBase, present: dict[str, bool]) -> None:
    """Copy step t's values into the buffers (``step`` is the tensordict env.step returned)."""
    nxt = step.get(keys.NEXT)
    for name, (key, shape, _) in _RECORDED.items():
        if present[name]:
            buf[name][t].copy_(nxt.get(key).reshape(buf[name][t].shape))
    buf["action"][t].copy_(step.get(keys.ACTION).reshape(buf["action"][t].shape))


def _check_keys(step: TensorDictBase) -> dict[str, bool]:
    """Which recorded keys the env provides; a missing required key is a clear error."""
    nxt = step.get(keys.NEXT)
    have = {name: key in nxt.keys(include_nested=True) for name, (key, _, _) in _RECORDED.items()}
    missing = [_RECORDED[n][0] for n, ok in have.items() if not ok and n not in _OPTIONAL]
    if missing:
        raise KeyError(
            f"run_tracking: the env's step output lacks {missing}; it needs {[v[0] for v in _RECORDED.values()]} "
            "(platform/keys.py), e.g. the env of envs.factory.make_env"
        )
    return have


def run_tracking(
    env: EnvBase,
    actor: Actor,
    num_steps: int,
    *,
    progress: bool = True,
    dt: float = 0.01,
    stop_when_all_done: bool = True,
    torch_threads: int | None = 1,
) -> TrackingLog:
    """Run ``actor`` deterministically in ``env`` for ``num_steps`` policy steps, one episode per env.

    Args:
        env: a batched TorchRL env (batch_size [B]) writing the keys of platform/keys.py.
        actor: a TensorDictModule (or any callable td -> td) writing ``keys.ACTION``; run under
            ``torch.inference_mode`` and deterministic exploration (the Gaussian's mean).
        num_steps: T, policy steps to record (at 100 Hz, 100 steps = 1 s).
        progress: show a tqdm bar.
        dt: seconds per policy step (the env's 0.01 s).
        stop_when_all_done: stop stepping once every env's first episode has ended (the rest of
            the arrays is masked out anyway).
        torch_threads: torch threads during the rollout (restored after); None leaves them. One
            thread is 7-10x faster here for the small LSTM policy (B = 16, measured in one run on
            the shared 2-core machine: 37-46 ms per step with 2 threads, 4.5-6.4 ms with 1);
            MuJoCo keeps its own stepping threads.
    Returns:
        A TrackingLog with (B, T, ...) arrays.
    """
    if num_steps < 1:
        raise ValueError(f"run_tracking: num_steps must be >= 1, got {num_steps}")
    previous = torch.get_num_threads()
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    try:
        return _run(env, actor, num_steps, progress, dt, stop_when_all_done)
    finally:
        torch.set_num_threads(previous)


def _step_read_reset(env: EnvBase, td: TensorDictBase, read: BodyReader | None) -> tuple[TensorDictBase, TensorDictBase, dict[str, np.ndarray] | None]:
    """TorchRL's step_and_maybe_reset (step, step_mdp, maybe_reset) with the body read in between."""
    step = env.step(td)
    body = None if read is None else read()  # the post-step state, before a done row is reset
    nxt = step_mdp(step, keep_other=True, exclude_reward=True, exclude_done=False, exclude_action=False,
                   reward_keys=env.reward_keys, done_keys=env.done_keys, action_keys=env.action_keys)
    return step, env.maybe_reset(nxt), body


def _run(env: EnvBase, actor: Actor, num_steps: int, progress: bool, dt: float, stop_when_all_done: bool) -> TrackingLog:
    batch = int(env.batch_size[0]) if len(env.batch_size) else 1
    buf = _buffers(num_steps, batch)
    alive = torch.ones(batch, dtype=torch.bool)
    present: dict[str, bool] | None = None
    read = body_reader(env)
    with torch.inference_mode(), set_interaction_type(InteractionType.DETERMINISTIC, thread_local=True):
        td = env.reset()
        for t in trange(num_steps, desc="tracking", disable=not progress, leave=False):
            td = actor(td)
            step, td, body = _step_read_reset(env, td, read)
            present = present or _check_keys(step)
            _record(buf, t, step, present)
            for name, value in (body or {}).items():
                buf[name][t].copy_(torch.from_numpy(value))
            buf["alive"][t].copy_(alive)
            alive &= ~step.get((keys.NEXT, keys.DONE)).reshape(batch)
            if stop_when_all_done and not bool(alive.any()):
                break
    return _to_log(buf, dt)


def _to_log(buf: dict[str, torch.Tensor], dt: float) -> TrackingLog:
    """(T, B, ...) torch buffers -> (B, T, ...) numpy arrays."""
    arrays = {name: np.ascontiguousarray(value.transpose(0, 1).numpy()) for name, value in buf.items()}
    return TrackingLog(dt=dt, **arrays)
