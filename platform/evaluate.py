"""Entry point of the evaluation (evals/README.md).

    python -m platform.evaluate runs='[RUN_DIR,...]' out=DIR [key=value ...]
        the report (Hydra overrides of conf/evaluate.yaml): report.md, report.html, report.json, PNGs
    python -m platform.evaluate predictability REF.npz [--library LIB] [--out DIR]
        per-step prediction errors and bins of one reference; last line JSON
    python -m platform.evaluate predictability-search [--library LIB] [key=value ...]
        the documented width x depth x lr search of the predictability MLP; last line JSON
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """conf/evaluate.yaml with Hydra overrides (e.g. ``runs=[a,b]``, ``predictability.hidden=256``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3", job_name="evaluate"):
        return hydra_compose(config_name="evaluate", overrides=list(overrides))


def report(overrides: Sequence[str]) -> dict[str, Any]:
    from evals.report import build_report

    cfg = compose(overrides)
    result = build_report(cfg)
    out = Path(cfg.out)
    print(f"report: {out / 'report.html'} ({result['seconds']} s)")
    print(json.dumps({"out": str(out), "horizons": result["horizons"], "fraction_per_bin": result["fraction_per_bin"],
                      "rmse": result["rmse"], "seconds": result["seconds"]}))
    return result


def predictability(argv: Sequence[str]) -> dict[str, Any]:
    """Per-step prediction errors of one reference, written to a CSV; prints a JSON last line."""
    parser = argparse.ArgumentParser(prog="python -m platform.evaluate predictability")
    parser.add_argument("reference", type=Path, help="a clip .npz (e.g. from `python -m platform.motion synth`)")
    parser.add_argument("--library", type=Path, default=None, help="motion library the model is fitted to (default: the default library)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the errors CSV and the plot (default: next to REF)")
    parser.add_argument("--loop", action="store_true", help="treat the reference as looping (default: the clip's flag)")
    parser.add_argument("overrides", nargs="*", help="overrides of conf/evaluate.yaml, e.g. predictability.hidden=256")
    args = parser.parse_intermixed_args(list(argv))
    from evals.predictability_cli import reference_predictability

    cfg = compose(args.overrides)
    out = args.out or args.reference.parent
    result = reference_predictability(args.reference, cfg, library=args.library, out=out, loop=args.loop)
    print(f"{result['steps']} steps, mean error {result['mean_error']:.4f}: " +
          ", ".join(f"{k} {v:.1%}" for k, v in result["fraction_per_bin"].items()))
    print(json.dumps(result))
    return result


def predictability_search(argv: Sequence[str]) -> list[dict[str, Any]]:
    """Fit the search grid of the predictability MLP (cached per point); prints a JSON last line."""
    parser = argparse.ArgumentParser(prog="python -m platform.evaluate predictability-search")
    parser.add_argument("--library", type=Path, default=None, help="motion library (default: the default library)")
    parser.add_argument("overrides", nargs="*", help="overrides of conf/evaluate.yaml, e.g. predictability.max_epochs=50")
    args = parser.parse_intermixed_args(list(argv))
    from evals.predictability_cli import search

    rows = search(compose(args.overrides), library=args.library)
    for r in rows:
        print(f"{r['hidden']} x {r['depth']}, lr {r['lr']}: val RMSE {r['val_rmse']:.4f} ({r['epochs']} epochs, {r['seconds']} s)")
    print(json.dumps(rows))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    if argv and argv[0] == "predictability":
        predictability(argv[1:])
    elif argv and argv[0] == "predictability-search":
        predictability_search(argv[1:])
    else:
        report(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
