"""The training loop: collect (B, T) -> GAE -> PPO epochs -> log -> checkpoint, until the budget.

``train(cfg)`` is what ``python -m platform.train`` calls (and tests call directly). The trainer
owns the loop, logs and checkpoints; the algorithm (ppo.PPO) exposes small steps.
"""

from __future__ import annotations

import copy
import os
import random
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from tqdm import tqdm

from envs.config import parse_env_settings
from envs.factory import make_env
from envs.reference import build_clip_bank
from platform import keys
from platform.learning import checkpoint as ckpt
from platform.learning.provenance import record_start
from platform.learning.config import ConfigError, validate_learning_config
from platform.learning.evaluation import Evaluator
from platform.learning import resume as resuming
from platform.learning.logging import MetricsLogger, read_metrics, truncate_metrics  # noqa: F401 (read_metrics: the trainer's readers)
from platform.learning.policy import build_actor_critic, std_ceiling, use_bf16
from platform.learning.ppo import PPO
from platform.learning.rollout import EpisodeStats, Rollout
from platform.learning.run_lock import run_lock
from platform.learning.sampler import FailureWeights, load_training_clips, skill_weighted_clips
from platform.motion.clip import Clip
from platform.files import disk_full_named, written_whole

EnvFactory = Callable[..., EnvBase]  # (cfg, clips, clip_weights, *, num_envs, seed) -> env
SEED_STRIDE = 1_000_003  # env seed after checkpoint k: seed + SEED_STRIDE * k


class TrainingDiverged(RuntimeError):
    """Every PPO gradient step of trainer.max_skipped_iterations iterations in a row was skipped (a non-finite
    loss or gradient): the run stops instead of spending its budget; the message names the iterations."""


def default_env_factory(cfg: DictConfig, clips: Sequence[Clip], clip_weights: Sequence[float] | None, *, num_envs: int | None = None, seed: int | None = None) -> EnvBase:
    return make_env(cfg, clips, clip_weights, num_envs=num_envs, seed=seed)


def skill_vocabulary(clips: Sequence[Clip]) -> tuple[tuple[str, ...], torch.Tensor]:
    """Names for SKILL_INDEX values (the env's clip bank vocabulary, envs.reference) and each clip's
    index among them (C,)."""
    bank = build_clip_bank(clips)
    return tuple(bank.skills), torch.as_tensor(bank.skill_index, dtype=torch.int64)


def validate_config(cfg: DictConfig) -> dict[str, Any]:
    """Every group checked before anything is built: learning groups here, env groups by envs.config.

    Raises ConfigError (learning) or envs.config.ConfigError, each naming the key.
    """
    typed = validate_learning_config(cfg)
    parse_env_settings(cfg)
    return typed


class WeightAverage:
    """A running average of a module's parameters, folded in once per iteration with torch.optim.swa_utils'
    update functions: exponential (``decay`` in (0, 1): EMA) or uniform over every update so far (``decay``
    None: SWA's average, the tail average of ``trainer.swa_start``). ``source`` gives the tensors folded in
    (default: the live parameters; the tail average folds in the EMA's). Buffers (the observation
    normalizer, the std ceiling) are the live module's: :meth:`state_dict` is the module's state dict with
    the averaged parameters in place of the live ones, loadable as is (``load_run(..., weights="ema")``)."""

    def __init__(self, module: torch.nn.Module, decay: float | None,
                 source: Callable[[], list[torch.Tensor]] | None = None) -> None:
        self.module = module
        self.names = [name for name, _ in module.named_parameters()]
        self.params = [p.detach().clone() for p in module.parameters()]
        self.updates = 0
        self._source = source or (lambda: [p.detach() for p in self.module.parameters()])
        swa = torch.optim.swa_utils
        self._avg = swa.get_swa_multi_avg_fn() if decay is None else swa.get_ema_multi_avg_fn(float(decay))

    def update(self) -> None:
        live = self._source()
        if self.updates == 0:  # as AveragedModel: the first update copies
            for average, value in zip(self.params, live):
                average.copy_(value)
        else:
            self._avg(self.params, live, self.updates)
        self.updates += 1

    def state_dict(self) -> dict[str, torch.Tensor]:
        state = dict(self.module.state_dict())
        state.update({name: p.clone() for name, p in zip(self.names, self.params)})
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor] | None, updates: int) -> None:
        if state is None:  # a checkpoint of a run without the average: start it from the live weights
            self.params = [p.detach().clone() for p in self.module.parameters()]
            self.updates = 0
            return
        self.params = [state[name].detach().clone() for name in self.names]
        self.updates = updates


