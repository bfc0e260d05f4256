"""Closed-loop evaluation: trained policies track scenario references in the batched env.

For each policy and scenario reference, ``num_envs`` episodes run in parallel from the reference's
frame 0 (``init=start``), once per evaluation seed, with the randomization preset of the caller
("paper": the training randomization, so the episodes of one seed differ; "none": every episode
of a seed is the same, so use ``num_envs=1``). Every step records velocity, joint and posture
tracking errors, foot contacts and falls (evals.rollout.TrackingLog).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from evals.rollout import TrackingLog, run_tracking
from evals.tracking import ScenarioEval
from platform.learning.checkpoint import load_run, make_policy_env
from platform.motion.clip import Clip


@dataclasses.dataclass
class PolicyRun:
    """A trained run to evaluate: its folder, reference horizon N, training seed and the loaded policy."""

    name: str
    path: Path
    horizon: int
    seed: int
    loaded: Any  # platform.learning.checkpoint.LoadedRun

    def trained_on(self, skill: str) -> bool:
        """Whether the run trained on ``skill``: trainer.skill_weights empty (every skill of the
        library) or giving it a positive weight."""
        weights = (self.loaded.cfg.get("trainer") or {}).get("skill_weights") or {}
        return not weights or float(weights.get(skill, 0.0)) > 0.0

    @classmethod
    def load(cls, run_dir: Path | str, which: str = "last", weights: str = "auto") -> "PolicyRun":
        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise FileNotFoundError(f"runs: {run_dir} is not a run folder (a training run's hydra.run.dir)")
        loaded = load_run(run_dir, which, weights)
        horizon, seed = int(loaded.cfg.reference.horizon), int(loaded.cfg.get("seed", 0))
        name = run_dir.name if len(run_dir.name) <= 24 and "=" not in run_dir.name else _short_name(loaded.cfg)
        return cls(
            name=name,
            path=run_dir,
            horizon=horizon,
            seed=seed,
            loaded=loaded,
        )


def _short_name(cfg: Any) -> str:
    """<skills>_N<horizon>_s<seed> for a run whose folder name is a long Hydra override string."""
    weights = (cfg.get("trainer") or {}).get("skill_weights") or {}
    skills = [k for k, w in weights.items() if float(w) > 0]
    label = "all" if not skills else (skills[0] if len(skills) == 1 else "multi")
    return f"{label}_N{int(cfg.reference.horizon)}_s{int(cfg.get('seed', 0))}"


def sweep_runs(sweep_dir: Path | str) -> list[Path]:
    """The run folders of a sweep (Hydra multirun dir): every sub-folder holding checkpoints/."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"sweep: {sweep_dir} is not a folder (a Hydra multirun directory)")
    runs = sorted(p for p in sweep_dir.iterdir() if (p / "checkpoints").is_dir())
    if not runs:
        raise FileNotFoundError(f"sweep: no run folder (with checkpoints/) under {sweep_dir}")
    return runs


def _long_enough(loaded: Any, reference: Clip) -> Any:
    """The run with its time limit (task.episode_seconds) raised to cover the whole reference,
    so that the episode ends at the reference's end (truncated), not at the training time limit."""
    cfg = OmegaConf.create(OmegaConf.to_container(loaded.cfg, resolve=True))
    cfg.task.episode_seconds = max(float(cfg.task.episode_seconds), reference.duration + 1.0)
    return dataclasses.replace(loaded, cfg=cfg)


def track_reference(
    run: PolicyRun,
    reference: Clip,
    *,
    num_envs: int,
    seed: int,
    randomization: str | DictConfig | None,
    progress: bool = True,
) -> TrackingLog:
    """``num_envs`` episodes of ``run``'s policy tracking ``reference`` from its frame 0."""
    env = make_policy_env(
        _long_enough(run.loaded, reference), [reference], num_envs=num_envs, seed=seed, init="start",
        randomization=randomization,
    )
    try:
        return run_tracking(env, run.loaded.actor, reference.num_frames, progress=progress)
    finally:
        env.close()


def evaluate_scenarios(
    runs: Sequence[PolicyRun],
    references: dict[str, tuple[Clip, np.ndarray, bool, str]],
    *,
    num_envs: int,
    seeds: Sequence[int],
    randomization: str | DictConfig | None,
    progress: bool = True,
) -> list[ScenarioEval]:
    """Every run on every scenario reference, for every evaluation seed.

    Args:
        runs: the policies.
        references: scenario name -> (reference clip, per-frame predictability error (F,), study flag,
            skill); a run is evaluated on a scenario only if it trained on the scenario's skill.
        num_envs: parallel episodes per (run, scenario, seed).
        seeds: evaluation seeds (env seeds: randomization draws, observation noise, pushes).
        randomization: preset name ("none", "paper"), a preset's config (checkpoint.randomization_preset)
            or None for the run's own.
    """
    out = []
    for run in runs:
        for name, (clip, frame_error, study, skill) in references.items():
            if not run.trained_on(skill):
                continue
            logs = [
                track_reference(run, clip, num_envs=num_envs, seed=s, randomization=randomization, progress=progress)
                for s in seeds
            ]
            task = run.loaded.cfg.task
            out.append(
                ScenarioEval(
                    run.name, run.horizon, name, study, list(seeds), logs, frame_error, clip,
                    action_mode=str(task.action_mode), action_scale=float(task.action_scale),
                )
            )
    return out
