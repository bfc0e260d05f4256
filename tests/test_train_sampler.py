"""Per-skill clip weights: a skill's share split among its clips, zero-weight skills left out."""

from __future__ import annotations

import dataclasses

import pytest

from envs.demo_clips import demo_clips
from platform.learning.config import ConfigError
from platform.learning.sampler import skill_weighted_clips


def _library():
    base = demo_clips()[0]
    skills = ["locomotion"] * 3 + ["kick"] + ["jump"] * 2
    return [dataclasses.replace(base, name=f"c{i}", skill=s) for i, s in enumerate(skills)]


def test_a_skill_share_is_split_among_its_clips() -> None:
    clips, weights = skill_weighted_clips(_library(), {"locomotion": 0.6, "kick": 0.2, "jump": 0.2})
    # locomotion 0.6 / 3 = 0.2 each, kick 0.2, jump 0.2 / 2 = 0.1 each
    assert [c.name for c in clips] == ["c0", "c1", "c2", "c3", "c4", "c5"]
    assert weights == pytest.approx([0.2, 0.2, 0.2, 0.2, 0.1, 0.1])


def test_empty_weights_give_every_skill_the_same_share() -> None:
    _, weights = skill_weighted_clips(_library(), {})
    assert weights == pytest.approx([1 / 9] * 3 + [1 / 3] + [1 / 6] * 2)


def test_skills_left_out_or_zero_are_not_in_the_env() -> None:
    clips, weights = skill_weighted_clips(_library(), {"locomotion": 1.0, "jump": 0.0})
    assert {c.skill for c in clips} == {"locomotion"} and weights == pytest.approx([1 / 3] * 3)


def test_an_unknown_skill_is_named() -> None:
    with pytest.raises(ConfigError, match=r"trainer.skill_weights.*'backflip'"):
        skill_weighted_clips(_library(), {"backflip": 1.0})
    with pytest.raises(ConfigError, match="positive sum"):
        skill_weighted_clips(_library(), {"kick": 0.0})
