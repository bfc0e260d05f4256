"""Run logs: <run_dir>/metrics.jsonl always, plus W&B (offline by default), CSV, or nothing.

metrics.jsonl holds one JSON object per iteration, iterations 1, 2, ... in order. A resume first cuts it back to
the checkpoint it resumes from (:func:`truncate_metrics`: a torn last line, cut by a kill mid-write, is dropped;
a line after which others follow that is no JSON object is an error naming the file and line) and rewrites
metrics.csv from it, so both go on from that iteration with nothing twice. Both files are opened with
O_NOFOLLOW: never written through a symbolic link.

W&B (logger=wandb, :class:`WandbRun`): the resolved config; each metrics line as one history step (W&B's
step is the iteration; ``frames``, env frames so far, is every metric's x axis and ``wall_s``, training seconds,
another, both declared with define_metric); a video as its path relative to the run folder (a string ending
.mp4) in the line of its iteration, on W&B a wandb.Video; tags: the experiment and the command line's overrides
(:func:`run_tags`); when a training ends, a summary of its final figures (:func:`final_summary`, keys final/...)
and its last checkpoint as an artifact of type "model"; ``python -m platform.export`` adds the policy folder as an
artifact of type "policy" to the run <run_dir>/wandb_run_id.txt names (:func:`log_policy_artifact`).

A resume (``resume=``, an auto-resume) starts a new W&B run and logs into it every line metrics.jsonl keeps, its
videos too, then goes on: the run's W&B history is metrics.jsonl, iteration for iteration, online and offline.
The same run id would not be: W&B ignores a step that does not increase, so it would keep the iterations the
resume lost and drop the ones done again. W&B's rewind (``wandb.init(resume_from="ID?_step=K")``) cuts a run's
history on the server only: offline, wandb-core "assumes the run exists and doesn't pull its past data"
(runbranch.RewindBranch.UpdateForRewind: it only numbers the next step K + 1), the earlier segment's log keeps
every step, and the cut waits for ``wandb sync`` and the server's rewind (a preview feature), so an offline run
cannot be checked. The new run's notes name the run it replaces; wandb_run_id.txt names the newest.

Mode: logger.mode if set, else W&B's own mode setting if one is set (WANDB_MODE, ``wandb offline`` /
``wandb online``), else "online" when W&B finds credentials (``wandb login``, WANDB_API_KEY; asked with
``wandb.login(prompt=False, verify=False)``, which neither prompts nor goes online), else "offline"
(``wandb sync`` later): a machine without W&B set up never prompts. Offline, an artifact's files wait in
W&B's staging folder (WANDB_DATA_DIR) until ``wandb sync``.
Inside a Hydra multirun the group is the sweep directory's name, so a sweep's runs sit together.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from omegaconf import DictConfig, OmegaConf

from platform.learning.config import LoggerConfig, typed_group
from platform.files import disk_full_named, written_whole


class RunFileError(RuntimeError):
    """A run folder's file cannot be used as it is (a symbolic link, a corrupt line); the message names it."""


def open_run_file(path: Path, mode: str) -> IO[str]:
    """``path`` opened for text writing, "w" (truncated) or "a" (appended), never through a symbolic link."""
    flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | (os.O_APPEND if mode == "a" else os.O_TRUNC)
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise RunFileError(f"{path} is a symbolic link: a run folder's files are written in place, never through "
                               "a link; remove the link") from None
        raise
    return os.fdopen(fd, mode, newline="")


def _json_lines(path: Path, strict: bool) -> list[tuple[str, dict]]:
    """(line, object) of each JSON line of ``path``. Not strict: a line that is no JSON object is skipped (a reader
    of a run still writing). Strict: a torn last line is dropped, any other such line is a RunFileError."""
    lines = path.read_text().splitlines()
    out = []
    for number, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            if not isinstance(row, dict) or not isinstance(row.get("iteration"), int):
                raise ValueError("no iteration")
        except ValueError:
            if strict and number < len(lines):
                raise RunFileError(f"{path}:{number} is no metrics line (a JSON object with an integer iteration): "
                                   f"{line[:80]!r}; fix or remove that line to resume") from None
            if strict:
                print(f"WARNING: {path}: the torn last line (an interrupted write) is dropped: {line[:80]!r}", flush=True)
            continue
        out.append((line, row))
    return out


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """The run's metrics.jsonl as a list of dicts (one per iteration; a line cut by a kill is skipped)."""
    return [m for _, m in _json_lines(Path(run_dir) / "metrics.jsonl", strict=False)]


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """``rows`` as ``path`` (a CSV whose header is every key in the order it first appears), written whole."""
    header = list(dict.fromkeys(k for row in rows for k in row))
    with written_whole(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)


