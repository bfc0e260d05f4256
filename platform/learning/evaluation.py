"""Periodic evaluation during training: deterministic tracking episodes and policy videos.

Every trainer.eval_every iterations: trainer.eval_envs episodes of trainer.eval_steps policy
steps from reference state initialization, the policy's mean action, measured with
evals.rollout.run_tracking + evals.metrics.tracking_metrics (logged as eval/<metric>).
Every logger.video_every iterations: env 0 of the eval env rendered (MUJOCO_GL=egl) for
logger.video_steps steps into <run_dir>/videos/iter_<iteration>.mp4, logged to W&B; real time: every k-th
policy step rendered (:func:`video_stride`, k = 1 at the Go1 env's 100 Hz) and written at the policy rate / k.
Every trainer.skills_every iterations: trainer.skills_trials trials of each skill the run trains (kick,
jump) from stand, as ``python -m platform.bench skills --trials N --seed S`` runs them (S = the run's
seed + EVAL_SEED_OFFSET, randomization ``paper``, the thresholds of conf/evaluate.yaml ``skills``), logged as
skills/<skill>_<figure> (success_rate, fall_rate, the measures' medians and 10th percentiles); with
logger.skill_videos, one MP4 per skill of those trials (the first failed one, else trial 0, the reference
beside it) in <run_dir>/videos/ and on W&B as video/<skill>.
All three run trainer.eval_weights' weights (default auto: the ones a checkpoint written now would
give ``load_run`` and every bench command: the tail average once it holds an update, else the
moving average where kept, else the live weights), on a copy of the policy with the live
normalizer; which ones is logged as eval/weights.
The eval env has its own seed and the global RNG is forked, so training is not perturbed.
"""

from __future__ import annotations

import copy
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from omegaconf import OmegaConf
from torchrl.envs import EnvBase
from tensordict.nn import InteractionType, set_interaction_type

from envs.config import randomization_preset
from evals.metrics import tracking_metrics
from evals.rollout import run_tracking
from evals.scenarios import skill_reference
from evals.skills import SKILLS, SkillCriteria, render_trials, skill_trials, summarize
from platform.learning.checkpoint import LoadedRun, _with_overrides, policy_transforms
from platform.learning.closed_loop import PolicyRun, track_reference
from platform.motion import library
from platform.learning.config import LoggerConfig, TrainerConfig
from platform.files import written_whole
from platform.paths import CONFIG_DIR as CONF

if TYPE_CHECKING:
    from platform.learning.trainer import Trainer

EVAL_SEED_OFFSET = 7_777_777
MAX_VIDEO_FPS = 100.0  #: frames per second a training video is written at, at most (a faster policy: every k-th step)
log = logging.getLogger(__name__)


