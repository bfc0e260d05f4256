"""The evaluation report: predictability of the scenario references, closed-loop tracking of every
policy, the horizon study and the figures, written as report.json, report.md, a self-contained
report.html (images embedded as base64) and PNGs; mirrored to W&B when the logger is on.

``build_report(cfg)`` is the plain function behind ``python -m platform.evaluate runs=[...] out=DIR``
(cfg: conf/evaluate.yaml).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import logging
import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from evals import figures
from evals.tracking import ScenarioEval
from platform.learning.closed_loop import PolicyRun, evaluate_scenarios, sweep_runs
from evals.horizon_study import horizon_tables, reference_fractions, scenario_summary
from evals.metrics import METRICS
from evals.predictability import PredictabilityConfig, PredictabilityModel, ReferenceSequence, load_or_fit, per_step_error
from evals.rollout import concat_logs
from evals.scenarios import SCENARIO_DIR, Scenario, load_scenarios, synthesize_reference
from evals.skills import SKILLS, SkillCriteria, skill_trials, summarize, thresholds
from platform.motion import library
from platform.motion.clip import Clip, derive
from platform.files import written_whole

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    """conf/evaluate.yaml, checked: an unknown key or impossible value names the key."""

    runs: tuple[str, ...] = ()
    sweep: tuple[str, ...] = ()  # Hydra multirun folders (one, or a list): every run in them is added
    out: str = "reports/latest"
    which: str = "last"  # checkpoint of each run
    scenarios: tuple[str, ...] = ("stand_trot_pace", "locomotion_turns", "kick", "jump")
    scenario_dir: str | None = None  # folder of scenario files; None: conf/scenario
    num_envs: int = 16
    seeds: tuple[int, ...] = (0, 1)
    randomization_preset: str | None = "paper"  # conf/randomization preset, None: each run's own
    library: str | None = None  # a library folder; None: the runs' (or the default) motion library
    cache_dir: str = ".cache/predictability"
    scenario_seed: int = 0
    fig7_scenario: str = "stand_trot_pace"
    fig5_scenario: str = "stand_trot_pace"
    fig9_scenario: str = "kick"
    fig9_horizons: tuple[int, int] = (2, 16)
    wandb: bool = False
    wandb_project: str = "go1-motor-skills"
    progress: bool = True

    def __post_init__(self) -> None:
        if self.num_envs < 1:
            raise ValueError(f"evaluate.num_envs = {self.num_envs}: must be >= 1")
        if not self.seeds:
            raise ValueError("evaluate.seeds: give at least one evaluation seed, e.g. [0, 1]")
        if not self.scenarios:
            raise ValueError("evaluate.scenarios: give at least one scenario name (conf/scenario/*.yaml)")

    @classmethod
    def from_cfg(cls, cfg: DictConfig | dict) -> "EvaluateConfig":
        node = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
        node = {k: v for k, v in node.items() if k not in ("predictability", "skills", "hydra")}
        allowed = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(node) - allowed)
        if unknown:
            raise KeyError(f"evaluate: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        for name in ("runs", "sweep", "scenarios", "seeds", "fig9_horizons"):
            if isinstance(node.get(name), str):
                node[name] = (node[name],)
            elif name in node:
                node[name] = tuple(node[name] or ())
        return cls(**node)


# --- inputs: library, predictability, references -------------------------------------------------


def load_motion_library(ecfg: EvaluateConfig, runs: Sequence[PolicyRun]) -> Any:
    """The library named by ``library``, else the first run's (library.run_library: the one it trained on), else the default one."""
    if ecfg.library:
        return library.load_library(Path(ecfg.library))
    motion = runs[0].loaded.cfg.get("motion") if runs else None
    return library.load_library(library.run_library(motion, progress=ecfg.progress))


def library_sequences(lib: Any) -> list[ReferenceSequence]:
    """The predictability dataset: every clip of the library (states loop, transitions and skills not)."""
    return [ReferenceSequence.from_clip(lib.clips[name]) for name in sorted(lib.clips)]


@dataclasses.dataclass
class References:
    scenarios: list[Scenario]
    clips: dict[str, Clip]
    x_ref: dict[str, np.ndarray]
    frame_error: dict[str, np.ndarray]

    def transitions(self, name: str) -> np.ndarray | None:
        """(F,) bool: frames of a transition clip ("A->B" labels of the state machine), if labelled."""
        labels = getattr(self.clips[name], "labels", None) or {}
        label = labels.get("label")
        return None if label is None else np.char.find(label.astype(str), "->") >= 0


