"""`python -m platform.bench skills --run RUN_DIR [--trials 100] [--seed S]`: kick and jump success.

Runs ``--trials`` episodes (one env each, in one batch) of the run's deterministic policy on each
skill's scenario (conf/evaluate.yaml ``skills.scenarios``: ``stand:1,kick,stand:1``,
``stand:1,jump,stand:1``), randomization ``paper``, and scores them with evals/skills.py against the
thresholds of conf/evaluate.yaml ``skills`` (overridable: ``skills.kick_pitch_deg=30``). Evaluates
the skills the run trained on (trainer.skill_weights; empty = every skill), or those of
``--skills``; a skill the run did not train is an error. Writes RUN_DIR/bench_skills.json (whole:
temp file + rename) and RUN_DIR/bench_skills.png (each skill's measured quantities over time:
median and 10-90 % band of the trials, the reference, the threshold); the last line printed is
the same JSON object. ``--which N`` (an earlier checkpoint) writes RUN_DIR/bench_skills_it<N>.json
and .png instead, so the last checkpoint's figures are never overwritten; a seed other than 0 and
``--weights live|ema|swa`` add ``_seed<S>`` and ``_<weights>`` to the names. ``--replay-baseline`` adds the
same trials with action 0 as ``replay_<figure>`` (residual action mode: the reference replayed through the PD loop). ``--weights`` (default
auto) picks the checkpoint's tail average of the weights where it holds one (trainer.swa_start), else
its moving average where the run kept one (trainer.ema_decay > 0), else its live weights.

``--videos`` also writes, per skill, an MP4 of its first successful and of its first failed trial (the
recorded states replayed on the nominal model, the reference beside them), named after the JSON:
RUN_DIR/bench_skills_kick_trial3_fail.mp4.

``--every N --select`` also picks a checkpoint by validation: among those of the second half of
training, the highest lowest skill success rate (ties to the later); where a checkpoint holds the tail
average (trainer.swa_start), both it and the checkpoint's moving average are candidates. Written to
RUN_DIR/best_checkpoint.json; ``--which best`` (and ``load_run(run, "best")``) then loads it. Select
on one seed and report on others (``--seed``), so that the figures are not those the choice saw.

``--every N`` scores every stored checkpoint whose iteration is a multiple of N, and the last one,
and writes RUN_DIR/bench_skills_curve.json (one row per checkpoint: iteration, frames, each skill's
successes and medians) and RUN_DIR/bench_skills_curve.png (success rate against training frames,
the required rate as a line): how a skill was learned, and whether it held.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from envs.config import randomization_preset
from evals.rollout import TrackingLog
from platform.bench.learn import zero_action
from platform.evaluate import compose
from platform.learning.checkpoint import CKPT_RE, WEIGHTS, best_choice, list_checkpoints
from platform.learning.closed_loop import PolicyRun, track_reference
from platform.report import EvaluateConfig, load_motion_library
from evals.scenarios import skill_reference
from evals.skills import (
    SKILLS,
    Series,
    SkillCriteria,
    SkillTrials,
    forward_series,
    kicking_foot,
    render_trials,
    skill_start_step,
    skill_trials,
    summarize,
    thresholds,
)
from platform.files import written_whole
from platform.cli import OneLineArgumentParser


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = OneLineArgumentParser(prog="python -m platform.bench skills", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a training run folder (holds checkpoints/)")
    p.add_argument("--trials", type=int, default=100, help="episodes per skill (default 100)")
    p.add_argument("--seed", type=int, default=0, help="env seed: randomization draws, noise, pushes")
    p.add_argument("--which", default="last", help="checkpoint: 'last', 'best' (see --select) or an iteration number")
    p.add_argument("--weights", default="auto", choices=WEIGHTS,
                   help="the checkpoint's weights: its tail average, else its moving average, where it holds one (auto), or one of them")
    p.add_argument("--every", type=int, default=0,
                   help="score every stored checkpoint at a multiple of this many iterations, and the last (a curve)")
    p.add_argument("--select", action="store_true",
                   help="with --every: write RUN/best_checkpoint.json, the checkpoint of the second half of training "
                        "with the highest lowest skill success (ties: the later); load it as which='best'")
    p.add_argument("--skills", default=None, help="comma-separated subset of kick,jump (default: those the run trained)")
    p.add_argument("--randomization", default="paper", help="conf/randomization preset (default paper)")
    p.add_argument("--randomization-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one entry of the preset (repeatable), e.g. friction=[0.4,0.5] or push.enabled=false: "
                        "which randomization a skill is sensitive to")
    p.add_argument("--replay-baseline", action="store_true",
                   help="also the same trials with action 0 (residual mode: the reference replayed through the PD loop), "
                        "as replay_<figure>: what the policy adds to the reference")
    p.add_argument("--videos", action="store_true",
                   help="also an MP4 per skill of its first successful and its first failed trial (their recorded states "
                        "replayed on the nominal model, left; the reference, right): RUN/<name>_<skill>_trial<k>_<success|fail>.mp4")
    p.add_argument("--video-size", default="640x480", metavar="WxH",
                   help="pixels of each half of a --videos frame (default 640x480; software rendering: smaller is faster)")
    p.add_argument("--library", type=Path, default=None, help="motion library folder (default: the run's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("overrides", nargs="*", help="overrides of conf/evaluate.yaml, e.g. skills.kick_pitch_deg=30")
    args = p.parse_intermixed_args(list(argv))
    if args.trials < 1:
        p.error(f"--trials must be >= 1, got {args.trials}")
    if args.every < 0 or (args.every and args.which != "last"):
        p.error(f"--every takes a positive number of iterations and no --which, got --every {args.every} --which {args.which}")
    if args.select and not args.every:
        p.error("--select picks among the checkpoints --every scores: give --every N")
    if args.videos and args.every:
        p.error("--videos renders one checkpoint's trials: give --which, not --every")
    try:
        args.video_size = tuple(int(v) for v in args.video_size.lower().split("x"))
        if len(args.video_size) != 2 or min(args.video_size) < 16:
            raise ValueError
    except ValueError:
        p.error(f"--video-size takes WIDTHxHEIGHT of at least 16x16 pixels, e.g. 640x480, got {args.video_size!r}")
    return args


def chosen_skills(run: Any, requested: str | None) -> list[str]:
    """The skills to evaluate: ``requested`` (each must be known and trained) or the trained ones."""
    weights = dict((run.loaded.cfg.get("trainer") or {}).get("skill_weights") or {})
    if requested is None:
        skills = [s for s in SKILLS if run.trained_on(s)]
        if not skills:
            raise SystemExit(f"bench skills: run {run.path} did not train kick or jump "
                             f"(trainer.skill_weights = {weights}); train e.g. +exp=multi_skill, +exp=kick or +exp=jump")
        return skills
    skills = [s.strip() for s in requested.split(",") if s.strip()]
    unknown = sorted(set(skills) - set(SKILLS))
    if unknown or not skills:
        raise SystemExit(f"bench skills: --skills {requested!r}: unknown {unknown or 'empty'}; allowed: {','.join(SKILLS)}")
    untrained = [s for s in skills if not run.trained_on(s)]
    if untrained:
        raise SystemExit(f"bench skills: run {run.path} did not train {untrained} (trainer.skill_weights = {weights})")
    return skills


def run_skill(run: Any, skill: str, reference: Any, criteria: SkillCriteria, *, trials: int, seed: int,
              randomization: str, progress: bool) -> tuple[SkillTrials, TrackingLog]:
    """``trials`` episodes of the run's policy on the skill's scenario: the scored trials and the log."""
    log = track_reference(run, reference, num_envs=trials, seed=seed, randomization=randomization, progress=progress)
    return skill_trials(skill, log, reference, criteria), log


def replay_run(run: Any) -> Any:
    """``run`` with action 0 as its actor: in residual action mode, the reference replayed through the PD loop
    (the replay baseline of ``bench learn --replay-baseline``)."""
    if run.loaded.cfg.task.action_mode != "residual":
        raise SystemExit(f"bench skills: --replay-baseline needs task.action_mode=residual (run {run.path}: "
                         f"{run.loaded.cfg.task.action_mode})")
    return dataclasses.replace(run, loaded=dataclasses.replace(run.loaded, actor=zero_action))


def skill_curves(skill: str, series: Series, reference: Any) -> dict[str, np.ndarray]:
    """(B, T) curves per plotted quantity (NaN after each episode's end): kick pitch (deg) and
    kicking-foot height (m); jump forward displacement (m) and trunk height (m)."""
    if skill == "kick":
        masked = np.where(series.alive, np.degrees(series.pitch_rad), np.nan)
        foot = np.where(series.alive, series.foot_height[..., kicking_foot(reference)], np.nan)
        return {"trunk pitch (deg)": masked, "kicking foot height (m)": foot}
    takeoff = skill_start_step(reference, skill)
    return {"forward from take-off (m)": forward_series(series.trunk_pos, series.trunk_quat, series.alive, takeoff),
            "trunk height (m)": np.where(series.alive, series.trunk_pos[..., 2], np.nan)}


THRESHOLD_OF = {"trunk pitch (deg)": "kick_pitch_deg", "kicking foot height (m)": "kick_foot_height_m",
                "forward from take-off (m)": "jump_forward_m"}


def plot_skills(logs: dict[str, tuple[TrackingLog, Any]], criteria: SkillCriteria, path: Path) -> Path:
    """One row per skill: its curves over time, median and 10-90 % band of the trials, the reference
    (dashed) and the success threshold (dotted); written whole to ``path``."""
    from evals.figures import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(logs), 2, figsize=(11, 3.2 * len(logs)), squeeze=False)
    for row, (skill, (log, reference)) in zip(axes, logs.items()):
        got, ref = skill_curves(skill, Series.of_log(log), reference), skill_curves(skill, Series.of_reference(reference), reference)
        for ax, name in zip(row, got):
            t = np.arange(got[name].shape[1]) * log.dt
            with warnings.catch_warnings():  # steps after every episode ended are all NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                lo, mid, hi = np.nanpercentile(got[name], [10, 50, 90], axis=0)
            ax.fill_between(t, lo, hi, alpha=0.3, label=f"10-90 % of {log.num_envs} trials")
            ax.plot(t, mid, label="median")
            ax.plot(np.arange(ref[name].shape[1]) * log.dt, ref[name][0], "k--", label="reference")
            if name in THRESHOLD_OF:
                ax.axhline(getattr(criteria, THRESHOLD_OF[name]), color="r", ls=":", label="threshold")
            ax.set(title=f"{skill}: {name}", xlabel="time (s)")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write ``path`` whole (temp file in the same folder, then rename), with the umask's permissions."""
    with written_whole(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=1))