def render_frame(env: EnvBase, width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 image of env 0 from the batched physics' renderer."""
    base = env.base_env if hasattr(env, "base_env") else env
    physics = getattr(base, "physics", None)
    if physics is None or not hasattr(physics, "render"):
        raise RuntimeError(f"{type(base).__name__} has no physics.render(env_index, width, height): cannot record a video")
    return physics.render(env_index=0, width=width, height=height)


def policy_rate_hz(env: EnvBase) -> float:
    """Policy steps per second of ``env``: 1 / its batched physics' ``dt_policy`` (100 for the Go1 env)."""
    base = env.base_env if hasattr(env, "base_env") else env
    return 1.0 / float(base.physics.dt_policy)


def video_stride(policy_hz: float, max_fps: float = MAX_VIDEO_FPS) -> int:
    """Policy steps per video frame: the fewest that keep the frame rate ``policy_hz / stride`` <= ``max_fps``."""
    return max(1, math.ceil(policy_hz / max_fps - 1e-9))


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Writes ``frames`` (each (H, W, 3) uint8), shown ``fps`` per second, whole to path (platform.files.written_whole)."""
    import imageio.v2 as imageio

    with written_whole(path, ".mp4") as tmp:
        imageio.mimwrite(tmp, frames, fps=fps, macro_block_size=1)
    return path


class Evaluator:
    """Owns the eval env (built on first use) and runs evaluations and videos when due."""

    def __init__(self, trainer: "Trainer", tr: TrainerConfig, lg: LoggerConfig) -> None:
        self.trainer, self.tr, self.lg = trainer, tr, lg
        self.env: EnvBase | None = None
        self._ac = None  # the copy of the trainer's actor-critic that evaluations load their weights into
        self._skills: tuple[Any, dict[str, Any]] | None = None  # trainer.skills_every: criteria and references
        self.weights = "live"  # what the last evaluation or video ran
        self.videos_ok = True  # False after a video failed to render: no more videos this run

    def _weights_now(self) -> str:
        """trainer.eval_weights resolved: auto (and swa before the tail average holds an update) as load_run
        resolves auto on a checkpoint written now."""
        t, choice = self.trainer, self.tr.eval_weights
        has = {"swa": t.swa is not None and t.swa.updates > 0, "ema": t.ema is not None, "live": True}
        if choice in ("auto", "swa"):
            choice = next(w for w in ("swa", "ema", "live") if has[w])
        return choice

    def actor(self):  # noqa: ANN201 (ProbabilisticTensorDictSequential)
        """The actor the evaluation runs now, with :meth:`_weights_now`'s weights (sets ``self.weights``)."""
        t = self.trainer
        self.weights = self._weights_now()
        if self.weights == "live":
            return t.ac.actor
        if self._ac is None:
            self._ac = copy.deepcopy(t.ac)
            self._ac.modules().eval()
        average = t.swa if self.weights == "swa" else t.ema
        self._ac.modules().load_state_dict(average.state_dict())  # averaged parameters, the live buffers
        return self._ac.actor

    def _env(self) -> EnvBase:
        if self.env is None:
            t = self.trainer
            cfg = _with_overrides(t.cfg, "random", None)
            self.env = t.env_factory(cfg, t.clips, t.clip_weights, num_envs=self.tr.eval_envs, seed=t.seed + EVAL_SEED_OFFSET)
            policy_transforms(self.env, t.ac)
        return self.env

    def _skill_references(self, run: Any) -> tuple[Any, dict[str, Any]]:
        """(criteria, {skill: scenario reference}) of the skills the run trains whose clip its library has."""
        if self._skills is None:
            conf = OmegaConf.load(CONF / "evaluate.yaml")
            criteria = SkillCriteria.from_mapping(conf.get("skills"))
            t = self.trainer
            motion = t.cfg.get("motion") or {}
            lib = None if motion.get("demo", False) else library.load_library(library.run_library(motion, progress=False))
            trained = [s for s in SKILLS if run.trained_on(s)]  # bench skills' rule (closed_loop.PolicyRun)
            missing = [s for s in trained if lib is None or s not in lib.clips]
            if missing:
                log.warning("trainer.skills_every: the motion library has no %s clip: no skill trials for it", missing)
            refs = {s: skill_reference(lib, s, criteria, int(conf.get("scenario_seed", 0)), conf.get("scenario_dir"))
                    for s in trained if s not in missing}
            self._skills = (criteria, refs)
        return self._skills

    def skills(self, videos: bool = False) -> tuple[dict[str, float], dict[str, Path]]:
        """trainer.skills_trials trials of each trained skill (module docstring): skills/<skill>_<figure>; with
        ``videos``, also an MP4 per skill of its first failed trial, else its trial 0, the reference beside it
        (evals.skills render_trials): <run_dir>/videos/skills_<iteration>_<skill>_trial<k>_<outcome>.mp4."""

        t = self.trainer
        actor = self.actor()
        loaded = LoadedRun(cfg=t.cfg, actor=actor, ac=t.ac if self.weights == "live" else self._ac, frames=t.frames,
                           iteration=t.iteration, path=t.run_dir, weights=self.weights)
        run = PolicyRun(name=t.run_dir.name, path=t.run_dir, horizon=int(t.cfg.reference.horizon), seed=t.seed, loaded=loaded)
        criteria, refs = self._skill_references(run)
        out: dict[str, float] = {}
        paths: dict[str, Path] = {}
        for skill, reference in refs.items():
            log_ = track_reference(run, reference, num_envs=self.tr.skills_trials, seed=t.seed + EVAL_SEED_OFFSET,
                                   randomization=randomization_preset("paper"), progress=False)
            trials = skill_trials(skill, log_, reference, criteria)
            summary = summarize(trials, criteria)
            out.update({f"skills/{k}": float(v) for k, v in summary.items()
                        if isinstance(v, (int, float)) and not isinstance(v, bool) and "_ref_" not in k})
            if videos:

                stem = t.run_dir / "videos" / f"skills_{t.iteration:06d}_{skill}"
                rendered = self._rendered(lambda: render_trials(log_, trials, reference, stem, progress=False, fail_first=True,
                                                                width=self.lg.video_width, height=self.lg.video_height)[0])
                if rendered is not None:
                    paths[skill] = rendered
        return out, paths

    def _rendered(self, render: Any) -> Path | None:
        """``render()``'s video, or None: a video that cannot be made (no OpenGL, no ffmpeg) costs the run its
        videos, not the run; the first failure is logged and the run goes on without videos."""
        if not self.videos_ok:
            return None
        try:
            return render()
        except Exception as exc:  # noqa: BLE001 (the renderer's errors are many: mujoco.FatalError, OSError, RuntimeError)
            log.warning("videos: %s: %s; the run goes on without videos (check MUJOCO_GL=egl and ffmpeg)", type(exc).__name__, exc)
            self.videos_ok = False
            return None

    def evaluate(self) -> dict[str, float]:
        log = run_tracking(self._env(), self.actor(), self.tr.eval_steps, progress=False)
        return {f"eval/{k}": float(v) for k, v in tracking_metrics(log).items()}

    def video(self, iteration: int) -> Path:
        """logger.video_steps policy steps of eval env 0, a frame every :func:`video_stride` steps, written at the
        rate they are rendered (the policy rate / stride): the video plays in real time."""
        env, actor = self._env(), self.actor()
        policy_hz = policy_rate_hz(env)
        stride = video_stride(policy_hz)
        frames = []
        with torch.inference_mode(), set_interaction_type(InteractionType.DETERMINISTIC, thread_local=True):
            td = env.reset()
            for step in range(self.lg.video_steps):
                actor(td)
                _, td = env.step_and_maybe_reset(td)
                if step % stride == 0:
                    frames.append(render_frame(env, self.lg.video_width, self.lg.video_height))
        return write_video(frames, self.trainer.run_dir / "videos" / f"iter_{iteration:06d}.mp4", fps=policy_hz / stride)

    def maybe_run(self, iteration: int, logger: Any) -> dict[str, float | str]:
        out: dict[str, float | str] = {}
        evaluate = self.tr.eval_every > 0 and iteration % self.tr.eval_every == 0
        video = self.lg.video_every > 0 and iteration % self.lg.video_every == 0
        skills = self.tr.skills_every > 0 and iteration % self.tr.skills_every == 0
        with torch.random.fork_rng():
            if evaluate:
                out.update(self.evaluate())
            if skills:
                metrics, videos = self.skills(videos=self.lg.skill_videos)
                out.update(metrics)
                for skill, path in videos.items():
                    logger.log_video(path, key=f"video/{skill}")
            path = self._rendered(lambda: self.video(iteration)) if video else None
            if path is not None:
                logger.log_video(path)
        if evaluate or video or skills:
            out["eval/weights"] = self.weights
        return out
