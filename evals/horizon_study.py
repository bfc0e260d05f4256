"""The horizon study (the paper's Fig. 8): tracking RMSE per predictability bin per reference horizon.

Every step of the study scenarios (the locomotion ones) gets the bin of the predictability error
of the reference frame it tracked. For each horizon N, metric and bin:
- ``rmse``: pooled over every counted step of every policy with that horizon, every evaluation
  seed and every episode;
- ``rmse_std_seeds``: the standard deviation over "seeds", one per (policy, evaluation seed):
  policies trained with different seeds count as different seeds;
- ``rmse_std_episodes``: the standard deviation over single episodes;
- ``counts``: the steps in the bin.
A bin without steps gives ``None`` (JSON null); a spread over fewer than two seeds or episodes
is ``None`` too.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from evals.tracking import ScenarioEval
from evals.metrics import METRICS, assign_bins, step_errors, tracking_metrics
from evals.rollout import concat_logs


@dataclasses.dataclass
class BinSums:
    """Per-episode sums: squared error (E, K) per metric and step counts (E, K); group id per episode."""

    sq: dict[str, np.ndarray]
    n: np.ndarray
    group: np.ndarray


def _episode_bin_sums(errors: np.ndarray, idx: np.ndarray, mask: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(B, K) sums of squared errors and (B, K) counts per episode and bin."""
    sq = np.zeros((errors.shape[0], k))
    n = np.zeros((errors.shape[0], k), dtype=np.int64)
    for b in range(k):  # K bins, vectorized over episodes and steps
        sel = mask & (idx == b)
        sq[:, b] = np.where(sel, errors**2, 0.0).sum(axis=1)
        n[:, b] = sel.sum(axis=1)
    return sq, n


def bin_sums(evals: Sequence[ScenarioEval], edges: Sequence[float]) -> BinSums:
    """Stack the per-episode bin sums of the study scenarios in ``evals`` (all of one horizon)."""
    k = len(edges) - 1
    sq: dict[str, list[np.ndarray]] = {m: [] for m in METRICS}
    counts, groups = [], []
    group_ids: dict[tuple[str, int], int] = {}
    for ev in evals:
        if not ev.study:
            continue
        for seed, log in zip(ev.seeds, ev.logs):
            idx = assign_bins(ev.step_pred_error(log), edges)
            errs = step_errors(log)
            for m in METRICS:
                s, n = _episode_bin_sums(errs[m], idx, log.alive, k)
                sq[m].append(s)
            counts.append(n)
            gid = group_ids.setdefault((ev.policy, seed), len(group_ids))
            groups.append(np.full(log.num_envs, gid))
    if not counts:
        empty = np.zeros((0, k))
        return BinSums({m: empty for m in METRICS}, empty.astype(np.int64), np.zeros(0, dtype=np.int64))
    return BinSums({m: np.concatenate(v) for m, v in sq.items()}, np.concatenate(counts), np.concatenate(groups))


def _rmse(sq: np.ndarray, n: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(sq / np.maximum(n, 1)), np.nan)


def _std(values: np.ndarray) -> np.ndarray:
    """(R, K) -> (K,) std over rows that have a value; NaN where fewer than two do."""
    ok = ~np.isnan(values)
    out = np.full(values.shape[1], np.nan)
    for b in range(values.shape[1]):
        if ok[:, b].sum() >= 2:
            out[b] = float(np.std(values[ok[:, b], b], ddof=1))
    return out


def _per_group(sums: BinSums, metric: str) -> np.ndarray:
    rows = []
    for g in np.unique(sums.group):
        sel = sums.group == g
        rows.append(_rmse(sums.sq[metric][sel].sum(0), sums.n[sel].sum(0)))
    return np.array(rows) if rows else np.zeros((0, sums.n.shape[1]))


def _json(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def horizon_tables(evals: Sequence[ScenarioEval], edges: Sequence[float], bin_names: Sequence[str]) -> dict[str, Any]:
    """The Fig. 8 tables: {rmse, rmse_std_seeds, rmse_std_episodes}: {metric: {horizon: {bin: value}}},
    counts: {horizon: {bin: steps}}, horizons (sorted), seeds_per_horizon, episodes_per_horizon."""
    horizons = sorted({ev.horizon for ev in evals})
    out: dict[str, Any] = {"horizons": horizons, "rmse": {}, "rmse_std_seeds": {}, "rmse_std_episodes": {}}
    for key in ("rmse", "rmse_std_seeds", "rmse_std_episodes"):
        out[key] = {m: {} for m in METRICS}
    out["counts"], out["seeds_per_horizon"], out["episodes_per_horizon"] = {}, {}, {}
    for h in horizons:
        sums = bin_sums([ev for ev in evals if ev.horizon == h], edges)
        hk = str(h)
        out["counts"][hk] = {name: int(c) for name, c in zip(bin_names, sums.n.sum(0))}
        out["seeds_per_horizon"][hk] = int(np.unique(sums.group).size)
        out["episodes_per_horizon"][hk] = int(sums.n.shape[0])
        for m in METRICS:
            pooled = _rmse(sums.sq[m].sum(0), sums.n.sum(0))
            by_seed = _std(_per_group(sums, m))
            by_episode = _std(_rmse(sums.sq[m], sums.n))
            for key, vals in (("rmse", pooled), ("rmse_std_seeds", by_seed), ("rmse_std_episodes", by_episode)):
                out[key][m][hk] = {name: _json(v) for name, v in zip(bin_names, vals)}
    return out


def reference_fractions(
    frame_errors: Sequence[np.ndarray], edges: Sequence[float], bin_names: Sequence[str]
) -> tuple[dict[str, float], dict[str, int]]:
    """Fraction and count of the scored reference frames per bin (plus ``beyond``: at or above the
    last edge); unscored frames (NaN: the last m_out of a reference) count in none."""
    e = np.concatenate([np.asarray(f, dtype=np.float64) for f in frame_errors]) if frame_errors else np.zeros(0)
    idx = assign_bins(e, edges)
    names = list(bin_names) + ["beyond"]
    counts = {name: int(np.sum(idx == b)) for b, name in enumerate(names)}
    total = max(1, int(np.sum(idx >= 0)))
    return {name: c / total for name, c in counts.items()}, counts


def scenario_summary(evals: Sequence[ScenarioEval]) -> list[dict[str, Any]]:
    """One row per (policy, scenario): tracking_metrics over all its seeds and episodes."""
    rows = []
    for ev in evals:
        m = tracking_metrics(concat_logs(ev.logs))
        rows.append({"policy": ev.policy, "horizon": ev.horizon, "scenario": ev.scenario, **m})
    return rows
