"""Entry point of the evaluation (evals/README.md).

    python -m platform.evaluate runs='[RUN_DIR,...]' out=DIR [key=value ...]
        the report (Hydra overrides of conf/evaluate.yaml): report.md, report.html, report.json, PNGs
    python -m platform.evaluate predictability REF.npz [--library LIB] [--out DIR]
        per-step prediction errors and bins of one reference; last line JSON
    python -m platform.evaluate predictability-search [--library LIB] [key=value ...]
        the documented width x depth x lr search of the predictability MLP; last line JSON
    python -m platform.evaluate average RUN_DIR --from ITER [--to ITER] --out DIR
        a run folder whose checkpoint is the uniform average of RUN_DIR's checkpoints ITER..ITER (their
        moving averages): trainer.swa_start's tail average, after the fact; last line JSON
    python -m platform.evaluate curve RUN_DIR
        RUN_DIR/learning_curve.png from its metrics.jsonl (a run still training too): training and evaluation
        figures, per-skill curves, the trials from stand (platform/learning/curves.py)
    python -m platform.evaluate speed --runs LABEL RUN_DIR [RUN_DIR ...] [--runs LABEL ...] --out PNG [--x frames]
        the learning speed of recipes: skill trials and evaluation figures against wall minutes (or env frames), a
        colour per recipe

Bad input (an unknown key or option, a value out of range, a run folder that does not exist) prints one line and
exits 1 (platform.cli; PLATFORM_TRACEBACK=1 shows the traceback).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Sequence

from omegaconf import DictConfig

from platform.cli import OneLineArgumentParser
from platform.paths import CONFIG_DIR as CONF


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """conf/evaluate.yaml with Hydra overrides (e.g. ``runs=[a,b]``, ``predictability.hidden=256``), checked
    (:func:`check_report_config`)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3", job_name="evaluate"):
        cfg = hydra_compose(config_name="evaluate", overrides=list(overrides))
    check_report_config(cfg)
    return cfg


def check_report_config(cfg: DictConfig) -> None:
    """Mandatory values given, every number finite, the run folders there, the counts >= 1 (ConfigError naming the key)."""
    from platform.learning.config import ConfigError, check_finite, check_mandatory

    check_mandatory(cfg)
    check_finite(cfg)
    for i, run in enumerate(cfg.get("runs") or ()):
        if not Path(str(run)).is_dir():
            raise ConfigError(f"runs[{i}]={run}: no such run folder")
    if not int(cfg.get("num_envs", 1)) >= 1:
        raise ConfigError(f"num_envs={cfg.num_envs} must be >= 1 (parallel episodes per policy, scenario and seed)")


def report(overrides: Sequence[str]) -> dict[str, Any]:
    from platform.report import build_report

    cfg = compose(overrides)
    result = build_report(cfg)
    out = Path(cfg.out)
    print(f"report: {out / 'report.html'} ({result['seconds']} s)")
    print(json.dumps({"out": str(out), "horizons": result["horizons"], "fraction_per_bin": result["fraction_per_bin"],
                      "rmse": result["rmse"], "seconds": result["seconds"]}))
    return result


def predictability(argv: Sequence[str]) -> dict[str, Any]:
    """Per-step prediction errors of one reference, written to a CSV; prints a JSON last line."""
    parser = OneLineArgumentParser(prog="python -m platform.evaluate predictability")
    parser.add_argument("reference", type=Path, help="a clip .npz (e.g. from `python -m platform.motion synth`)")
    parser.add_argument("--library", type=Path, default=None, help="motion library the model is fitted to (default: the default library)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the errors CSV and the plot (default: next to REF)")
    parser.add_argument("--loop", action="store_true", help="treat the reference as looping (default: the clip's flag)")
    parser.add_argument("overrides", nargs="*", help="overrides of conf/evaluate.yaml, e.g. predictability.hidden=256")
    args = parser.parse_intermixed_args(list(argv))
    from platform.predictability_report import reference_predictability

    cfg = compose(args.overrides)
    out = args.out or args.reference.parent
    result = reference_predictability(args.reference, cfg, library=args.library, out=out, loop=args.loop)
    print(f"{result['steps']} steps, mean error {result['mean_error']:.4f}: " +
          ", ".join(f"{k} {v:.1%}" for k, v in result["fraction_per_bin"].items()))
    print(json.dumps(result))
    return result