def scenario_references(lib: Any, scenarios: Sequence[Scenario], model: PredictabilityModel, seed: int) -> References:
    """Each scenario's synthesized reference and its per-frame predictability error."""
    clips = {s.name: synthesize_reference(lib, s, seed) for s in scenarios}
    x_ref = {n: derive(c).x_ref for n, c in clips.items()}
    errors = {n: per_step_error(model, x, loop=False) for n, x in x_ref.items()}
    return References(list(scenarios), clips, x_ref, errors)


def fig7_instants(x_ref: np.ndarray, errors: np.ndarray, edges: Sequence[float]) -> dict[str, int]:
    """Fig. 7's two instants: a periodic one (a moving, highly predictable step at least 0.6 s from
    any less predictable step, nearest to 85 % of the reference) and the transition one (the
    highest error)."""
    n = len(errors)
    e = np.nan_to_num(errors, nan=np.inf)
    unsure = np.flatnonzero(e >= edges[1])
    far = np.ones(n, bool) if unsure.size == 0 else np.min(np.abs(np.arange(n)[:, None] - unsure[None, :]), axis=1) >= 60
    moving = np.linalg.norm(x_ref[:, :2], axis=1) > 0.15
    candidates = np.flatnonzero(moving & far & (e < edges[1]))
    if candidates.size == 0:
        candidates = np.flatnonzero(np.isfinite(errors)) if np.isfinite(errors).any() else np.arange(n)
    periodic = int(candidates[np.argmin(np.abs(candidates - 0.85 * n))])
    transition = int(np.nanargmax(errors)) if np.isfinite(errors).any() else 0
    return {"periodic": periodic, "transition": transition}


# --- the whole report -----------------------------------------------------------------------------


