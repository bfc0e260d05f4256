"""Per-skill clip weights: a skill's share split among its clips, zero-weight skills left out; the
library a run is pinned to."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from omegaconf import DictConfig, OmegaConf

from envs.demo_clips import demo_clips
from platform.learning.config import ConfigError
from platform.learning.sampler import load_training_clips, skill_weighted_clips
from platform.motion import library
from platform.motion.library import DEFAULT_CONFIG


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


def _lib_cfg(**motion) -> DictConfig:
    cfg = OmegaConf.create({"motion": OmegaConf.to_container(OmegaConf.load(DEFAULT_CONFIG))})
    cfg.motion.update(motion)
    return cfg


def test_a_run_is_pinned_to_the_library_it_started_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The trainer writes the cached library's path into the run's config (motion.built_library),
    so a resume or an evaluation reads the clips the run trained on even after the generator's
    code or the config changed the cache key; a library given as motion.library wins."""
    built = tmp_path / "library-built"
    library.build_library(built, None, progress=False)
    calls = []
    monkeypatch.setattr(library, "ensure_default_library", lambda cache, cfg, progress=True: calls.append(cache) or built)
    cfg = _lib_cfg(cache_dir=str(tmp_path / "cache"))
    clips = load_training_clips(cfg)
    assert calls and cfg.motion.built_library == str(built.resolve()) and {c.skill for c in clips} == {"locomotion", "kick", "jump"}
    # the resumed run (its saved config) changed its gait config: the pinned library is read, nothing is built
    calls.clear()
    cfg.motion.gaits.speeds.slow.forward_mps = 0.3
    assert library.run_library(cfg) == built and not calls
    # an explicit library wins and is not pinned over
    other = tmp_path / "mine"
    shutil.copytree(built, other)
    cfg2 = _lib_cfg(library=str(other))
    load_training_clips(cfg2)
    assert library.run_library(cfg2) == other and cfg2.motion.get("built_library") is None
    # a pinned library deleted since: rebuilt from the config, said in the log
    cfg3 = _lib_cfg(built_library=str(tmp_path / "gone"), cache_dir=str(tmp_path / "cache"))
    assert library.run_library(cfg3) == built and calls


def test_failure_weights_lean_towards_the_clips_that_fail() -> None:
    from platform.learning.sampler import FailureWeights

    fw = FailureWeights([0.5, 0.25, 0.25], strength=2.0, decay=0.5)
    assert fw.weights() == pytest.approx([0.5, 0.25, 0.25])  # nothing seen yet: the configured weights
    fw.observe(np.array([4, 2, 0]), np.array([0, 1, 0]))  # clip 1 fails half its episodes; clip 2 ended none
    assert fw.rate == pytest.approx([0.0, 0.5, 0.0])  # a clip's first figure starts its average
    assert fw.weights() == pytest.approx(np.array([0.5, 0.25 * 2, 0.25]) / 1.25)
    fw.observe(np.array([0, 2, 1]), np.array([0, 0, 1]))
    assert fw.rate == pytest.approx([0.0, 0.5 * 0.5 + 0.5 * 0.0, 1.0])  # clip 0 ended none: kept
    assert fw.weights() == pytest.approx(np.array([0.5, 0.25 * 1.5, 0.25 * 3.0]) / 1.625)
    again = FailureWeights([0.5, 0.25, 0.25], strength=2.0, decay=0.5)
    again.load_state_dict(fw.state_dict())
    assert again.weights() == pytest.approx(fw.weights())
    with pytest.raises(ValueError, match="2 clips, this run trains on 3"):
        again.load_state_dict({"rate": [0.0, 0.0], "seen": [False, False]})
    off = FailureWeights([2.0, 1.0, 1.0], strength=0.0, decay=0.5)
    off.observe(np.array([1, 1, 1]), np.array([1, 0, 1]))
    assert off.weights() == pytest.approx([0.5, 0.25, 0.25])


def test_a_skill_lead_in_stands_first_then_plays_the_skill_clip() -> None:
    """trainer.skill_lead_in_s: the kick and the jump as the state machine plays them after a stand, the way
    bench skills evaluates them (stand, skill, stand), with reference state initialization over the stand and
    the skill's own frames; locomotion clips, names, skills and order unchanged."""
    from platform.learning.sampler import with_lead_in
    from platform.motion.state_machine import lead_in_clip

    lib = library.load_library(library.ensure_default_library(library.REPO_ROOT / ".cache/motion", None, progress=False))
    plain = with_lead_in(lib, 0.0)
    assert plain == list(lib.clips.values())
    led = with_lead_in(lib, 1.5)
    assert [(c.name, c.skill) for c in led] == [(c.name, c.skill) for c in plain]
    for skill, name in lib.skills.items():
        own, clip = lib.clips[name], next(c for c in led if c.name == name)
        assert clip is not own and not clip.loop and clip.skill == skill
        first = clip.start_span - own.start_span  # the skill's first frame: after the lead-in
        assert 150 <= first <= 150 + 20  # 1.5 s of stand at 100 fps (the stand loop's exit point within 0.2 s)
        stand = lib.clips[lib.states["stand"]].joint_pos
        assert np.abs(clip.joint_pos[:first] - stand[0]).max() < 0.02  # standing still before the skill
        # then the skill clip itself (joints are the clip's own; the machine only places it in the plane)
        np.testing.assert_allclose(clip.joint_pos[first : first + own.num_frames], own.joint_pos, atol=1e-9)
        np.testing.assert_allclose(clip.base_pos[first : first + own.num_frames, 2], own.base_pos[:, 2], atol=1e-9)
        assert clip.num_frames >= first + own.num_frames + 100  # and a second of stand after it
    with pytest.raises(ValueError, match="'backflip' is no skill"):
        lead_in_clip(lib, "backflip", 1.0)
