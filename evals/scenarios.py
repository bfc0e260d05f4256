"""Evaluation scenarios: command scripts for the animation state machine (conf/scenario/*.yaml).

A scenario names a command script (``stand:5,fast:5,slow:5``: state:seconds, a skill runs once)
that the state machine turns into a reference. The machine is deterministic for a script and
a seed, and a scripted command arrives at a known time, so running it ahead of the rollout gives
exactly the frames (and the window t+1 .. t+N at every step) that it would feed online; the
rollout tracks that reference as one non-looping clip from its frame 0.

A scenario may instead name a ready reference file (``clip: PATH.npz``, e.g. one written by
``python -m platform.motion synth``, or any clip), used as is (as non-looping).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from omegaconf import OmegaConf

from platform.motion.state_machine import synthesize
from platform.motion.clip import Clip, load
from platform.paths import CONFIG_DIR, REPO

if TYPE_CHECKING:
    from evals.skills import SkillCriteria

SCENARIO_DIR = CONFIG_DIR / "scenario"


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named command script; ``study`` marks the locomotion scenarios of the horizon study."""

    name: str
    commands: str | None = None
    clip: str | None = None  # a reference .npz instead of a command script (relative: to the repo)
    description: str = ""
    study: bool = True
    skill: str = "locomotion"  # the skill a policy must have trained on to be evaluated here


def available(scenario_dir: Path = SCENARIO_DIR) -> list[str]:
    """Names of the scenario files."""
    return sorted(p.stem for p in Path(scenario_dir).glob("*.yaml"))


def load_scenario(name: str, scenario_dir: Path = SCENARIO_DIR) -> Scenario:
    """Read conf/scenario/<name>.yaml; an unknown name or key is an error naming it."""
    path = Path(scenario_dir) / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"scenario {name!r}: no {path}; available: {available(scenario_dir)}")
    node: dict[str, Any] = OmegaConf.to_container(OmegaConf.load(path), resolve=True)  # type: ignore[assignment]
    allowed = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(node) - allowed)
    if unknown:
        raise ValueError(f"scenario file {path}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    if (node.get("commands") is None) == (node.get("clip") is None):
        raise ValueError(
            f"scenario file {path}: give exactly one of 'commands' (a script like 'stand:2,slow:3,kick') "
            "and 'clip' (a reference .npz)"
        )
    node.setdefault("name", name)
    return Scenario(**node)


def load_scenarios(names: Sequence[str], scenario_dir: Path = SCENARIO_DIR) -> list[Scenario]:
    return [load_scenario(n, scenario_dir) for n in names]


def synthesize_reference(library: Any, scenario: Scenario, seed: int = 0) -> Clip:
    """The scenario's reference: the state machine run on its script (or the scenario's clip
    file), as one non-looping clip."""
    if scenario.clip is not None:
        path = Path(scenario.clip)
        clip = load(path if path.is_absolute() else REPO / path)
    else:
        clip = synthesize(library, scenario.commands, seed)
    return dataclasses.replace(clip, name=f"scenario:{scenario.name}", loop=False)


def skill_reference(lib: Any, skill: str, criteria: "SkillCriteria", seed: int, scenario_dir: str | None = None) -> Any:
    """The skill's scenario reference (state machine from stand and back), with its frame labels; the scenario
    file is read from ``scenario_dir`` (conf/evaluate.yaml's key, as the report reads it; None: conf/scenario)."""
    if skill not in lib.clips:
        raise ValueError(f"the motion library {getattr(lib, 'root', '')} has no {skill!r} clip; "
                         f"it has skills {sorted(getattr(lib, 'skills', {}) or [])}")
    scenario = load_scenario(criteria.scenarios[skill], Path(scenario_dir) if scenario_dir else SCENARIO_DIR)
    return synthesize_reference(lib, scenario, seed)
