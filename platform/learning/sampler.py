"""Which clips the trainer imitates and how often: per-skill weights over the motion library.

The paper trains on fixed clips (reference state initialization on a random clip and frame), not
on the state machine. ``trainer.skill_weights`` maps a skill ("locomotion", "kick", "jump") to
its share of episodes; a skill's share is split equally among its clips (a locomotion state and
each transition count as one clip each). Skills with weight 0 are left out of the env.
``trainer.failure_sampling`` > 0 then moves weight, during training, towards the clips whose episodes
end in falls (:class:`FailureWeights`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, open_dict

from envs.demo_clips import demo_clips
from platform.motion import library
from platform.motion.state_machine import lead_in_clip
from platform.learning.config import ConfigError
from platform.motion.clip import Clip

log = logging.getLogger(__name__)



def skill_weighted_clips(clips: Sequence[Clip], skill_weights: Mapping[str, float]) -> tuple[list[Clip], list[float]]:
    """The clips with weight > 0 and their sampling weights (summing to 1).

    skill_weights empty: every skill present gets the same share. Otherwise a skill absent from
    the mapping gets weight 0; a name that is no skill of the clips is an error naming it.
    """
    skills = sorted({c.skill for c in clips})
    unknown = sorted(set(skill_weights) - set(skills))
    if unknown:
        raise ConfigError(f"trainer.skill_weights has unknown skill(s) {unknown}; the clips have skills {skills}")
    weights = {s: float(skill_weights.get(s, 0.0)) if skill_weights else 1.0 for s in skills}
    if any(w < 0 for w in weights.values()) or sum(weights.values()) <= 0:
        raise ConfigError(f"trainer.skill_weights={dict(skill_weights)} must be >= 0 with a positive sum")
    per_skill = {s: sum(c.skill == s for c in clips) for s in skills}
    chosen = [c for c in clips if weights[c.skill] > 0]
    raw = [weights[c.skill] / per_skill[c.skill] for c in chosen]
    total = sum(raw)
    return chosen, [w / total for w in raw]


def load_training_clips(cfg: DictConfig) -> list[Clip]:
    """The motion library's clips (built into its cache on first use), or the env's demo clips.

    cfg.motion.library: a library folder to read as is; else ``motion.built_library`` (the library a
    resumed run started on) or the default library, built once into cfg.motion.cache_dir
    (platform.motion.library.run_library); its path is then pinned as cfg.motion.built_library. cfg.motion.demo
    = true (or no library module in this checkout) falls back to envs.demo_clips, said loudly.
    """
    motion = cfg.get("motion") or {}
    if not motion.get("demo", False):
        path = library.run_library(motion)
        if not motion.get("library", None):
            with open_dict(cfg):  # pinned: config.yaml names the clips this run trains on (resume, evaluation)
                cfg.motion.built_library = str(path.resolve())
        lib = library.load_library(Path(path))
        if not lib.clips:
            raise ConfigError(f"motion library {path} holds no clips")
        return with_lead_in(lib, float((cfg.get("trainer") or {}).get("skill_lead_in_s", 0.0)))
    return list(demo_clips())


def with_lead_in(lib, lead_in_s: float) -> list[Clip]:  # noqa: ANN001 (platform.motion.library.MotionLibrary)
    """The library's clips, each skill clip (kick, jump) replaced by its lead-in clip when ``lead_in_s`` > 0
    (``trainer.skill_lead_in_s``; :func:`platform.motion.state_machine.lead_in_clip`): the skill as the
    state machine plays it after 0 .. ``lead_in_s`` seconds of stand, the way it is evaluated, rather than
    only from its own frames. Names, skills and order are kept."""
    if lead_in_s <= 0.0:
        return list(lib.clips.values())
    lead = {name: lead_in_clip(lib, skill, lead_in_s) for skill, name in lib.skills.items()}
    return [lead.get(name, clip) for name, clip in lib.clips.items()]


class FailureWeights:
    """Clip sampling weights that lean towards the clips the policy currently fails (``trainer.failure_sampling``).

    Each clip's early-termination rate (falls and drift among its episodes that ended) is tracked as an
    exponential moving average over the iterations in which some of its episodes ended; its weight is then
    ``base x (1 + strength x rate)``, normalized. So a skill that is being forgotten (its falls rising) gets
    more of the episodes until it holds again, and a clip that never fails keeps its configured share
    relative to the others. Failure-prioritized clip sampling of this kind is common in motion imitation
    (e.g. PHC's hard-negative mining); the paper samples its fixed clips uniformly.

    Args:
        base: (C,) the configured per-clip weights (:func:`skill_weighted_clips`).
        strength: >= 0; 0 gives the base weights.
        decay: in [0, 1): the average's weight on the past per update.
    """

    def __init__(self, base: Sequence[float], strength: float, decay: float) -> None:
        self.base = np.asarray(base, dtype=np.float64)
        self.strength, self.decay = float(strength), float(decay)
        self.rate = np.zeros_like(self.base)
        self.seen = np.zeros(self.base.shape, dtype=bool)

    def observe(self, ended: np.ndarray, failed: np.ndarray) -> None:
        """One iteration's counts per clip (C,): episodes that ended, and of them those terminated early."""
        has = ended > 0
        rate = np.divide(failed, ended, out=np.zeros_like(self.rate), where=has)
        old = has & self.seen
        self.rate[old] = self.decay * self.rate[old] + (1.0 - self.decay) * rate[old]
        new = has & ~self.seen
        self.rate[new] = rate[new]  # the first figure of a clip starts its average
        self.seen |= has

    def weights(self) -> np.ndarray:
        """(C,) the sampling weights now, summing to 1."""
        w = self.base * (1.0 + self.strength * self.rate)
        return w / w.sum()

    def state_dict(self) -> dict[str, list]:
        return {"rate": self.rate.tolist(), "seen": self.seen.tolist()}

    def load_state_dict(self, state: Mapping[str, list]) -> None:
        rate, seen = np.asarray(state["rate"], dtype=np.float64), np.asarray(state["seen"], dtype=bool)
        if rate.shape != self.base.shape or seen.shape != self.base.shape:
            raise ValueError(f"failure_sampling state holds {rate.shape[0]} clips, this run trains on {self.base.shape[0]}")
        self.rate, self.seen = rate, seen