def predictability_search(argv: Sequence[str]) -> list[dict[str, Any]]:
    """Fit the search grid of the predictability MLP (cached per point); prints a JSON last line."""
    parser = OneLineArgumentParser(prog="python -m platform.evaluate predictability-search")
    parser.add_argument("--library", type=Path, default=None, help="motion library (default: the default library)")
    parser.add_argument("overrides", nargs="*", help="overrides of conf/evaluate.yaml, e.g. predictability.max_epochs=50")
    args = parser.parse_intermixed_args(list(argv))
    from platform.predictability_report import search

    rows = search(compose(args.overrides), library=args.library)
    for r in rows:
        print(f"{r['hidden']} x {r['depth']}, lr {r['lr']}: val RMSE {r['val_rmse']:.4f} ({r['epochs']} epochs, {r['seconds']} s)")
    print(json.dumps(rows))
    return rows


def average(argv: Sequence[str]) -> dict[str, Any]:
    """The tail average of a run's stored checkpoints, as a new run folder; prints a JSON last line."""
    parser = OneLineArgumentParser(prog="python -m platform.evaluate average")
    parser.add_argument("run", type=Path, help="a training run folder whose checkpoints were kept (trainer.keep_checkpoints)")
    parser.add_argument("--from", dest="first", type=int, required=True, help="first iteration averaged")
    parser.add_argument("--to", dest="last", type=int, default=None, help="last iteration averaged (default: the newest)")
    parser.add_argument("--out", type=Path, required=True, help="a new folder for the averaged run")
    parser.add_argument("--weights", default="auto", choices=("auto", "ema", "live"),
                        help="which weights of each checkpoint: its moving average where it holds one (auto), or one of them")
    args = parser.parse_args(list(argv))
    from platform.learning.checkpoint import average_checkpoints, load_checkpoint

    path = average_checkpoints(args.run, args.first, args.out, args.last, args.weights)
    info = load_checkpoint(args.out)[0]["swa_from"]
    its = info["iterations"]
    result = {"out": str(args.out), "checkpoint": path.name, "averaged": len(its), "first": its[0], "last": its[-1],
              "weights": info["weights"]}
    print(f"{path}: the mean of {len(its)} checkpoints ({info['weights']}), iterations {its[0]} .. {its[-1]}; "
          f"evaluate it with python -m platform.bench skills --run {args.out}")
    print(json.dumps(result))
    return result


def curve(argv: Sequence[str]) -> Path:
    """Draw a run's learning curve; prints its path."""
    parser = OneLineArgumentParser(prog="python -m platform.evaluate curve")
    parser.add_argument("run", type=Path, help="a training run folder (holds metrics.jsonl)")
    args = parser.parse_args(list(argv))
    if not (args.run / "metrics.jsonl").is_file():
        sys.exit(f"python -m platform.evaluate curve: {args.run} has no metrics.jsonl (not a training run folder, or no iteration yet)")
    from platform.learning.curves import plot_curve

    path = plot_curve(args.run)
    print(path)
    return path


def speed(argv: Sequence[str]) -> Path:
    """Draw the learning speed of recipes (platform.learning.curves.plot_speed); prints its path."""
    parser = OneLineArgumentParser(prog="python -m platform.evaluate speed")
    parser.add_argument("--runs", nargs="+", action="append", required=True, metavar=("LABEL", "RUN"),
                        help="a recipe's label and its run folders; give --runs once per recipe")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--x", default="minutes", choices=("minutes", "frames"),
                        help="the x axis: wall minutes (default) or env frames (runs timed on differently loaded machines)")
    args = parser.parse_args(list(argv))
    groups: dict[str, list[Path]] = {}
    for label, *runs in args.runs:
        if not runs:
            parser.error(f"--runs {label}: give the recipe's run folders after its label")
        for run in map(Path, runs):
            if not (run / "metrics.jsonl").is_file():
                parser.error(f"--runs {label}: {run} has no metrics.jsonl (not a training run folder)")
        groups[label] = [Path(r) for r in runs]
    from platform.learning.curves import plot_speed

    path = plot_speed(groups, args.out, args.x)
    print(path)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    from platform.cli import bad_input_as_one_line, config_errors
    from platform.learning.checkpoint import CheckpointError

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    with bad_input_as_one_line("python -m platform.evaluate", (ValueError, FileNotFoundError, CheckpointError, *config_errors())):
        _dispatch(argv)
    return 0


def _dispatch(argv: list[str]) -> None:
    if argv and argv[0] == "predictability":
        predictability(argv[1:])
    elif argv and argv[0] == "predictability-search":
        predictability_search(argv[1:])
    elif argv and argv[0] == "average":
        average(argv[1:])
    elif argv and argv[0] == "curve":
        curve(argv[1:])
    elif argv and argv[0] == "speed":
        speed(argv[1:])
    else:
        report(argv)


if __name__ == "__main__":
    sys.exit(main())