def build_report(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate every run on every scenario and write the report into ``cfg.out``; returns report.json's content."""
    start = time.perf_counter()
    ecfg = EvaluateConfig.from_cfg(cfg)
    pcfg = PredictabilityConfig.from_mapping(cfg.get("predictability"))
    criteria = SkillCriteria.from_mapping(cfg.get("skills"))
    out = Path(ecfg.out)
    out.mkdir(parents=True, exist_ok=True)
    run_dirs = [Path(r) for r in ecfg.runs] + [r for sweep in ecfg.sweep for r in sweep_runs(sweep)]
    runs = _unique_names([PolicyRun.load(r, ecfg.which) for r in run_dirs])
    lib = load_motion_library(ecfg, runs)
    model, fit_summary = load_or_fit(library_sequences(lib), pcfg, Path(ecfg.cache_dir), progress=ecfg.progress)
    scenario_dir = Path(ecfg.scenario_dir) if ecfg.scenario_dir else SCENARIO_DIR
    refs = scenario_references(lib, load_scenarios(ecfg.scenarios, scenario_dir), model, ecfg.scenario_seed)
    study_refs = {s.name: (refs.clips[s.name], refs.frame_error[s.name], s.study, s.skill) for s in refs.scenarios}
    evals = evaluate_scenarios(
        runs, study_refs, num_envs=ecfg.num_envs, seeds=ecfg.seeds, randomization=ecfg.randomization_preset, progress=ecfg.progress
    )
    report = assemble(ecfg, pcfg, fit_summary, refs, runs, evals)
    report["skills"] = skill_rows(evals, refs, criteria)
    report["skill_criteria"] = thresholds(criteria)
    images = make_figures(ecfg, pcfg, model, refs, runs, evals, out)
    report["figures"] = {k: p.name for k, p in images.items()}
    report["seconds"] = round(time.perf_counter() - start, 1)
    write_report(report, images, out)
    if ecfg.wandb:
        log_to_wandb(report, images, ecfg, out)
    return report


def assemble(
    ecfg: EvaluateConfig,
    pcfg: PredictabilityConfig,
    fit_summary: dict[str, Any],
    refs: References,
    runs: Sequence[PolicyRun],
    evals: Sequence[ScenarioEval],
) -> dict[str, Any]:
    """report.json's content."""
    study = [s.name for s in refs.scenarios if s.study]
    fractions, ref_counts = reference_fractions([refs.frame_error[n] for n in study], pcfg.edges, pcfg.bin_names)
    tables = horizon_tables(evals, pcfg.edges, pcfg.bin_names)
    return {
        "bins": {
            "names": list(pcfg.bin_names),
            "edges": list(pcfg.edges),
            "beyond": f"prediction error >= {pcfg.edges[-1]}: counted apart (fraction_per_bin.beyond), in no bin",
        },
        "metrics": {m: figures.METRIC_LABELS[m] for m in METRICS},
        **tables,
        "fraction_per_bin": fractions,
        "reference_counts": ref_counts,
        "study_scenarios": study,
        "scenarios": {
            s.name: {
                "commands": s.commands if s.commands is not None else f"clip {s.clip}",
                "study": s.study,
                "skill": s.skill,
                "steps": int(refs.clips[s.name].num_frames),
                "mean_prediction_error": float(np.nanmean(refs.frame_error[s.name])),
            }
            for s in refs.scenarios
        },
        "predictability": {**dataclasses.asdict(pcfg), "fit": fit_summary},
        "runs": [{"name": r.name, "path": str(r.path), "horizon": r.horizon, "seed": r.seed, "frames": r.loaded.frames} for r in runs],
        "summary": scenario_summary(evals),
        "evaluation": {
            "num_envs": ecfg.num_envs,
            "seeds": list(ecfg.seeds),
            "randomization": ecfg.randomization_preset,
            "checkpoint": ecfg.which,
        },
    }


def skill_rows(evals: Sequence[ScenarioEval], refs: References, criteria: SkillCriteria) -> list[dict[str, Any]]:
    """One row per (policy, kick/jump scenario): evals/skills.py's figures over every seed's episodes,
    the ``<skill>_`` prefix dropped (success, trials, success_rate, fall_rate, pass, <m>_median, ...)."""
    skill_of = {s.name: s.skill for s in refs.scenarios}
    rows = []
    for ev in evals:
        skill = skill_of.get(ev.scenario)
        if skill not in SKILLS:
            continue
        summary = summarize(skill_trials(skill, concat_logs(ev.logs), ev.reference, criteria), criteria)
        figures_ = {k[len(skill) + 1 :]: v for k, v in summary.items()}
        rows.append({"policy": ev.policy, "horizon": ev.horizon, "scenario": ev.scenario, "skill": skill, **figures_})
    return rows


def skill_markdown(rows: Sequence[dict[str, Any]], criteria: dict[str, float]) -> list[str]:
    """The skill success table (Markdown lines); empty without kick/jump rows."""
    if not rows:
        return []
    lines = ["## Skill success (kick and jump from stand)", "",
             f"Success: no fall and, kick: pitch >= {criteria['kick_pitch_deg_min']} deg and kicking foot >= "
             f"{criteria['kick_foot_height_m_min']} m; jump: forward >= {criteria['jump_forward_m_min']} m. "
             f"A skill passes with >= {criteria['required_rate']:.0%} of its trials. Measures: median (10th percentile) "
             "[reference].", ""]
    lines += ["| policy | N | skill | success / trials | pass | fall rate | measures |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        names = [k[: -len("_median")] for k in r if k.endswith("_median")]
        measures = "; ".join(f"{m} {_fmt(r[m + '_median'])} ({_fmt(r[m + '_p10'])}) [{_fmt(r['ref_' + m])}]" for m in names)
        lines.append(f"| {r['policy']} | {r['horizon']} | {r['skill']} | {r['success']} / {r['trials']} | "
                     f"{'yes' if r['pass'] else 'no'} | {_fmt(r['fall_rate'])} | {measures} |")
    return lines + [""]


def _unique_names(runs: list[PolicyRun]) -> list[PolicyRun]:
    """Suffix repeated run names with -2, -3, ... (the tables and seed groups key on them)."""
    seen: dict[str, int] = {}
    for r in runs:
        seen[r.name] = seen.get(r.name, 0) + 1
        if seen[r.name] > 1:
            r.name = f"{r.name}-{seen[r.name]}"
    return runs


def _nearest(runs: Sequence[PolicyRun], horizon: int) -> PolicyRun:
    return min(runs, key=lambda r: (abs(np.log2(r.horizon) - np.log2(horizon)), r.name))


def _eval_of(evals: Sequence[ScenarioEval], policy: str, scenario: str) -> ScenarioEval | None:
    return next((e for e in evals if e.policy == policy and e.scenario == scenario), None)


def make_figures(
    ecfg: EvaluateConfig,
    pcfg: PredictabilityConfig,
    model: PredictabilityModel,
    refs: References,
    runs: Sequence[PolicyRun],
    evals: Sequence[ScenarioEval],
    out: Path,
) -> dict[str, Path]:
    """Figs. 5-9 as PNGs in ``out`` (those whose inputs exist)."""
    images: dict[str, Path] = {}
    if ecfg.fig7_scenario in refs.x_ref:
        x, e = refs.x_ref[ecfg.fig7_scenario], refs.frame_error[ecfg.fig7_scenario]
        images["fig7_predictability"] = figures.fig7_predictability(
            x, e, model.predict, pcfg.n_in, fig7_instants(x, e, pcfg.edges), pcfg.edges, pcfg.bin_names,
            out / "fig7_predictability.png", transitions=refs.transitions(ecfg.fig7_scenario),
        )
    if not runs:
        return images
    if any(ev.study for ev in evals):
        tables = horizon_tables(evals, pcfg.edges, pcfg.bin_names)
        images["fig8_horizon"] = figures.fig8_horizon(tables, pcfg.bin_names, out / "fig8_horizon.png")
    gaits = [e for e in evals if e.scenario == ecfg.fig5_scenario]
    gait = max(gaits, key=lambda e: (e.horizon, e.policy)) if gaits else None
    if gait is not None:
        images["fig5_gait"] = figures.fig5_gait(gait, out / "fig5_gait.png")
    short, long = (_eval_of(evals, _nearest(runs, h).name, ecfg.fig9_scenario) for h in ecfg.fig9_horizons)
    if short is not None and long is not None:
        images["fig9_kick"] = figures.fig9_kick(short, long, out / "fig9_kick.png")
    curves = _learning_curves(runs)
    if curves:
        images["fig6_learning"] = figures.fig6_learning(curves, _skills(curves), out / "fig6_learning.png")
    return images


def _learning_curves(runs: Sequence[PolicyRun]) -> dict[str, list[dict[str, float]]]:
    curves = {}
    for r in runs:
        path = r.path / "metrics.jsonl"
        if path.is_file():
            rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            skills = sorted({k.split("/")[0] for row in rows for k in row if k.endswith("/episode_return")})
            label = "multi-skill" if len(skills) > 1 else (f"single-skill ({skills[0]})" if skills else "")
            curves[f"{r.name} {label}".strip()] = rows
    return curves


def _skills(curves: dict[str, list[dict[str, float]]]) -> list[str]:
    found = sorted({k.split("/")[0] for rows in curves.values() for row in rows for k in row if k.endswith("/episode_return")})
    return found or ["locomotion"]


# --- writers ----------------------------------------------------------------------------------------


def _write_text(path: Path, text: str) -> None:
    """Write a text file whole (temp file in the same folder, then rename)."""
    with written_whole(path) as tmp:
        tmp.write_text(text)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}" if np.isfinite(v) else "-"
    return str(v)


def markdown_tables(report: dict[str, Any]) -> str:
    """The report's tables as Markdown (also the body of report.html)."""
    names, horizons = report["bins"]["names"], report["horizons"]
    edges = report["bins"]["edges"]
    lines = ["## Predictability of the evaluated reference", ""]
    bounds = [f"{edges[k]}-{edges[k + 1]}" for k in range(len(names))] + [f">= {edges[-1]}"]
    lines += ["| bin | prediction error | fraction of frames | frames |", "|---|---|---|---|"]
    for name, b in zip(list(names) + ["beyond"], bounds):
        lines.append(f"| {name} | {b} | {_fmt(report['fraction_per_bin'][name])} | {report['reference_counts'][name]} |")
    fit = report["predictability"]["fit"]
    lines += ["", f"Predictability MLP: validation RMSE {_fmt(fit.get('val_rmse'), 4)} "
              f"(train {_fmt(fit.get('train_rmse'), 4)}), {fit.get('windows')} windows, {fit.get('epochs')} epochs.", ""]
    for metric in METRICS:
        if not horizons:
            break
        lines += [f"## RMSE per bin: {report['metrics'][metric]}", ""]
        lines += ["| horizon N | " + " | ".join(f"{n} (± seeds, ± episodes, steps)" for n in names) + " |"]
        lines += ["|---|" + "---|" * len(names)]
        for h in horizons:
            hk = str(h)
            cells = [
                f"{_fmt(report['rmse'][metric][hk][n])} ± {_fmt(report['rmse_std_seeds'][metric][hk][n])}, "
                f"± {_fmt(report['rmse_std_episodes'][metric][hk][n])} ({report['counts'][hk][n]})"
                for n in names
            ]
            lines.append(f"| {h} | " + " | ".join(cells) + " |")
        lines.append("")
    if report["summary"]:
        lines += ["## Closed-loop tracking per policy and scenario", ""]
        cols = ("fall_rate", "velocity_rmse_mps", "yaw_rate_rmse_radps", "joint_rmse_rad", "posture_rmse_rad", "mean_reward", "mean_episode_s")
        lines += ["| policy | N | scenario | " + " | ".join(cols) + " |", "|---|---|---|" + "---|" * len(cols)]
        for row in report["summary"]:
            lines.append(f"| {row['policy']} | {row['horizon']} | {row['scenario']} | " + " | ".join(_fmt(row[c]) for c in cols) + " |")
        lines.append("")
    lines += skill_markdown(report.get("skills") or [], report.get("skill_criteria") or thresholds(SkillCriteria()))
    return "\n".join(lines)


def _header(report: dict[str, Any]) -> str:
    ev = report["evaluation"]
    runs = ", ".join(f"{r['name']} (N={r['horizon']}, {r['frames']} frames)" for r in report["runs"]) or "none"
    scen = "; ".join(f"{k}: `{v['commands']}`" for k, v in report["scenarios"].items())
    return (
        f"Policies: {runs}.\n\nScenarios: {scen}.\n\n"
        f"Evaluation: {ev['num_envs']} episodes x seeds {ev['seeds']}, randomization {ev['randomization']}, "
        f"checkpoint {ev['checkpoint']}; {report.get('seconds', '?')} s.\n"
    )


def write_report(report: dict[str, Any], images: dict[str, Path], out: Path) -> None:
    """report.json, report.md (PNG links) and report.html (PNG embedded as base64) in ``out``."""
    _write_text(out / "report.json", json.dumps(report, indent=2, default=_json_default))
    body = markdown_tables(report)
    md = ["# Evaluation report", "", _header(report), body]
    md += [f"## {key}\n\n![{key}]({path.name})\n" for key, path in images.items()]
    _write_text(out / "report.md", "\n".join(md))
    _write_text(out / "report.html", to_html(report, images, body))


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


def _md_table_to_html(block: list[str]) -> str:
    rows = [[html.escape(c.strip()) for c in line.strip().strip("|").split("|")] for line in block if not set(line) <= set("|-")]
    head = "".join(f"<th>{c}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows[1:])
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def to_html(report: dict[str, Any], images: dict[str, Path], body_md: str) -> str:
    """A self-contained HTML page: the tables and every PNG as a data: URI."""
    parts, table = [], []
    for line in body_md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        if table:
            parts.append(_md_table_to_html(table))
            table = []
        if line.startswith("## "):
            parts.append(f"<h2>{html.escape(line[3:])}</h2>")
        elif line.strip():
            parts.append(f"<p>{html.escape(line)}</p>")
    if table:
        parts.append(_md_table_to_html(table))
    for key, path in images.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f'<h2>{html.escape(key)}</h2><img alt="{html.escape(key)}" src="data:image/png;base64,{data}">')
    header = "".join(f"<p>{html.escape(p)}</p>" for p in _header(report).split("\n\n"))
    style = "body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}"
    return f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Evaluation report</title><style>{style}</style></head><body><h1>Evaluation report</h1>{header}{''.join(parts)}</body></html>"


def log_to_wandb(report: dict[str, Any], images: dict[str, Path], ecfg: EvaluateConfig, out: Path) -> None:
    """The tables (wandb.Table) and images (wandb.Image) in one W&B run (offline unless logged in)."""
    import wandb

    mode = os.environ.get("WANDB_MODE", "offline")
    run = wandb.init(project=ecfg.wandb_project, dir=str(out), mode=mode, job_type="evaluate", config=report["evaluation"])
    try:
        names = report["bins"]["names"]
        for metric in METRICS:
            rows = [[h] + [report["rmse"][metric][str(h)][n] for n in names] for h in report["horizons"]]
            run.log({f"rmse/{metric}": wandb.Table(columns=["horizon", *names], data=rows)})
        if report["summary"]:
            cols = list(report["summary"][0].keys())
            run.log({"summary": wandb.Table(columns=cols, data=[[r[c] for c in cols] for r in report["summary"]])})
        if report.get("skills"):
            cols = list(report["skills"][0].keys())
            run.log({"skills": wandb.Table(columns=cols, data=[[r.get(c) for c in cols] for r in report["skills"]])})
        run.log({f"figures/{k}": wandb.Image(str(p)) for k, p in images.items()})
        run.summary["fraction_per_bin"] = report["fraction_per_bin"]
    finally:
        run.finish()
