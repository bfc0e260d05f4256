"""`python -m platform.bench learn --exp locomotion --minutes M`: train, then measure tracking.

Trains with the preset's defaults for M minutes of training wall time (trainer.max_minutes: the
std and lr schedules run over that budget), then evaluates --episodes episodes of 10 s (1000
policy steps) from reference state initialization on the training clips, deterministic policy,
the training randomization, with evals.rollout.run_tracking + evals.metrics.tracking_metrics.
``--protocol continue`` (the default): a clip that ends in a state (a transition A->B, 2-4 s) runs on
into that state's loop as the state machine would play it (platform.motion.state_machine.
continued_clip), the RSI start still on the clip's own frames, so an episode lasts the 10 s unless the
robot falls or drifts; ``--protocol clip-end`` ends the episode at the clip's last frame instead
(mean episode ~2.1 s: the figures of runs before 2026-12-15 06:50 UTC).
Writes <run_dir>/learning_curve.png and <run_dir>/bench_learn.json; the last line printed is a
JSON object with frames, fall_rate, velocity_rmse_mps, joint_rmse_rad, posture_rmse_rad,
mean_reward. ``--eval-only RUN_DIR`` skips training and evaluates an existing run; its overrides change what the
evaluation may change (EVALUATION: the robot model and gains, randomization, episode ends, threads, e.g.
``robot.mjcf=OTHER.xml``) and refuse the rest by name (the trained policy, its task and training stay the run's); a
path that does not exist is an error naming it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from envs.config import parse_env_settings
from evals.metrics import tracking_metrics
from evals.rollout import run_tracking
from platform import go1
from platform import keys
from platform.learning.checkpoint import WEIGHTS, LoadedRun, load_run, make_policy_env
from platform.learning.config import check_whole_config
from platform.learning.resume import apply_changes, override_keys
from platform.learning.sampler import load_training_clips, skill_weighted_clips
from platform.learning.curves import plot_curve
from platform.learning.trainer import train
from platform.files import written_whole
from platform.cli import OneLineArgumentParser
from platform.motion.state_machine import continued_transitions
from platform.paths import REPO

PROTOCOLS = ("continue", "clip-end")
#: what an --eval-only override may change: the world the trained policy is evaluated in, not the policy
EVALUATION = ("robot", "randomization", "task.termination", "env.threads", "env.torch_threads")


def _parse(argv: list[str]) -> argparse.Namespace:
    p = OneLineArgumentParser(prog="python -m platform.bench learn", description=__doc__)
    p.add_argument("--exp", default="locomotion", help="conf/exp preset (default: locomotion)")
    p.add_argument("--minutes", type=float, default=30.0, help="training wall-time budget")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes (one env each)")
    p.add_argument("--seconds", type=float, default=10.0, help="evaluation episode length")
    p.add_argument("--run-dir", type=Path, default=None, help="where the run goes (default runs/bench_learn/<time>)")
    p.add_argument("--eval-only", type=Path, default=None, help="evaluate this existing run instead of training")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--which", default="last",
                   help="with --eval-only: the checkpoint, 'last', 'best' (bench skills --select) or an iteration number")
    p.add_argument("--weights", default="auto", choices=WEIGHTS,
                   help="the checkpoint's weights: its tail average, else its moving average, where it holds one (auto), or one of them")
    p.add_argument("--replay-baseline", action="store_true",
                   help="also evaluate the zero residual (the reference replayed through the PD loop), same episodes")
    p.add_argument("--eval-skill", default=None,
                   help="evaluate on this skill's training clips only (e.g. locomotion for a multi_skill run)")
    p.add_argument("--library", type=Path, default=None,
                   help="with --eval-only: the motion library to evaluate on (default: the run's; give it for runs "
                        "started before 2026-12-15 06:00 UTC, which did not pin theirs)")
    p.add_argument("--protocol", default="continue", choices=PROTOCOLS,
                   help="continue: a transition runs on into its end state's loop for the whole episode (default); "
                        "clip-end: the episode ends at the clip's last frame")
    p.add_argument("overrides", nargs="*", help="extra Hydra overrides for training; with --eval-only, changes of the run's "
                                                "config for the evaluation (robot.*, randomization.*, task.termination.*, env.threads)")
    return p.parse_args(argv)


def _compose(overrides: list[str]):  # noqa: ANN202 (DictConfig)
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=overrides)


def _train(args: argparse.Namespace) -> Path:
    run_dir = args.run_dir or REPO / "runs" / "bench_learn" / time.strftime("%Y-%m-%d_%H-%M-%S")
    overrides = [f"+exp={args.exp}", f"trainer.max_minutes={args.minutes}", "trainer.total_frames=1000000000000",
                 f"seed={args.seed}", "logger=none", "trainer.eval_every=50", *args.overrides]
    return train(_compose(overrides), run_dir=run_dir)


def with_overrides(run: LoadedRun, overrides: list[str]) -> LoadedRun:
    """The run with ``overrides`` (Hydra's syntax, as on the training command line) applied to its config where an
    evaluation may change them (EVALUATION), checked (a path that does not exist is an error naming it); a
    ConfigError names any other key."""
    if not overrides:
        return run
    cfg = apply_changes(run.cfg, _compose(overrides), override_keys(overrides), EVALUATION, f"--eval-only {run.path.parents[1]}")
    check_whole_config(cfg)
    parse_env_settings(cfg)
    run.cfg = cfg
    return run


METRICS = ("fall_rate", "velocity_rmse_mps", "joint_rmse_rad", "posture_rmse_rad", "mean_reward")
# printed beside them: the velocity error's slow part (0.3 s average: evals/metrics.py), its sign and the yaw rate
DIAGNOSTICS = ("velocity_drift_rmse_mps", "forward_velocity_bias_mps", "slow_forward_velocity_bias_mps", "yaw_rate_rmse_radps")


def zero_action(td):  # noqa: ANN001, ANN202
    """The replay baseline's actor: action 0 (residual mode: q_des = the reference's next joints)."""
    td.set(keys.ACTION, torch.zeros(*td.batch_size, go1.NUM_JOINTS))
    return td


def evaluate(run_dir: Path, episodes: int, seconds: float, seed: int, skill: str | None = None,
             replay_baseline: bool = False, which: str = "last", weights: str = "auto",
             protocol: str = "continue", library: Path | None = None, overrides: list[str] | None = None) -> dict[str, float]:
    """Tracking metrics of the run's checkpoint ``which`` (its ``weights``, see load_run): ``episodes`` RSI
    episodes on its training clips (only those of ``skill`` when given: the locomotion figures of a
    multi-skill run). With ``replay_baseline`` the same episodes (same seed) again with action 0, as ``replay_<metric>``:
    in residual action mode that is the reference replayed through the PD loop, the bar a policy
    has to beat. ``protocol``: module docstring; ``library``: a motion library folder instead of the run's;
    ``overrides``: changes of the run's config (:func:`with_overrides`)."""
    run = with_overrides(load_run(run_dir, which, weights), list(overrides or ()))
    torch.set_num_threads(int(run.cfg.trainer.torch_threads or 1))  # see README: threads
    skill_weights = {skill: 1.0} if skill else run.cfg.trainer.skill_weights
    if library is not None:
        run.cfg.motion.library = str(library)
    clips, clip_weights = skill_weighted_clips(load_training_clips(run.cfg), skill_weights)
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol={protocol!r}: use one of {PROTOCOLS}")
    steps = int(round(seconds * 100))
    if protocol == "continue":
        clips = continued_transitions(list(clips), steps + 1)
    env = make_policy_env(run, clips, num_envs=episodes, seed=seed + 12345, init="random", clip_weights=clip_weights)
    log = run_tracking(env, run.actor, steps, progress=True)
    metrics = tracking_metrics(log)
    extra: dict[str, float] = {}
    if replay_baseline:
        if run.cfg.task.action_mode != "residual":
            raise ValueError(f"--replay-baseline needs task.action_mode=residual (this run: {run.cfg.task.action_mode})")
        env = make_policy_env(run, clips, num_envs=episodes, seed=seed + 12345, init="random", clip_weights=clip_weights)
        base = tracking_metrics(run_tracking(env, zero_action, steps, progress=True))
        extra = {f"replay_{k}": base[k] for k in (*METRICS, *DIAGNOSTICS)}
    return {"frames": run.frames, **{k: metrics[k] for k in METRICS},
            **{k: metrics[k] for k in DIAGNOSTICS}, "mean_episode_s": metrics["mean_episode_s"],
            "episodes": metrics["episodes"], "iteration": run.iteration, "weights": run.weights, "eval_skill": skill or "training clips", "protocol": protocol, **extra}


def main(argv: list[str]) -> None:
    args = _parse(argv)
    run_dir = args.eval_only if args.eval_only is not None else _train(args)
    if args.eval_only is None and (args.which != "last" or args.weights != "auto"):
        raise SystemExit("--which and --weights choose what --eval-only evaluates; a training run is evaluated at its end")
    result = evaluate(Path(run_dir), args.episodes, args.seconds, args.seed, args.eval_skill, args.replay_baseline,
                      args.which, args.weights, args.protocol, args.library, args.overrides if args.eval_only else None)
    plot_curve(Path(run_dir))
    name = "bench_learn" + (f"_{args.eval_skill}" if args.eval_skill else "")
    name += {"last": "", "best": "_best"}.get(args.which, f"_it{args.which}") + (f"_{args.weights}" if args.weights != "auto" else "")
    name += "_clip-end" if args.protocol == "clip-end" else ""
    name += ".json"
    with written_whole(Path(run_dir) / name) as tmp:
        tmp.write_text(json.dumps(result, indent=1))
    print(f"run: {run_dir}", flush=True)
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}))