def truncate_metrics(run_dir: Path, iteration: int) -> list[dict[str, Any]]:
    """Cuts metrics.jsonl back to iterations 1 .. ``iteration`` (the checkpoint a resume loads), one line each in
    order (a line repeated later, by an earlier resume, is the later one), written whole; metrics.csv, where there
    is one, rewritten from the same rows. Returns the rows kept."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return []
    latest = {row["iteration"]: (line, row) for line, row in _json_lines(path, strict=True) if row["iteration"] <= iteration}
    kept = [latest[i] for i in sorted(latest)]
    with written_whole(path) as tmp:
        tmp.write_text("".join(line + "\n" for line, _ in kept))
    csv_path = Path(run_dir) / "metrics.csv"
    if csv_path.is_file():
        write_csv(csv_path, [row for _, row in kept])
    return [row for _, row in kept]


WANDB_RUN_ID = "wandb_run_id.txt"  #: the run folder's file naming its newest W&B run
VIDEO_SUFFIX = ".mp4"  #: a metrics value that is a video: its path relative to the run folder
TAG_CHARS = 64  #: W&B's longest tag, in characters
SUMMARY_FAMILIES = ("eval", "skills")  #: the periodic figures a summary takes the last round of


def wandb_mode(cfg: LoggerConfig) -> str:
    """offline | online | disabled (or W&B's aliases of them), per the rule in the module docstring."""
    if cfg.mode:
        return cfg.mode
    import wandb
    from wandb.sdk import wandb_setup

    settings = wandb_setup.singleton().settings  # W&B's settings: environment, settings files
    if "mode" in settings.model_fields_set:
        return settings.mode
    return "online" if wandb.login(prompt=False, verify=False) else "offline"


def run_tags(overrides: Sequence[str]) -> list[str]:
    """W&B tags of a training: the experiment's name (``+exp=NAME``: NAME) and every other command-line override as
    given (``env.num_envs=256``), Hydra's own (``hydra.*``, ``hydra/...``) left out; each cut to TAG_CHARS, each
    once, in order."""
    tags = []
    for override in overrides:
        key, _, value = override.lstrip("+~").partition("=")
        if key == "exp":
            tags.append(value)
        elif key.split(".")[0].split("/")[0] != "hydra":
            tags.append(override)
    return list(dict.fromkeys(tag[:TAG_CHARS] for tag in tags if tag))


def training_overrides(run_dir: Path) -> list[str]:
    """The command-line overrides that made the run folder (Hydra's record of its first job,
    <run_dir>/.hydra/overrides.yaml) and this Hydra job's: a resume keeps the experiment it goes on with."""
    stored = Path(run_dir) / ".hydra" / "overrides.yaml"
    first = [str(o) for o in OmegaConf.load(stored)] if stored.is_file() else []
    try:
        from hydra.core.hydra_config import HydraConfig

        now = [str(o) for o in HydraConfig.get().overrides.task]
    except (ImportError, ValueError):
        now = []
    return [*first, *now]


def final_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The figures a finished training is compared by, from its metrics lines: final/iteration, final/frames,
    final/wall_s and final/reward of the last line; of each family of periodic figures (SUMMARY_FAMILIES: eval/
    tracking, skills/ trials from stand) every figure of the last line that holds one, as final/<key>, and that
    line's iteration as final/<family>_iteration. Videos are left out (the history holds them)."""
    if not rows:
        return {}
    out = {f"final/{k}": rows[-1][k] for k in ("iteration", "frames", "wall_s", "reward") if k in rows[-1]}
    for family in SUMMARY_FAMILIES:
        of_family = [{k: v for k, v in row.items() if k.startswith(f"{family}/") and not _is_video(v)} for row in rows]
        measured = [i for i, figures in enumerate(of_family) if any(not isinstance(v, str) for v in figures.values())]
        if measured:
            out.update({f"final/{k}": v for k, v in of_family[measured[-1]].items()})
            out[f"final/{family}_iteration"] = rows[measured[-1]]["iteration"]
    return out


def _is_video(value: Any) -> bool:
    return isinstance(value, str) and value.endswith(VIDEO_SUFFIX)


def sweep_group(run_dir: Path) -> str | None:
    """The sweep directory's name when run_dir is a Hydra multirun job dir, else None."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except (ImportError, ValueError):
        return None
    if str(hc.mode) != "RunMode.MULTIRUN":
        return None
    return Path(hc.sweep.dir).name


class WandbRun:
    """The W&B run of a training (module docstring): started fresh, or, on a resume, as a new run that first logs
    the metrics lines kept so far."""

    def __init__(self, run_dir: Path, cfg: LoggerConfig, resolved: DictConfig, resume: bool) -> None:
        import wandb

        self.run_dir = run_dir
        id_file = run_dir / WANDB_RUN_ID
        replaced = id_file.read_text().strip() if resume and id_file.is_file() else None
        kept = read_metrics(run_dir) if resume else []
        run_id = secrets.token_hex(4)
        with written_whole(id_file) as tmp:
            tmp.write_text(run_id)
        self.run = wandb.init(
            project=cfg.project, entity=cfg.entity, group=cfg.group or sweep_group(run_dir), name=run_dir.name,
            dir=str(run_dir), id=run_id, mode=wandb_mode(cfg), config=OmegaConf.to_container(resolved, resolve=True),
            tags=run_tags(training_overrides(run_dir)), notes=_resume_note(replaced, kept),
        )
        self.run.define_metric("frames", summary="max")  # env frames so far: every metric's x axis
        self.run.define_metric("wall_s", summary="max")  # training seconds so far: the other x axis
        self.run.define_metric("*", step_metric="frames")
        for row in kept:
            self.log(row)

    def log(self, row: dict[str, Any]) -> None:
        """One metrics line as the history step ``row["iteration"]``; a video path as a wandb.Video (a video file
        no longer there is left out)."""
        import wandb

        out = {}
        for key, value in row.items():
            if not _is_video(value):
                out[key] = value
            elif (self.run_dir / value).is_file():
                out[key] = wandb.Video(str(self.run_dir / value), format="mp4", caption=Path(value).stem)
        self.run.log(out, step=int(row["iteration"]))

    def finish_training(self, checkpoint: Path) -> None:
        """The summary of the training's final figures (:func:`final_summary` of metrics.jsonl) and ``checkpoint``,
        its last, as the artifact model-<W&B run id> of type "model", aliased iteration-<iteration>."""
        import wandb

        rows = read_metrics(self.run_dir)
        self.run.summary.update(final_summary(rows))
        last = rows[-1] if rows else {}
        artifact = wandb.Artifact(f"model-{self.run.id}", type="model",
                                  metadata={k: last[k] for k in ("iteration", "frames") if k in last})
        artifact.add_file(str(checkpoint))
        self.run.log_artifact(artifact, aliases=["latest", f"iteration-{last.get('iteration', 0)}"])

    def close(self) -> None:
        self.run.finish()


def _resume_note(replaced: str | None, kept: Sequence[dict[str, Any]]) -> str | None:
    """The notes of a resumed training's W&B run: the run it replaces and the iterations it logs again."""
    if not kept and replaced is None:
        return None
    parts = ["resumed training"] + ([f"replaces W&B run {replaced}"] if replaced else [])
    parts += [f"iterations 1-{kept[-1]['iteration']} logged again from metrics.jsonl"] if kept else []
    return "; ".join(parts)


def log_policy_artifact(run_dir: Path, folder: Path, cfg: DictConfig, metadata: dict[str, Any]) -> str | None:
    """Logs ``folder`` (an exported policy) as the artifact policy-<W&B run id> of type "policy" to the W&B run
    ``run_dir``'s wandb_run_id.txt names, in the run folder's wandb/ (offline: ``wandb sync`` uploads it with the
    run). Returns the artifact's name; None, logging nothing, where the run has no W&B run (its logger is not
    wandb, or no run id file) or W&B is disabled, and, with a warning, where W&B refuses (no network online)."""
    id_file = Path(run_dir) / WANDB_RUN_ID
    logger = typed_group(cfg, "logger")
    if logger.backend != "wandb" or not id_file.is_file():
        return None
    mode = wandb_mode(logger)
    if mode == "disabled":
        return None
    import wandb

    run_id = id_file.read_text().strip()
    name = f"policy-{run_id}"
    try:
        with wandb.init(project=logger.project, entity=logger.entity, dir=str(run_dir), id=run_id, resume="allow",
                        mode=mode, job_type="export") as run:
            artifact = wandb.Artifact(name, type="policy", metadata=metadata)
            artifact.add_dir(str(folder))
            run.log_artifact(artifact)
    except wandb.errors.Error as err:  # the policy folder is written and checked: W&B's failure costs only the artifact
        print(f"WARNING: W&B: {folder} was not logged to W&B run {run_id}: {type(err).__name__}: {err}", flush=True)
        return None
    return name


class MetricsLogger:
    """One JSON object per iteration into metrics.jsonl (flushed), mirrored to the backend."""

    def __init__(self, run_dir: Path, cfg: LoggerConfig, resolved: DictConfig, resume: bool) -> None:
        self.run_dir, self.cfg = run_dir, cfg
        self.path = run_dir / "metrics.jsonl"
        self._file = open_run_file(self.path, "a" if resume else "w")
        self._csv_path = run_dir / "metrics.csv"
        if not resume:  # a fresh run's CSV starts empty too (one a killed run left before its first checkpoint)
            self._csv_path.unlink(missing_ok=True)
        elif cfg.backend == "csv" and not self._csv_path.exists():  # csv chosen on resume: the rows so far first
            rows = read_metrics(run_dir)
            if rows:
                write_csv(self._csv_path, rows)
        self._videos: dict[str, str] = {}  # key -> video path relative to the run folder, for the next line
        self._wandb = WandbRun(run_dir, cfg, resolved, resume) if cfg.backend == "wandb" else None

    def log(self, metrics: dict[str, Any]) -> None:
        """One metrics line (with the videos given since the last one) into metrics.jsonl and the backend."""
        row = {**metrics, **self._videos}
        self._videos = {}
        with disk_full_named(self.path):
            self._file.write(json.dumps(row) + "\n")
            self._file.flush()
        if self._wandb is not None:
            self._wandb.log(row)
        if self.cfg.backend == "csv":
            with disk_full_named(self._csv_path):
                self._write_csv(row)

    def _write_csv(self, metrics: dict[str, float]) -> None:
        """Appends a row; a key the header lacks (eval/..., the first losses) rewrites the file whole
        with the wider header (temp file + rename), so no column is ever dropped."""
        path = self._csv_path
        header: list[str] = []
        if path.exists():
            with path.open(newline="") as f:
                header = next(csv.reader(f), [])
        missing = [k for k in metrics if k not in header]
        if missing and header:  # the wider header: the file rewritten whole, this row with it
            with path.open(newline="") as f:
                rows = list(csv.DictReader(f))
            write_csv(path, [*rows, metrics])
            return
        with open_run_file(path, "a") as f:
            writer = csv.DictWriter(f, fieldnames=header + missing, extrasaction="ignore")
            if not header:
                writer.writeheader()
            writer.writerow(metrics)

    def log_video(self, path: Path, key: str = "eval/video") -> None:
        """The video ``path`` (an mp4 in the run folder) goes with the next metrics line under ``key``."""
        try:
            self._videos[key] = str(Path(path).resolve().relative_to(self.run_dir.resolve()))
        except ValueError:  # a video outside the run folder: its absolute path
            self._videos[key] = str(Path(path).resolve())

    def finish_training(self, checkpoint: Path) -> None:
        """A training's end: the W&B run's summary and its last checkpoint (:meth:`WandbRun.finish_training`)."""
        if self._wandb is not None:
            self._wandb.finish_training(checkpoint)

    def close(self) -> None:
        self._file.close()
        if self._wandb is not None:
            self._wandb.close()