def _line(summary: dict[str, Any], skill: str) -> str:
    measures = [k[len(skill) + 1 : -len("_median")] for k in summary if k.startswith(skill) and k.endswith("_median")]
    parts = [f"{m} median {summary[f'{skill}_{m}_median']:.3f} (p10 {summary[f'{skill}_{m}_p10']:.3f}, "
             f"reference {summary[f'{skill}_ref_{m}']:.3f})" for m in measures]
    verdict = "PASS" if summary[f"{skill}_pass"] else "fail"
    when = summary.get(f"{skill}_fall_after_s", float("nan"))
    when = f" (median {when:.2f} s after the {skill} began)" if when == when else ""
    return (f"{skill}: {summary[f'{skill}_success']}/{summary[f'{skill}_trials']} successes ({verdict}), "
            f"fall rate {summary[f'{skill}_fall_rate']:.2f}{when}; " + "; ".join(parts))


def score_checkpoint(args: argparse.Namespace, cfg: Any, criteria: SkillCriteria, which: str, lib: Any = None,
                     plot: Path | None = None) -> tuple[dict[str, Any], Any]:
    """Every chosen skill of checkpoint ``which`` of args.run: (the result dict, the motion library)."""
    run = PolicyRun.load(args.run, which, weights=args.weights)
    skills = chosen_skills(run, args.skills)
    if lib is None:
        lib = load_motion_library(EvaluateConfig(library=str(args.library) if args.library else None,
                                                 progress=not args.no_progress), [run])
    result: dict[str, Any] = {"run": str(args.run), "frames": run.loaded.frames, "iteration": run.loaded.iteration,
                              "weights": run.loaded.weights, "trials": args.trials, "seed": args.seed, "randomization": args.randomization,
                              **({"randomization_set": list(args.randomization_set)} if args.randomization_set else {}),
                              **thresholds(criteria)}
    randomization = randomization_preset(args.randomization, args.randomization_set)
    logs = {}
    for skill in skills:
        reference = skill_reference(lib, skill, criteria, int(cfg.get("scenario_seed", 0)), cfg.get("scenario_dir"))
        trials, log = run_skill(run, skill, reference, criteria, trials=args.trials, seed=args.seed,
                                randomization=randomization, progress=not args.no_progress)
        logs[skill] = (log, reference)
        summary = summarize(trials, criteria)
        print(f"[iteration {run.loaded.iteration}] " + _line(summary, skill), flush=True)
        result.update(summary)
        if plot is not None and getattr(args, "videos", False):
            width, height = args.video_size
            for path in render_trials(log, trials, reference, plot.with_name(f"{plot.stem}_{skill}"), progress=not args.no_progress,
                                      width=width, height=height):
                print(f"video: {path}", flush=True)
        if getattr(args, "replay_baseline", False):
            replay, _ = run_skill(replay_run(run), skill, reference, criteria, trials=args.trials, seed=args.seed,
                                  randomization=randomization, progress=not args.no_progress)
            replayed = summarize(replay, criteria)
            print("[replay, action 0] " + _line(replayed, skill), flush=True)
            result.update({f"replay_{k}": v for k, v in replayed.items() if "_ref_" not in k})
    if plot is not None:
        plot_skills(logs, criteria, plot)
    return result, lib


