"""The trainer's collection loop records exactly what a plain loop of cloned steps records.

Rollout._collect keeps each step's tensors in per-key lists and stacks them once; the reference below
selects, clones and stacks whole TensorDicts step by step, as the loop did before (and as TorchRL's
collectors do). Same seed, same env, same policy: every key of every batch must be equal, over collections
with partial resets, terminations and time-limit truncations (short episodes, random skills)."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from tensordict.nn import InteractionType, set_interaction_type

from platform import keys
from platform.learning.rollout import _NEXT_KEYS, _ROOT_KEYS, Rollout, _skill_of
from platform.learning.trainer import Trainer

REPO = Path(__file__).resolve().parents[1]


def _trainer(tmp: Path) -> Trainer:
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=[
            "+exp=multi_skill", "env.num_envs=6", "env.threads=1", "trainer.rollout_steps=16", "logger=none",
            "trainer.progress_bar=false", "task.episode_seconds=0.1", "task.termination.max_joint_error=0.05"])
    trainer = Trainer(cfg, tmp)
    trainer._restart_env()
    return trainer


@torch.no_grad()
def _reference_collect(ro: Rollout):
    """One collection as a loop of select + clone per step, then TensorDict stacking (values as Rollout's)."""
    td, frames, finals, inputs = ro.td, [], [], []
    with set_interaction_type(InteractionType.RANDOM, thread_local=True):
        for _ in range(ro.steps):
            ro.ac.rollout_step(td)
            step, td = ro.env.step_and_maybe_reset(td)
            nxt = step.get(keys.NEXT)
            truncated = nxt.get(keys.TRUNCATED).reshape(-1) & ~nxt.get(keys.TERMINATED).reshape(-1)
            rows = truncated.nonzero().flatten() if bool(truncated.any()) else None
            if rows is not None:
                inputs.append(Rollout._critic_inputs(step, rows))
            finals.append(rows)
            ro.stats.add_step(nxt.get(keys.REWARD).reshape(-1), nxt.get(keys.DONE).reshape(-1), _skill_of(step))
            root = step.select(*_ROOT_KEYS, strict=False)
            root.set(keys.NEXT, nxt.select(*_NEXT_KEYS, strict=False))
            frames.append(root.clone())
        inputs.append(Rollout._critic_inputs(step))
        values = ro.ac.critic_values(torch.cat(inputs, 0))
        last = values[values.shape[0] - td.shape[0]:]
        cuts = iter(torch.split(values[: values.shape[0] - td.shape[0]], [r.numel() for r in finals if r is not None]))
        for t, frame in enumerate(frames):
            value = frames[t + 1].get(keys.STATE_VALUE) if t + 1 < len(frames) else last
            done = frame.get((keys.NEXT, keys.DONE)).reshape(-1, 1)
            value = torch.where(done, torch.zeros_like(value), value)
            if finals[t] is not None:
                value = value.clone()
                value[finals[t]] = next(cuts)
            frame.set((keys.NEXT, keys.STATE_VALUE), value)
    ro.td = td
    return torch.stack(frames, dim=1), finals


def test_the_collection_records_what_a_loop_of_cloned_steps_records(tmp_path: Path) -> None:
    lean, reference = _trainer(tmp_path / "lean"), _trainer(tmp_path / "reference")
    truncations = terminations = resets = 0
    for k in range(3):
        torch.manual_seed(k)
        got = lean.rollout.collect()
        torch.manual_seed(k)
        want, finals = _reference_collect(reference.rollout)
        assert got.batch_size == want.batch_size == torch.Size([6, 16])
        got_keys = set(got.keys(include_nested=True, leaves_only=True))
        assert got_keys == set(want.keys(include_nested=True, leaves_only=True))
        for key in got_keys:
            assert got.get(key).dtype == want.get(key).dtype, key
            assert torch.equal(got.get(key), want.get(key)), key
        truncations += sum(r.numel() for r in finals if r is not None)
        terminations += int(want.get((keys.NEXT, keys.TERMINATED)).sum())
        resets += int(want.get(keys.IS_INIT)[:, 1:].sum())
        for a, b in zip(lean.stats.ret_sum, reference.stats.ret_sum):
            assert torch.equal(a, b)
    # the cases the value bootstrapping distinguishes all occurred
    assert truncations > 0 and terminations > 0 and resets > 0
    assert torch.equal(lean.rollout.td.get(keys.OBSERVATION), reference.rollout.td.get(keys.OBSERVATION))
