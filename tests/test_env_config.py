"""Config errors of the environment name the key (or file and field) and what is allowed."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from omegaconf import OmegaConf

from envs import demo_clips
from envs.config import ConfigError, TaskConfig, compose_config, parse, parse_env_settings
from envs.factory import make_env
from platform.motion.clip import ClipError, load, save


def _make(overrides: list[str], clips=None):  # noqa: ANN001, ANN202
    return make_env(compose_config(overrides), clips if clips is not None else demo_clips.demo_clips(), num_envs=2)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["task.name=backflip"], "task.name: unknown task 'backflip'; registered tasks: imitation"),
        (["reference.horizon=0"], "reference.horizon must be in [1, reference.pad_to=32], got 0"),
        (["reference.horizon=33"], "reference.horizon must be in [1, reference.pad_to=32], got 33"),
        (["randomization.friction=[1.2,0.4]"], "randomization.friction: low 1.2 > high 0.4"),
        (["env.num_envs=0"], "env.num_envs must be >= 1, got 0"),
        (["+task.rewards=1"], "task.rewards: unknown key; allowed keys: name, init, init_start_prob, action_mode"),
        (["+task.reward.r_x.weight=1"], "task.reward.r_x: unknown reward term; terms: r_v, r_h, r_b, r_tau, r_j"),
        (["+task.reward.r_v.gain=1"], "task.reward.r_v.gain: unknown key; allowed keys: weight, scale"),
        (["task.action_mode=delta"], "task.action_mode is 'delta'; allowed: absolute, residual"),
        (["task.init=middle"], "task.init is 'middle'; allowed: random, start"),
        (["reference.horizon=abc"], "reference.horizon: Value 'abc' of type 'str' could not be converted to Integer"),
    ],
)
def test_a_bad_value_is_an_error_naming_the_key(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_env_settings(compose_config(overrides))
        _make(overrides)  # task names are checked when the task is built
    assert message in str(err.value)


def test_unknown_task_is_caught_by_make_env() -> None:
    with pytest.raises(ConfigError, match="registered tasks: imitation"):
        _make(["task.name=backflip"])


def test_a_clip_with_wrong_shapes_names_the_clip_and_the_field() -> None:
    good = demo_clips.stand(seconds=0.3)
    bad = dataclasses.replace(good, joint_pos=good.joint_pos[:, :11])
    with pytest.raises(ClipError, match=r"clip 'stand' \(clip 1\): field 'joint_pos' must have shape \(T, 12\)"):
        _make([], clips=[good, bad])


def test_a_malformed_clip_file_names_the_file_and_the_field(tmp_path) -> None:  # noqa: ANN001
    path = save(demo_clips.stand(seconds=0.3), tmp_path / "stand.npz")
    data = dict(np.load(path))
    data["base_quat"] = data["base_quat"][:, :3]
    np.savez(path, **data)
    with pytest.raises(ClipError, match=r"stand\.npz: field 'base_quat' must have shape \(T, 4\)"):
        load(path)


def test_no_clips_and_bad_weights_are_clear_errors() -> None:
    with pytest.raises(ClipError, match="no clips given"):
        _make([], clips=[])
    with pytest.raises(ValueError, match=r"clip_weights: need one weight per clip \(3\)"):
        make_env(compose_config([]), demo_clips.demo_clips(), [1.0, 2.0], num_envs=2)


def test_the_defaults_parse_to_the_paper_constants() -> None:
    settings = parse_env_settings(compose_config([]))
    r = settings.task.reward
    assert [r[name]["weight"] for name in ("r_v", "r_h", "r_b", "r_tau", "r_j")] == [0.2, 0.1, 0.1, 0.2, 0.4]
    assert (r["r_v"]["scale"], r["r_h"]["scale"], r["r_b"]["scale"]) == (8.0, 80.0, 80.0)
    assert settings.randomization.friction == (0.4, 1.2) and settings.randomization.mass_std == 0.05
    assert (settings.reference.horizon, settings.reference.pad_to) == (32, 32)


@pytest.mark.parametrize("group, key", [("task", "reward.r_h.scale"), ("task", "termination.max_tilt"),
                                        ("randomization", "push.interval"), ("reference", "pad_to")])
def test_the_defaults_are_the_yaml_s_alone_a_key_it_leaves_out_is_named(group: str, key: str) -> None:
    cfg = compose_config([])
    node = OmegaConf.to_container(cfg[group])
    *path, last = key.split(".")
    parent = node
    for part in path:
        parent = parent[part]
    del parent[last]  # the schemas hold no value of their own to fall back on
    with pytest.raises(ConfigError, match=rf"^{group}\.{re.escape(key)} has no value"):
        parse_env_settings(OmegaConf.merge(cfg, {group: None}, {group: node}))
    with pytest.raises(ConfigError, match=rf"^{group}: the config holds no {group} group"):
        parse_env_settings(OmegaConf.masked_copy(cfg, [g for g in ("env", "task", "reference", "randomization") if g != group]))


@pytest.mark.parametrize("override, key", [("task.reward.r_v=5", "task.reward.r_v"), ("task.termination=3", "task.termination")])
def test_a_value_where_a_group_of_keys_belongs_is_named_by_its_key(override: str, key: str) -> None:
    cfg = compose_config([override])
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)}: "):
        parse(cfg.task, TaskConfig, "task")
