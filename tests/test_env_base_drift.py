"""task.termination.max_base_drift: a trunk left behind by (or running ahead of) its reference ends the episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from envs import demo_clips
from envs.config import ConfigError, compose_config
from envs.factory import make_env
from platform import keys
from platform.learning.checkpoint import _with_overrides
from tests.oracle.imitation import oracle_env
from tests.test_env_kernels import _assert_close_runs, _run

LIMIT = 0.1


def _clips() -> list:
    """The demo clips and the trot played once as a "jump" (non-looping; its trunk moves forward)."""
    clips = demo_clips.demo_clips()
    trot = next(c for c in clips if c.name == "trot")
    return [*clips, dataclasses.replace(trot, name="trot_once", loop=False, skill="jump")]


def _standing_run(overrides: list[str], steps: int, kernels: bool = True) -> tuple[list[bool], list[np.ndarray]]:
    """One env on trot_once from frame 0, the robot holding the nominal pose: (terminated, trunk x, y) per step."""
    cfg = compose_config(["env.threads=1", "randomization=none", "task.init=start", *overrides])
    env = (make_env if kernels else oracle_env)(cfg, _clips(), clip_weights=[0, 0, 0, 1], num_envs=1, seed=0)
    td = env.reset()
    done, xy = [], []
    for _ in range(steps):
        td.set(keys.ACTION, torch.zeros(1, 12))  # absolute mode: q_des = the nominal pose
        step, td = env.step_and_maybe_reset(td)
        xy.append(env.base_env.physics.qpos[0, :2].copy())  # the post-step trunk (before a reset: done rows reset on td only)
        done.append(bool(step["next", keys.TERMINATED]))
        if done[-1]:
            break
    return done, xy


@pytest.mark.parametrize("kernels", [True, False])
def test_a_trunk_left_behind_by_its_reference_ends_the_episode_at_the_limit(kernels: bool) -> None:
    clip = _clips()[-1]
    reference = clip.base_pos[:, :2] - clip.base_pos[0, :2]  # where the reference trunk is, from frame 0
    done, xy = _standing_run([f"task.termination.max_base_drift={{jump:{LIMIT}}}"], 100, kernels)
    # the step after t reads reference frame t + 1 (the task's timing convention)
    distance = [float(np.linalg.norm(p - reference[t + 1])) for t, p in enumerate(xy)]
    first_beyond = next(t for t, d in enumerate(distance) if d > LIMIT)
    assert 5 < first_beyond < 90, distance  # the robot stands while its reference trots away
    assert done == [False] * first_beyond + [True]  # ends exactly on the first step beyond the limit
    free, _ = _standing_run([], first_beyond + 10, kernels)
    assert not any(free)  # without the limit the same standing robot is not terminated


def test_compiled_and_numpy_tasks_agree_with_the_drift_limit() -> None:
    b, steps = 16, 80
    actions = 0.3 * torch.randn(steps, b, 12, generator=torch.Generator().manual_seed(1))
    overrides = ["randomization=paper", f"task.termination.max_base_drift={{jump:{LIMIT}}}"]
    fast, reference = (_run(k, overrides, actions, b, _clips(), [1, 1, 1, 6]) for k in (True, False))
    ends_on_jump = sum(int((s["next", keys.TERMINATED].view(-1) & (s[keys.CLIP_INDEX].view(-1) == 3)).sum()) for s in reference[1::2])
    assert ends_on_jump >= 5, ends_on_jump  # the limit ended episodes on the limited clip, in both tasks alike
    _assert_close_runs(fast, reference)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("{locomotion:0.1}", "skill 'locomotion' has looping clips"),
        ("{jmup:0.1}", "max_base_drift.jmup: unknown skill; skills: locomotion, kick, jump"),
        ("{jump:-0.1}", "max_base_drift.jump must be > 0"),
    ],
)
def test_bad_drift_limits_name_the_key(value: str, message: str) -> None:
    cfg = compose_config(["env.threads=1", f"task.termination.max_base_drift={value}"])
    with pytest.raises(ConfigError, match=message):
        make_env(cfg, _clips(), num_envs=1, seed=0)


def test_evaluation_envs_measure_the_landing_instead_of_ending_it() -> None:
    cfg = compose_config([f"task.termination.max_base_drift={{jump:{LIMIT}}}"])
    assert dict(_with_overrides(cfg, "start", None).task.termination.max_base_drift) == {}
    assert dict(cfg.task.termination.max_base_drift) == {"jump": LIMIT}  # the run's own config is untouched