def curve_iterations(iterations: Sequence[int], every: int) -> list[int]:
    """The checkpoints ``--every`` scores: multiples of ``every`` among ``iterations``, and the last."""
    chosen = [i for i in iterations if i % every == 0]
    return chosen + [iterations[-1]] if iterations and iterations[-1] not in chosen else chosen


def plot_curve(rows: list[dict[str, Any]], required_rate: float, path: Path) -> Path:
    """Success rate of each skill against training frames (rows: one per checkpoint), written whole."""
    from evals.figures import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    frames = np.array([r["frames"] for r in rows], dtype=float) / 1e6
    for skill in SKILLS:
        if f"{skill}_success_rate" in rows[0]:
            line, = ax.plot(frames, [r[f"{skill}_success_rate"] for r in rows], "o-", label=skill)
            if f"replay_{skill}_success_rate" in rows[0]:  # --replay-baseline: action 0, the same at every checkpoint
                ax.axhline(rows[0][f"replay_{skill}_success_rate"], color=line.get_color(), ls=":", lw=1.5,
                           label=f"{skill}, replay (action 0)")
    ax.axhline(required_rate, color="k", ls="--", lw=1, label=f"required {required_rate:.2f}")
    ax.set(xlabel="training frames (M)", ylabel="success rate", ylim=(-0.03, 1.03),
           title=f"{Path(rows[0]['run']).name}: {rows[0]['trials']} trials per checkpoint, seed {rows[0]['seed']}")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    return save_figure(fig, path)


