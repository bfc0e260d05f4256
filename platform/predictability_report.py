"""`python -m platform.evaluate predictability REF.npz`: the predictability of one reference alone."""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from evals import figures
from evals.horizon_study import reference_fractions
from evals.metrics import assign_bins
from evals.predictability import PredictabilityConfig, load_or_fit, per_step_error
from platform.report import EvaluateConfig, _write_text, fig7_instants, library_sequences, load_motion_library
from platform.motion.clip import derive, load


def errors_csv(errors: np.ndarray, bins: np.ndarray, names: list[str], dt: float) -> str:
    """CSV text: step, time_s, error, bin (name, or 'beyond' / 'none')."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["step", "time_s", "error", "bin"])
    labels = names + ["beyond"]
    for t, (e, b) in enumerate(zip(errors, bins)):
        w.writerow([t, f"{t * dt:.2f}", f"{e:.6f}", labels[b] if b >= 0 else "none"])
    return buf.getvalue()


def transition_frames(reference: Path) -> np.ndarray | None:
    """(T,) bool: frames labelled as a transition ("A->B") by ``platform.motion synth``, if labelled."""
    with np.load(reference, allow_pickle=False) as data:
        if "label_label" not in data.files:
            return None
        return np.char.find(data["label_label"].astype(str), "->") >= 0


def reference_predictability(
    reference: Path, cfg: DictConfig, *, library: Path | None, out: Path, loop: bool = False
) -> dict[str, Any]:
    """Fit (or load) the model on the library, score every step of ``reference``, write
    ``<out>/<stem>.predictability.csv`` and ``.png``; returns the JSON summary."""
    clip = load(reference)
    ecfg = EvaluateConfig.from_cfg(cfg)
    if library is not None:
        ecfg = dataclasses.replace(ecfg, library=str(library))
    pcfg = PredictabilityConfig.from_mapping(cfg.get("predictability"))
    lib = load_motion_library(ecfg, [])
    model, fit = load_or_fit(library_sequences(lib), pcfg, Path(ecfg.cache_dir), progress=ecfg.progress)
    x_ref = derive(clip).x_ref
    errors = per_step_error(model, x_ref, loop=loop or clip.loop)
    bins = assign_bins(errors, pcfg.edges)
    out.mkdir(parents=True, exist_ok=True)
    error_path = out / f"{reference.stem}.predictability.csv"
    _write_text(error_path, errors_csv(errors, bins, list(pcfg.bin_names), 1.0 / clip.fps))
    plot = figures.fig7_predictability(
        x_ref, errors, model.predict, pcfg.n_in, fig7_instants(x_ref, errors, pcfg.edges), pcfg.edges, pcfg.bin_names,
        out / f"{reference.stem}.predictability.png", dt=1.0 / clip.fps, transitions=transition_frames(reference),
    )
    fractions, counts = reference_fractions([errors], pcfg.edges, pcfg.bin_names)
    return {
        "reference": str(reference),
        "steps": int(errors.size),
        "scored_steps": int(np.sum(np.isfinite(errors))),
        "mean_error": float(np.nanmean(errors)),
        "max_error": float(np.nanmax(errors)),
        "fraction_per_bin": fractions,
        "counts_per_bin": counts,
        "edges": list(pcfg.edges),
        "error_path": str(error_path),
        "plot_path": str(plot),
        "model": {"val_rmse": fit.get("val_rmse"), "cached": fit.get("cached"), "windows": fit.get("windows")},
    }


#: The documented search (evals/README.md): width x depth x learning rate.
SEARCH_GRID: tuple[dict[str, Any], ...] = (
    {"hidden": 256, "depth": 2, "lr": 2e-3},
    {"hidden": 512, "depth": 2, "lr": 1e-3},
    {"hidden": 256, "depth": 3, "lr": 1e-3},
)


def search(cfg: DictConfig, *, library: Path | None) -> list[dict[str, Any]]:
    """Fit every SEARCH_GRID point on the library (the rest of the config as given); one row each
    with the validation RMSE and the fit's figures, best first."""
    ecfg = EvaluateConfig.from_cfg(cfg)
    if library is not None:
        ecfg = dataclasses.replace(ecfg, library=str(library))
    base = PredictabilityConfig.from_mapping(cfg.get("predictability"))
    sequences = library_sequences(load_motion_library(ecfg, []))
    rows = []
    for point in SEARCH_GRID:
        _, fit = load_or_fit(sequences, dataclasses.replace(base, **point), Path(ecfg.cache_dir), progress=ecfg.progress)
        rows.append({**point, **{k: fit[k] for k in ("val_rmse", "train_rmse", "epochs", "seconds")}})
    return sorted(rows, key=lambda r: r["val_rmse"])