class Trainer:
    """Holds env, actor-critic, PPO, logger; ``run()`` trains until the frame or time budget."""

    def __init__(self, cfg: DictConfig, run_dir: Path, env_factory: EnvFactory | None = None,
                 clips: Sequence[Clip] | None = None) -> None:
        self.typed = validate_config(cfg)
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.tr, self.mcfg, self.acfg = self.typed["trainer"], self.typed["model"], self.typed["algo"]
        self.seed = int(cfg.seed)
        self.env_factory = env_factory or default_env_factory
        self.collect_threads = int(self.tr.torch_threads or cfg.env.threads)  # 0 / null: env.threads (checked >= 1)
        self.update_threads = int(self.tr.update_threads or cfg.env.threads)
        torch.set_num_threads(self.collect_threads)
        self._seed_all(self.seed)
        all_clips = list(clips) if clips is not None else load_training_clips(cfg)
        self.clips, self.clip_weights = skill_weighted_clips(all_clips, self.tr.skill_weights)
        self.env = self.env_factory(cfg, self.clips, self.clip_weights, num_envs=int(cfg.env.num_envs), seed=self.seed)
        self.num_envs = int(self.env.batch_size[0])
        self.dims = self._dims(self.env)
        self.ac = build_actor_critic(self.mcfg, **self.dims)
        ckpt.policy_transforms(self.env, self.ac)
        self.ppo = PPO(self.acfg, self.ac)
        if self.tr.overlap:  # the critic's thread beside the update's: the same low priority, one torch thread
            nice = self.tr.update_nice
            self.ppo.thread_init = lambda: (_lower_thread_priority(nice), torch.set_num_threads(1))
        if use_bf16(self.mcfg) and self.mcfg.name == "lstm" and self.mcfg.critic == "lstm":
            # every reader of the normalized observation is a bf16 LSTM: hand it bf16 directly
            self.ppo.input_dtype = torch.bfloat16
        self.skills, self.clip_skill = skill_vocabulary(self.clips)
        self.stats = EpisodeStats(self.num_envs, len(self.skills))
        self._clip_env = getattr(self.env, "base_env", self.env)
        # trainer.base_drift_from: task.termination.max_base_drift switched on at that progress (None: not configured)
        task = getattr(self._clip_env, "task", None)
        self._base_drift_on: bool | None = False if getattr(task, "has_base_drift", False) else None
        if self._base_drift_on is not None:
            self._clip_env.set_base_drift(False)
        self.failure = None  # trainer.failure_sampling: the clip weights follow each clip's falls
        if self.tr.failure_sampling > 0:
            if not hasattr(self._clip_env, "set_clip_weights"):
                raise ConfigError(f"trainer.failure_sampling={self.tr.failure_sampling} needs an env with set_clip_weights; "
                                  f"{type(self._clip_env).__name__} has none")
            self.failure = FailureWeights(self.clip_weights, self.tr.failure_sampling, self.tr.failure_sampling_decay)
        # trainer.overlap: the rollout runs a copy of the policy (the behaviour policy, one update behind)
        self.behaviour = copy.deepcopy(self.ac) if self.tr.overlap else self.ac
        self._pending: tuple[TensorDictBase, dict[str, torch.Tensor]] | None = None  # collected, not yet learned
        self.rollout = Rollout(self.env, self.behaviour, self.tr.rollout_steps, self.stats)
        self.generator = torch.Generator().manual_seed(self.seed)
        self.iteration, self.frames, self.wall_s = 0, 0, 0.0
        self.ema = WeightAverage(self.ac.modules(), self.tr.ema_decay) if self.tr.ema_decay > 0 else None
        # trainer.swa_start: the uniform average of the weights (of the EMA's, where kept) from that progress on
        source = (lambda: self.ema.params) if self.ema is not None else None
        self.swa = WeightAverage(self.ac.modules(), None, source) if self.tr.swa_start is not None else None
        self.evaluator = Evaluator(self, self.tr, self.typed["logger"]) if self.tr.eval_every > 0 or self.tr.skills_every > 0 or self.typed["logger"].video_every > 0 else None

    @staticmethod
    def _seed_all(seed: int) -> None:
        torch.manual_seed(seed)
        np.random.seed(seed % 2**32)
        random.seed(seed)

    @staticmethod
    def _dims(env: EnvBase) -> dict[str, int]:
        spec = env.observation_spec
        priv = spec[keys.PRIVILEGED].shape[-1] if keys.PRIVILEGED in spec.keys() else 0
        return {"obs_dim": spec[keys.OBSERVATION].shape[-1], "action_dim": env.action_spec.shape[-1], "privileged_dim": priv}

    # --- budget and schedules -------------------------------------------------------------------
    def progress(self, frames: int | None = None) -> float:
        """Training progress in [0, 1]: the larger of the frame (``frames``, default the frames counted so far)
        and the wall-time fractions."""
        p = (self.frames if frames is None else frames) / self.tr.total_frames
        if self.tr.max_minutes:
            p = max(p, self.wall_s / (60.0 * self.tr.max_minutes))
        return min(p, 1.0)

    def _apply_schedules(self) -> None:
        p = self.progress()
        ceiling = std_ceiling(p, self.mcfg.std_init, self.mcfg.std_final, self.mcfg.std_schedule)
        self.ac.std_head.set_ceiling(ceiling)
        self.behaviour.std_head.set_ceiling(ceiling)
        if self._base_drift_on is not None and self._base_drift_on != (p >= self.tr.base_drift_from):
            self._base_drift_on = not self._base_drift_on
            self._clip_env.set_base_drift(self._base_drift_on)
        if self.acfg.lr_schedule == "linear":
            self.ppo.set_lr(max(self.acfg.lr_min, self.acfg.lr * (1.0 - p)))

    # --- checkpoints ------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "cfg": OmegaConf.to_container(self.cfg, resolve=True),
            "dims": self.dims,
            "model": self.ac.modules().state_dict(),
            "ppo": self.ppo.state_dict(),
            "iteration": self.iteration,
            "frames": self.frames,
            "wall_s": self.wall_s,
            "rng": ckpt.rng_state(),
            "generator": self.generator.get_state(),
            **({"model_ema": self.ema.state_dict(), "ema_updates": self.ema.updates} if self.ema is not None else {}),
            **({"model_swa": self.swa.state_dict(), "swa_updates": self.swa.updates}
               if self.swa is not None and self.swa.updates > 0 else {}),
            **({"failure_sampling": self.failure.state_dict()} if self.failure is not None else {}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ac.modules().load_state_dict(state["model"])
        if self.behaviour is not self.ac:
            self.behaviour.modules().load_state_dict(state["model"])
        self._pending = None
        self.ppo.load_state_dict(state["ppo"])
        self.iteration, self.frames, self.wall_s = int(state["iteration"]), int(state["frames"]), float(state["wall_s"])
        ckpt.set_rng_state(state["rng"])
        self.generator.set_state(state["generator"])
        if self.ema is not None:
            self.ema.load_state_dict(state.get("model_ema"), int(state.get("ema_updates", 0)))
        if self.swa is not None:  # (a checkpoint from before swa_start holds none: the average starts afresh)
            self.swa.load_state_dict(state.get("model_swa"), int(state.get("swa_updates", 0)))
        if self.failure is not None and "failure_sampling" in state:  # (a run that had it off starts it afresh)
            self.failure.load_state_dict(state["failure_sampling"])
            self._clip_env.set_clip_weights(self.failure.weights())

    def _restart_env(self) -> None:
        """Reseed by (seed, iteration) and reset every env: identical in resumed and fresh runs."""
        self.env.set_seed(self.seed + SEED_STRIDE * self.iteration)
        self.rollout.reset()

    def resume(self) -> None:
        state, path = ckpt.load_checkpoint(self.run_dir)
        self.load_state_dict(state)
        print(f"resumed {self.run_dir} from {path.name}: iteration {self.iteration}, {self.frames} frames", flush=True)

    # --- one iteration ----------------------------------------------------------------------------
    def _iteration(self) -> dict[str, float]:
        if self.tr.overlap:
            return self._overlapped_iteration()
        self._apply_schedules()
        t0 = time.perf_counter()
        batch = self.rollout.collect()
        t1 = time.perf_counter()
        self.ppo.compute_advantages(batch)
        torch.set_num_threads(self.update_threads)
        try:
            losses = self.ppo.update(batch, generator=self.generator)
        finally:
            torch.set_num_threads(self.collect_threads)
        # after the update: the next rollout and its update share the normalizer (ratio 1 at epoch 0)
        self.ac.update_normalizers(batch.reshape(-1))
        self._update_averages(self.frames + batch.numel())
        t2 = time.perf_counter()
        return self._finish_iteration(batch, losses, t2 - t0, t1 - t0, t2 - t1)

    def _finish_iteration(self, batch: TensorDictBase, losses: dict[str, float] | None, iteration_s: float,
                          collect_s: float, update_s: float) -> dict[str, float]:
        """Count the iteration's frames and time; its metrics (losses: None when nothing was learned)."""
        frames = batch.numel()
        self.iteration += 1
        self.frames += frames
        self.wall_s += iteration_s
        metrics = {"iteration": self.iteration, "frames": self.frames, "wall_s": round(self.wall_s, 3),
                   "frames_per_s": frames / iteration_s, "collect_s": collect_s, "update_s": update_s, "iteration_s": iteration_s}
        metrics.update(self._batch_metrics(batch))
        metrics.update({f"loss/{k}": v for k, v in (losses or {}).items()})
        metrics.update({"action_std": float(self.ac.std_head.std().detach().mean()), "std_ceiling": float(self.ac.std_head.ceiling)})
        if self.swa is not None:  # how many updates the tail average holds (0 before trainer.swa_start)
            metrics["swa_updates"] = self.swa.updates
        if self._base_drift_on is not None:
            metrics["base_drift_on"] = float(self._base_drift_on)
        return metrics

    # --- the overlapped loop (trainer.overlap) ----------------------------------------------------
    def _learn(self, batch: TensorDictBase, norm_state: dict[str, torch.Tensor]) -> dict[str, float]:
        """The PPO update of a batch the behaviour policy collected, on the trained policy (self.ac),
        with the normalizer statistics that batch was collected under; then the weight average."""
        _load_norm_state(self.ac, norm_state)
        losses = self.ppo.update(batch, generator=self.generator, behaviour_done=self.ppo.reevaluates_behaviour)
        self._update_averages(self.frames)  # (the batch's frames are counted: it was collected an iteration ago)
        return losses

    def _update_averages(self, frames: int) -> None:
        """After the PPO update of a batch: the EMA, then the tail average, where the progress that batch
        brought training to (``frames`` counted with it) has reached trainer.swa_start."""
        if self.ema is not None:
            self.ema.update()
        if self.swa is not None and self.progress(frames) >= self.tr.swa_start:
            self.swa.update()

    def _sync_behaviour(self) -> None:
        """The behaviour policy takes the trained parameters (its normalizer stays: it is a batch ahead)."""
        with torch.no_grad():
            torch._foreach_copy_(list(self.behaviour.modules().parameters()), list(self.ac.modules().parameters()))

    def _overlapped_iteration(self) -> dict[str, float]:
        """Collect batch k with the behaviour policy while a second thread runs the PPO update of batch
        k - 1 (collected by the same behaviour parameters); then the behaviour policy takes the new
        parameters. So batch k is collected one update behind the policy it trains, a fixed lag that
        the PPO ratio corrects for (SAMPLE_LOG_PROB is the behaviour policy's; under bf16 re-evaluated
        by the behaviour copy, here). Every result is independent of thread timing: each thread works
        on its own modules and tensors, and the two meet only at the join. Batch k stays pending until
        the next iteration, or :meth:`_drain` (before a checkpoint) learns it at once."""
        self._apply_schedules()
        t0 = time.perf_counter()
        pending, self._pending = self._pending, None
        out: dict[str, Any] = {}

        def learner() -> None:
            _lower_thread_priority(self.tr.update_nice)
            t = time.perf_counter()
            try:
                out["losses"] = self._learn(*pending)
            except BaseException as error:  # noqa: BLE001 (re-raised on the main thread)
                out["error"] = error
            out["update_s"] = time.perf_counter() - t

        thread = threading.Thread(target=learner, name="ppo-update", daemon=True) if pending is not None else None
        if thread is not None:
            thread.start()
        try:
            batch = self.rollout.collect()
            self.ppo.compute_advantages(batch)
            if self.ppo.reevaluates_behaviour:
                self.ppo.behaviour_log_prob(batch, self.behaviour)
            norm_state = _norm_state(self.behaviour)
            self.behaviour.update_normalizers(batch.reshape(-1))
        finally:
            t1 = time.perf_counter()
            if thread is not None:
                thread.join()
        if "error" in out:
            raise out["error"]
        self._sync_behaviour()
        self._pending = (batch, norm_state)
        t2 = time.perf_counter()
        return self._finish_iteration(batch, out.get("losses"), t2 - t0, t1 - t0, out.get("update_s", 0.0))

    def _drain(self, metrics: dict[str, float]) -> None:
        """Learn the pending batch now (sequentially), so that nothing is pending and the behaviour and
        trained policies are equal: the state a checkpoint saves and a resume starts from. The
        iteration's metrics take this update's losses and time."""
        if self._pending is None:
            return
        t = time.perf_counter()
        batch, norm_state = self._pending
        self._pending = None
        losses = self._learn(batch, norm_state)
        _load_norm_state(self.ac, _norm_state(self.behaviour))
        self._sync_behaviour()
        dt = time.perf_counter() - t
        self.wall_s += dt
        metrics.update({f"loss/{k}": v for k, v in losses.items()})
        if self.swa is not None:
            metrics["swa_updates"] = self.swa.updates
        metrics["update_s"] = metrics.get("update_s", 0.0) + dt
        metrics["iteration_s"] = metrics["iteration_s"] + dt
        metrics["frames_per_s"] = batch.numel() / metrics["iteration_s"]
        metrics["wall_s"] = round(self.wall_s, 3)

    def _batch_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        nxt = batch.get(keys.NEXT)
        out = {"reward": float(nxt.get(keys.REWARD).mean()), "done_rate": float(nxt.get(keys.DONE).float().mean()),
               "terminated_rate": float(nxt.get(keys.TERMINATED).float().mean())}
        skill = nxt.get(keys.SKILL_INDEX, None)
        skill = skill.reshape(-1).long() if skill is not None else torch.zeros(batch.numel(), dtype=torch.int64)
        counts = torch.bincount(skill, minlength=len(self.skills)).clamp_min(1).double()
        terms = nxt.get(keys.REWARD_TERMS, None)
        for name in terms.keys() if terms is not None else ():
            value = terms.get(name).reshape(-1).double()
            out[f"reward/{name}"] = float(value.mean())
            by_skill = torch.bincount(skill, weights=value, minlength=len(self.skills)) / counts
            for i in torch.unique(skill).tolist():
                out[f"{self.skills[i]}/reward/{name}"] = float(by_skill[i])
        self._clip_outcomes(nxt, out)
        st = self.stats
        for i in torch.nonzero(st.count).flatten().tolist():
            out[f"{self.skills[i]}/episode_return"] = float(st.ret_sum[i] / st.count[i])
            out[f"{self.skills[i]}/episode_length"] = float(st.len_sum[i] / st.count[i])
            out[f"{self.skills[i]}/episodes"] = float(st.count[i])
        if st.count.sum() > 0:
            out["episode_return"] = float(st.ret_sum.sum() / st.count.sum())
            out["episode_length"] = float(st.len_sum.sum() / st.count.sum())
        st.clear()
        return out

    def _clip_outcomes(self, nxt: TensorDictBase, out: dict[str, float]) -> None:
        """Each skill's share of the batch's ended episodes that terminated early (falls, drift), in ``out``;
        with trainer.failure_sampling, each clip's counts update the clip weights of the next resets, and
        each skill's sampling share is logged."""
        clip, done = nxt.get(keys.CLIP_INDEX, None), nxt.get(keys.DONE).reshape(-1)
        if clip is None:
            return
        clip = clip.reshape(-1).long()[done]
        failed = nxt.get(keys.TERMINATED).reshape(-1)[done].double()
        c = len(self.clips)
        ended, fell = torch.bincount(clip, minlength=c).double(), torch.bincount(clip, weights=failed, minlength=c).double()
        by_skill = torch.zeros(len(self.skills), dtype=torch.float64)
        ended_skill = by_skill.index_add(0, self.clip_skill, ended)
        fell_skill = by_skill.index_add(0, self.clip_skill, fell)
        for i in torch.nonzero(ended_skill).flatten().tolist():
            out[f"{self.skills[i]}/termination_rate"] = float(fell_skill[i] / ended_skill[i])
        if self.failure is None:
            return
        self.failure.observe(ended.numpy(), fell.numpy())
        weights = self.failure.weights()
        self._clip_env.set_clip_weights(weights)
        share = by_skill.index_add(0, self.clip_skill, torch.from_numpy(weights))
        for i in torch.unique(self.clip_skill).tolist():  # the skills this run trains on
            out[f"{self.skills[i]}/sample_share"] = float(share[i])

    def _done(self) -> bool:
        return self.frames >= self.tr.total_frames or (bool(self.tr.max_minutes) and self.wall_s >= 60.0 * self.tr.max_minutes)

    def _fit_bar_total(self, bar: tqdm, frames: int) -> None:
        """Under a wall-time budget, the bar's total is the frame count the budget will reach, so
        that its percentage and ETA follow whichever budget ends training first."""
        p = self.progress()
        if p > 0.0:
            bar.total = max(frames, min(self.tr.total_frames, int(round(frames / p))))

    def _check_skipped(self, metrics: dict[str, float]) -> None:
        """Counts the iterations in a row whose every gradient step was skipped (``loss/skipped_share`` 1; an
        iteration that learned nothing, the first of trainer.overlap, leaves the count); raises TrainingDiverged
        at trainer.max_skipped_iterations."""
        share = metrics.get("loss/skipped_share")
        if share is None:
            return
        self._skipped = self._skipped + 1 if share >= 1.0 else 0
        limit = self.tr.max_skipped_iterations
        if self._skipped >= limit:
            raise TrainingDiverged(
                f"training stopped at iteration {self.iteration}: every PPO gradient step of iterations "
                f"{self.iteration - limit + 1}..{self.iteration} was skipped (a non-finite loss or gradient; "
                f"trainer.max_skipped_iterations={limit}); the checkpoints of {self.run_dir} hold the weights before it")

    def run(self, resume: bool = False) -> Path:
        """Trains until the budget; returns the run directory."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume:
            self.resume()
            truncate_metrics(self.run_dir, self.iteration)
        config_path = self.run_dir / "config.yaml"  # the run as it goes on from here
        with disk_full_named(config_path), written_whole(config_path, ".yaml.tmp") as tmp:
            tmp.write_text(OmegaConf.to_yaml(self.cfg, resolve=True))
        record_start(self.run_dir)  # run_info.json: the commit of this start
        self._skipped = 0
        logger = MetricsLogger(self.run_dir, self.typed["logger"], self.cfg, resume=resume)
        self._restart_env()
        bar = tqdm(total=self.tr.total_frames, initial=self.frames, unit="frame", unit_scale=True,
                   disable=not self.tr.progress_bar, dynamic_ncols=True)
        try:
            while not self._done():
                metrics = self._iteration()
                checkpoint = self.iteration % self.tr.checkpoint_every == 0 or self._done()
                if checkpoint:
                    self._drain(metrics)  # trainer.overlap: learn the pending batch first
                if self.evaluator is not None:
                    metrics.update(self.evaluator.maybe_run(self.iteration, logger))
                logger.log(metrics)
                self._check_skipped(metrics)  # (before a checkpoint: it would save what the skipped steps saw)
                self._fit_bar_total(bar, metrics["frames"])
                bar.update(metrics["frames"] - bar.n)
                bar.set_postfix(fps=f"{metrics['frames_per_s']:.0f}", reward=f"{metrics['reward']:.3f}",
                                std=f"{metrics['action_std']:.2f}")
                if checkpoint:
                    self._apply_schedules()  # the saved std ceiling is that of the progress reached
                    ckpt.save_checkpoint(self.run_dir, self.state_dict(), self.iteration, self.tr.keep_checkpoints)
                    self._restart_env()
            logger.finish_training(ckpt.list_checkpoints(self.run_dir)[-1])  # W&B: the summary, the last checkpoint
        finally:
            bar.close()
            logger.close()
            self.ppo.close()
        if self.tr.learning_curve:
            from platform.learning.curves import plot_curve

            plot_curve(self.run_dir)
        return self.run_dir


def _lower_thread_priority(nice: int) -> None:
    """Give the calling thread (Linux: its own scheduling entity) the nice value ``nice`` (> 0: it runs
    when a core would otherwise idle, as during the collection's one-threaded policy steps, and
    yields to MuJoCo's stepping threads). A no-op where the platform has no per-thread priority."""
    if nice <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    except OSError:  # not permitted (a sandbox, another OS): run at the inherited priority
        pass


def _norm_state(ac: Any) -> dict[str, torch.Tensor]:
    """A copy of the normalizers' statistics (observation, privileged)."""
    norms = {"obs": ac.obs_norm, "priv": ac.priv_norm}
    return {f"{n}.{k}": v.clone() for n, m in norms.items() if m is not None for k, v in m.state_dict().items()}


def _load_norm_state(ac: Any, state: dict[str, torch.Tensor]) -> None:
    for name, module in (("obs", ac.obs_norm), ("priv", ac.priv_norm)):
        if module is not None:
            module.load_state_dict({k.split(".", 1)[1]: v for k, v in state.items() if k.startswith(name + ".")})


def hydra_run_dir() -> Path:
    """Hydra's run (or multirun job) directory; ./runs/manual outside Hydra."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except (ImportError, ValueError):
        return Path("runs") / "manual"


def train(cfg: DictConfig, *, run_dir: Path | None = None, env_factory: EnvFactory | None = None,
          clips: Sequence[Clip] | None = None, overrides: Sequence[str] | None = None) -> Path:
    """Trains a policy as cfg says; resume=<run_dir> continues that run. Returns the run dir.

    The config that runs (for a resume: the stored one with the changes a resume may make, platform.learning.resume)
    is validated before anything is built or written; a ConfigError (or envs.config.ConfigError) names the key.
    The run folder's lock (platform.learning.run_lock) is then held until the training ends: a second training on
    a folder in use, a resume or an auto-resume of a live run too, is refused with RunFolderInUse. ``overrides``:
    the command line's overrides a ``resume=`` applies (default: the Hydra job's). env_factory and clips replace
    envs.factory.make_env and the motion library (tests).
    """
    run_dir = Path(cfg.resume) if cfg.get("resume") else Path(run_dir) if run_dir is not None else hydra_run_dir()
    overrides = resuming.command_overrides() if overrides is None else list(overrides)
    plan_training(cfg, run_dir, overrides)  # every check before the lock is taken (its file is the first one written)
    with run_lock(run_dir):
        cfg, resume = plan_training(cfg, run_dir, overrides, announce=True)  # the same, now that no other training can start
        resuming.check_no_links(run_dir)
        resuming.remove_temp_files(run_dir)
        return Trainer(cfg, run_dir, env_factory, clips).run(resume=resume)


def plan_training(cfg: DictConfig, run_dir: Path, overrides: Sequence[str], announce: bool = False) -> tuple[DictConfig, bool]:
    """(the config a training in ``run_dir`` runs, whether it resumes), validated: a ``resume=``, the stored config
    with the overrides' keys applied; a folder that holds checkpoints (a SLURM requeue, a rerun), its auto-resume
    with every difference of ``cfg`` from the stored config applied or refused; else ``cfg``, a fresh run."""
    if cfg.get("resume"):
        stored = resuming.stored_config(run_dir, warn=announce)
        cfg = resuming.resumed_config(run_dir, stored, cfg, resuming.override_keys(overrides))
    elif ckpt.list_checkpoints(run_dir):
        if not cfg.trainer.auto_resume:
            raise ConfigError(f"{run_dir} already holds checkpoints and trainer.auto_resume=false: "
                              "pass resume=<run_dir> or another hydra.run.dir")
        stored = resuming.stored_config(run_dir, warn=announce)
        changed = resuming.changed_keys(OmegaConf.to_container(stored, resolve=True), OmegaConf.to_container(cfg, resolve=True))
        cfg = resuming.resumed_config(run_dir, stored, cfg, changed)
        if announce:
            print(f"WARNING: {run_dir} already holds checkpoints: resuming it (trainer.auto_resume=false to refuse)", flush=True)
    else:
        validate_config(cfg)
        return cfg, False
    validate_config(cfg)
    return cfg, True