def select_best(rows: list[dict[str, Any]], alternatives: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    """The validation rule of ``--select``: among the rows (one per checkpoint) of the second half of training
    (frames >= half the last row's) and the ``alternatives`` there (the same checkpoints under other weights:
    their moving average where the rows scored the tail average), the one whose lowest skill success rate is
    highest; ties go to the later checkpoint, then to the row's weights over an alternative's."""
    skills = sorted(k[: -len("_success_rate")] for k in rows[0] if k.endswith("_success_rate") and not k.startswith("replay_"))
    eligible = [r for r in [*rows, *alternatives] if r["frames"] >= rows[-1]["frames"] / 2]
    best = max(eligible, key=lambda r: (min(r[f"{s}_success_rate"] for s in skills), r["iteration"]))
    return {"iteration": best["iteration"], "frames": best["frames"], "weights": best.get("weights", "live"),
            "rule": "second half of training, highest lowest skill success rate, ties to the later",
            "seed": best["seed"], "trials": best["trials"], "candidates": len(eligible),
            **{f"{s}_success": best[f"{s}_success"] for s in skills}}


def output_suffix(args: argparse.Namespace) -> str:
    """What the file names add for a non-default seed, weights, skills or randomization, so that no figure
    overwrites another: '' (seed 0, auto, every skill, paper), '_seed1', '_live', '_seed1_ema', '_jump',
    '_none', '_paper-3f9a1c' (a hash of the --randomization-set changes), ..."""
    suffix = (f"_seed{args.seed}" if args.seed != 0 else "") + (f"_{args.weights}" if args.weights != "auto" else "")
    if args.skills:
        suffix += "_" + "-".join(s.strip() for s in args.skills.split(",") if s.strip())
    if args.randomization != "paper" or args.randomization_set:
        suffix += f"_{args.randomization}"
        if args.randomization_set:
            suffix += "-" + hashlib.sha1("\n".join(args.randomization_set).encode()).hexdigest()[:6]
    return suffix


def main(argv: Sequence[str]) -> dict[str, Any]:
    args = _parse(argv)
    start = time.perf_counter()
    cfg = compose(args.overrides)
    criteria = SkillCriteria.from_mapping(cfg.get("skills"))
    run_dir = Path(args.run)
    if args.every:
        iterations = [int(CKPT_RE.search(p.name).group(1)) for p in list_checkpoints(run_dir)]
        if not iterations:
            raise FileNotFoundError(f"--run {run_dir}: no checkpoints under {run_dir / 'checkpoints'}")
        rows, alternatives, lib = [], [], None
        as_ema = argparse.Namespace(**{**vars(args), "weights": "ema", "replay_baseline": False})
        once = argparse.Namespace(**{**vars(args), "replay_baseline": False})  # the replay does not change: scored once
        for i in curve_iterations(iterations, args.every):
            row, lib = score_checkpoint(args if not rows else once, cfg, criteria, str(i), lib)
            rows.append(row)
            if args.select and args.weights == "auto" and row["weights"] == "swa":
                # a tail average lags a skill learned late in it: its moving average is a candidate too
                alternative, lib = score_checkpoint(as_ema, cfg, criteria, str(i), lib)
                alternatives.append(alternative)
        stem = f"bench_skills_curve{output_suffix(args)}"
        _write_json(run_dir / f"{stem}.json", {"rows": rows, "alternatives": alternatives,
                                               "seconds": round(time.perf_counter() - start, 1)})
        plot_curve(rows, criteria.required_rate, run_dir / f"{stem}.png")
        if args.select:
            best = select_best(rows, alternatives)
            _write_json(run_dir / "best_checkpoint.json", best)
            print(f"selected: iteration {best['iteration']} ({best['frames']} frames, {best['weights']} weights), "
                  f"written to {run_dir / 'best_checkpoint.json'}")
        result = rows[-1]
        print(json.dumps({"checkpoints": len(rows), **{k: [r[k] for r in rows] for k in rows[0]
                                                        if k == "iteration" or (k.endswith("_success") and not k.startswith("replay_"))}}))
        return result
    stem = {"last": "bench_skills", "best": "bench_skills_best"}.get(args.which, f"bench_skills_it{args.which}")
    stem += output_suffix(args)
    if args.which == "best":
        if best_choice(run_dir).get("seed") == args.seed:
            print(f"WARNING: seed {args.seed} is the seed the best checkpoint was selected on: "
                  "these figures are not independent of the choice (use another --seed)", flush=True)
    result, _ = score_checkpoint(args, cfg, criteria, args.which, plot=run_dir / f"{stem}.png")
    result["seconds"] = round(time.perf_counter() - start, 1)
    _write_json(run_dir / f"{stem}.json", result)
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}))
    return result
