"""Bad input to a training, table by table, each case ending in its named error or its safe recovery.

Configs are validated before anything is built or written (ranges, finiteness, mandatory values, paths); Hydra's
own errors and ours print one line; a resume applies the overrides it can and refuses the rest by name; a run
folder's files survive a torn line, an empty config, a planted link, leftover temp files, a full disk and a kill.
Two trainings on one folder: tests/test_train_lock.py (the second refused, the first's files intact).
"""

from __future__ import annotations

import errno
import json
import os
import random
import shutil
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from envs.config import ConfigError as EnvConfigError
from platform.bench import faults
from platform.cli import hydra_entry
from platform.learning import checkpoint as ckpt
from platform.learning.config import ConfigError
from platform.learning.logging import RunFileError, read_metrics, truncate_metrics
from platform.learning.resume import stored_config
from platform.learning.trainer import TrainingDiverged, default_env_factory, plan_training, train
from tests.test_train_loop import TINY

REPO = Path(__file__).resolve().parents[1]
LOCO = [*TINY, "+exp=locomotion", "logger=none", "trainer.learning_curve=false"]
FINITE = "every numeric setting must be a finite number"


def _compose(overrides: list[str]):  # noqa: ANN202 (DictConfig)
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=overrides)


def _cfg(*overrides: str):  # noqa: ANN202 (DictConfig)
    return _compose([*LOCO, *overrides])


# --- configs: each bad value refused by name before anything is built or written -------------------------------
BAD_CONFIGS = [
    (["algo.gamma=nan"], f"algo.gamma=nan: {FINITE}"),
    (["algo.gamma=0"], r"algo.gamma=0.0 must be in \(0, 1\]"),
    (["algo.gamma=1.5"], r"algo.gamma=1.5 must be in \(0, 1\]"),
    (["algo.lmbda=-0.1"], r"algo.lmbda=-0.1 must be in \[0, 1\]"),
    (["algo.clip_epsilon=0"], "algo.clip_epsilon=0.0 must be > 0"),
    (["algo.lr=inf"], f"algo.lr=inf: {FINITE}"),
    (["algo.lr=0"], "algo.lr=0.0 must be > 0"),
    (["algo.lr_min=0.1", "algo.lr_max=0.01"], "algo.lr_min=0.1 must be <= algo.lr_max=0.01"),
    (["algo.lr=0.5"], r"algo.lr=0.5 must be in \[algo.lr_min, algo.lr_max\]"),
    (["algo.epochs=0"], "algo.epochs=0 must be > 0"),
    (["algo.minibatches=0"], "algo.minibatches=0 must be > 0"),
    (["algo.entropy_coeff=-1"], "algo.entropy_coeff=-1.0 must be >= 0"),
    (["task.reward.r_v.weight=nan"], f"task.reward.r_v.weight=nan: {FINITE}"),
    (["task.reward.r_j.weight=inf"], f"task.reward.r_j.weight=inf: {FINITE}"),
    (["task.reward.r_h.weight=-1"], "task.reward.r_h.weight must be >= 0"),
    (["task.reward.r_tau.mix=2"], r"task.reward.r_tau.mix must be in \[0, 1.0\], got 2.0"),
    (["task.termination.min_height=nan"], f"task.termination.min_height=nan: {FINITE}"),
    (["task.termination.max_tilt=-inf"], f"task.termination.max_tilt=-inf: {FINITE}"),
    (["task.termination.max_tilt=0"], r"task.termination.max_tilt must be in \(0, pi\] \(rad\), got 0.0"),
    (["task.termination.max_joint_error=-1"], "task.termination.max_joint_error must be > 0, got -1.0"),
    (["task.termination.min_height=-0.1"], "task.termination.min_height must be >= 0"),
    (["task.action_scale=0"], "task.action_scale must be > 0"),
    (["task.action_scale=inf"], f"task.action_scale=inf: {FINITE}"),
    (["robot.kp=nan"], f"robot.kp=nan: {FINITE}"),
    (["randomization.mass_std=nan"], f"randomization.mass_std=nan: {FINITE}"),
    (["env.num_envs=0"], "env.num_envs must be >= 1"),
    (["trainer.total_frames=0"], "trainer.total_frames=0 must be > 0"),
    (["trainer.rollout_steps=0"], "trainer.rollout_steps=0 must be > 0"),
    (["trainer.max_minutes=-1"], r"trainer.max_minutes=-1.0 must be > 0 \(or null\)"),
    (["trainer.max_skipped_iterations=0"], "trainer.max_skipped_iterations=0 must be > 0"),
    (["trainer.eval_every=-1"], "trainer.eval_every=-1 must be >= 0"),
    (["trainer.rollout_steps=abc"], "trainer.rollout_steps: Value 'abc' of type 'str' could not be converted to Integer"),
    (["+trainer.foo=1"], "trainer.foo: unknown key; allowed keys: total_frames, max_minutes"),
    (["trainer.max_minutes=???"], r"trainer.max_minutes is mandatory and has no value \(\?\?\?\)"),
    (["trainer.total_frames="], "trainer.total_frames: Value '' of type 'str' could not be converted to Integer"),
    (["trainer.skill_weights=3"], r"trainer.skill_weights: Cannot assign int to Dict\[str, float\]"),
    (["algo.epochs=1.5"], "algo.epochs: Value '1.5' of type 'float' could not be converted to Integer"),
    (["env.num_envs=abc"], "env.num_envs: Value 'abc' of type 'str' could not be converted to Integer"),
    (["model.name=gru"], r"model.name='gru' is not allowed; choose one of \['lstm', 'mlp'\]"),
    (["model.hidden_size=0"], "model.hidden_size=0 must be > 0"),
    (["logger.video_steps=0"], "logger.video_steps=0 must be > 0"),
    (["reference.horizon=0"], r"reference.horizon must be in \[1, reference.pad_to=32\]"),
    (["seed=-1"], "seed=-1 must be an integer >= 0"),
    (["motion=mocap"], r"motion=mocap needs motion.mocap_dir \(a folder of \*_joint_pos.txt dog captures\)"),
    (["motion=mocap", "motion.mocap_dir=/no/such/captures"], "motion.mocap_dir=/no/such/captures: no such folder"),
    (["robot.mjcf=/no/such/go1.xml"], "robot.mjcf=/no/such/go1.xml: no such file"),
]


@pytest.mark.parametrize(("overrides", "error"), BAD_CONFIGS, ids=[" ".join(o) for o, _ in BAD_CONFIGS])
def test_a_bad_config_is_refused_by_name_before_anything_is_written(overrides: list[str], error: str,
                                                                   tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    with pytest.raises((ConfigError, EnvConfigError), match=error) as err:
        train(_cfg(*overrides), run_dir=run_dir)
    assert "\n" not in str(err.value)
    assert not run_dir.exists()  # no lock, no config.yaml, nothing


# --- the command line: one line, no traceback, Hydra's own errors too --------------------------------------------
COMMAND_LINE = [
    ("trainer.foo=1", "trainer.foo: unknown key; allowed keys: total_frames, "),  # Hydra's composition
    ("task.reward.r_q.weight=1", "task.reward.r_q: unknown key; allowed keys: r_v, r_h, r_b, r_tau, r_j"),
    ("motion=nope", "Could not find 'motion/nope'; available: default, mocap, retarget"),
    ("trainer.x=[1", "override 'trainer.x=[1' does not parse"),
    ("algo.gamma=nan", f"algo.gamma=nan: {FINITE}"),  # ours, before Hydra makes the run folder
    ("motion=mocap", "motion=mocap needs motion.mocap_dir"),
]


@pytest.mark.parametrize(("override", "error"), COMMAND_LINE, ids=[o for o, _ in COMMAND_LINE])
def test_the_command_line_says_a_bad_config_in_one_line(override: str, error: str, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from platform import train as entry

    monkeypatch.delenv("PLATFORM_TRACEBACK", raising=False)
    monkeypatch.setattr(sys, "argv", ["platform.train", *LOCO, override, f"hydra.run.dir={tmp_path / 'run'}"])
    with pytest.raises(SystemExit) as exit_:
        hydra_entry(entry.PROG, entry.main, entry.ERRORS)
    message = str(exit_.value.code)
    assert message.startswith("python -m platform.train: error: ") and error in message and "\n" not in message
    assert "HYDRA_FULL_ERROR" not in os.environ  # set for the call only
    assert not (tmp_path / "run").exists()


def test_the_real_command_prints_one_line_and_exits_non_zero(tmp_path: Path) -> None:
    import subprocess

    out = subprocess.run([sys.executable, "-m", "platform.train", "trainer.foo=1", f"hydra.run.dir={tmp_path / 'run'}"],
                         cwd=REPO, capture_output=True, text=True, timeout=300, env={**os.environ, "PLATFORM_TRACEBACK": ""})
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [out.stderr.strip()]
    assert "trainer.foo: unknown key" in out.stderr


def test_evaluate_and_bench_say_bad_input_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from platform.bench.__main__ import main as bench
    from platform.evaluate import main as evaluate

    monkeypatch.delenv("PLATFORM_TRACEBACK", raising=False)
    cases = [(lambda: evaluate(["num_envs=nan"]), f"python -m platform.evaluate: error: num_envs=nan: {FINITE}"),
             (lambda: evaluate(["runs=[/no/such/run]"]), "runs[0]=/no/such/run: no such run folder"),
             (lambda: evaluate(["nmu_envs=3"]), "nmu_envs: unknown key; allowed keys: predictability, runs"),
             (lambda: bench(["train", "--iterations", "1", "algo.gamma=2"]),
              r"python -m platform.bench train: error: algo.gamma=2.0 must be in (0, 1]"),
             (lambda: bench(["train", "trainer.foo=1"]), "trainer.foo: unknown key; allowed keys: total_frames")]
    for call, error in cases:
        with pytest.raises(SystemExit) as exit_:
            call()
        assert error in str(exit_.value.code) and "\n" not in str(exit_.value.code)


# --- resume: applied where sound, refused by name, never dropped -----------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (2 iterations, a checkpoint each)."""
    return train(_cfg(), run_dir=tmp_path_factory.mktemp("tiny") / "run")


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to, symlinks=True)
    return to


REFUSED_ON_RESUME = ["model.hidden_size=32", "reference.horizon=8", "env.num_envs=8", "task.reward.r_v.weight=0.5",
                     "algo.gamma=0.9", "trainer.rollout_steps=16", "randomization=none", "seed=1", "+exp=kick"]


@pytest.mark.parametrize("override", REFUSED_ON_RESUME)
def test_a_resume_refuses_by_name_what_would_make_it_another_run(override: str, tiny_run: Path) -> None:
    before = {p: p.read_bytes() for p in tiny_run.rglob("*") if p.is_file()}
    key = override.lstrip("+").split("=")[0]
    with pytest.raises(ConfigError, match=rf"^resume={tiny_run}: .*{key}.* cannot be applied \(the run has "):
        train(_compose([f"resume={tiny_run}", override]), overrides=[override])
    assert {p: p.read_bytes() for p in tiny_run.rglob("*") if p.is_file()} == before  # config.yaml as it was


def test_an_auto_resume_refuses_a_changed_model_by_name(tiny_run: Path, tmp_path: Path) -> None:
    run = _copy(tiny_run, tmp_path / "run")
    with pytest.raises(ConfigError, match=r"model.hidden_size=32 cannot be applied \(the run has model.hidden_size=64\)"):
        train(_cfg("model.hidden_size=32"), run_dir=run)


def test_a_resume_applies_its_budget_and_logging_cleans_temp_files_and_keeps_its_files_in_step(
        tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = _copy(tiny_run, tmp_path / "run")
    left = [run / "checkpoints" / ".ckpt_000003.pt.k1ll3d.pt.tmp", run / ".metrics.jsonl.k1ll3d.tmp"]
    for path in left:  # what a killed writer leaves
        path.write_bytes(b"half")
    with (run / "metrics.jsonl").open("a") as f:
        f.write('{"iteration": 3, "fra')  # a line torn by a kill
    train(_cfg(f"resume={run}", "trainer.total_frames=96", "logger=csv"),
          overrides=["trainer.total_frames=96", "logger=csv"])
    out = capsys.readouterr().out
    assert "removed 2 temp file(s)" in out and "torn last line" in out
    assert not any(p.exists() for p in left)
    assert [m["iteration"] for m in read_metrics(run)] == [1, 2, 3]  # contiguous, the torn line replaced
    import csv

    with (run / "metrics.csv").open() as f:  # csv chosen on resume: it starts from the rows so far
        assert [int(r["iteration"]) for r in csv.DictReader(f)] == [1, 2, 3]
    stored = stored_config(run)
    assert stored.trainer.total_frames == 96 and stored.logger.backend == "csv"  # the run as it went on
    assert stored.model.hidden_size == 64 and ckpt.list_checkpoints(run)[-1].name == "ckpt_000003.pt"


# --- a run folder's files: named errors and safe recoveries -----------------------------------------------------
def _metrics(path: Path, lines: list[str]) -> None:
    path.write_text("".join(line + "\n" for line in lines))


RUN_FILES = [
    ("torn last line", ['{"iteration": 1}', '{"iteration": 2}', '{"iter'], [1, 2], None),
    ("duplicates and disorder", ['{"iteration": 1}', '{"iteration": 2, "a": 0}', '{"iteration": 2, "a": 1}',
                                 '{"iteration": 4}', '{"iteration": 3}'], [1, 2, 3], None),
    ("a corrupt line before the last", ['{"iteration": 1}', "garbage", '{"iteration": 2}'], None,
     r"metrics.jsonl:2 is no metrics line"),
    ("a line without an iteration", ['{"iteration": 1}', '{"frames": 3}', '{"iteration": 2}'], None,
     r"metrics.jsonl:2 is no metrics line"),
]


@pytest.mark.parametrize(("case", "lines", "kept", "error"), RUN_FILES, ids=[c[0] for c in RUN_FILES])
def test_metrics_are_cut_back_to_the_checkpoint_or_refused_by_line(case: str, lines: list[str], kept: list[int] | None,
                                                                   error: str | None, tmp_path: Path) -> None:
    _metrics(tmp_path / "metrics.jsonl", lines)
    (tmp_path / "metrics.csv").write_text("iteration\n9\n")
    if error is not None:
        with pytest.raises(RunFileError, match=error):
            truncate_metrics(tmp_path, 3)
        return
    rows = truncate_metrics(tmp_path, 3)
    assert [r["iteration"] for r in rows] == [r["iteration"] for r in read_metrics(tmp_path)] == kept
    assert (tmp_path / "metrics.csv").read_text().splitlines()[1:len(kept) + 1][0].startswith("1")
    if case == "duplicates and disorder":
        assert rows[1]["a"] == 1  # the later line of a repeated iteration (the resumed run's)


@pytest.mark.parametrize("content", ["", "{}\n", "a: [\n"], ids=["empty", "empty mapping", "not yaml"])
def test_an_empty_or_broken_config_yaml_is_recovered_from_the_checkpoint(content: str, tiny_run: Path, tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture) -> None:
    run = _copy(tiny_run, tmp_path / "run")
    (run / "config.yaml").write_text(content)
    cfg, resuming = plan_training(_cfg(f"resume={run}"), run, [], announce=True)
    assert resuming and cfg.model.hidden_size == 64 and cfg.trainer.total_frames == 64
    assert "the run's config is taken from its checkpoint ckpt_000002.pt" in capsys.readouterr().out


def test_a_folder_without_config_or_checkpoint_is_no_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=rf"resume={tmp_path}: .*config.yaml is missing and the folder holds no checkpoint"):
        train(_cfg(f"resume={tmp_path}"))


@pytest.mark.parametrize("name", ["metrics.jsonl", "config.yaml"])
def test_a_run_file_planted_as_a_link_is_refused_and_its_target_untouched(name: str, tiny_run: Path,
                                                                          tmp_path: Path) -> None:
    run = _copy(tiny_run, tmp_path / "run")
    target = tmp_path / "elsewhere.txt"
    target.write_text("precious\n")
    if name == "config.yaml":
        shutil.copy(run / name, target)
    saved = target.read_bytes()
    (run / name).unlink()
    (run / name).symlink_to(target)
    with pytest.raises(RunFileError, match=rf"{run / name} is a symbolic link \(to {target}\)"):
        train(_cfg(f"resume={run}", "trainer.total_frames=96"), overrides=["trainer.total_frames=96"])
    assert target.read_bytes() == saved


def test_a_full_disk_during_a_checkpoint_says_so_and_keeps_the_older_ones(tiny_run: Path, tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    run = _copy(tiny_run, tmp_path / "run")
    before = {p.name: p.read_bytes() for p in ckpt.list_checkpoints(run)}
    state, _ = ckpt.load_checkpoint(run)
    save = torch.save

    def to_a_full_disk(obj, f):  # noqa: ANN001, ANN202 (the write goes to /dev/full: the kernel's ENOSPC)
        with open("/dev/full", "wb") as full:
            save(obj, full)

    monkeypatch.setattr(ckpt.torch, "save", to_a_full_disk)
    path = run / "checkpoints" / "ckpt_000003.pt"
    with pytest.raises(ckpt.CheckpointError, match=rf"checkpoint {path}: no space left on the device \(ENOSPC\)"):
        ckpt.save_checkpoint(run, state, 3, keep=2)
    assert {p.name: p.read_bytes() for p in ckpt.list_checkpoints(run)} == before
    assert not list((run / "checkpoints").glob(".*"))  # the temp file removed
    assert errno.ENOSPC == 28


# --- a diverged training stops by name instead of spending its budget --------------------------------------------
def test_a_run_whose_updates_are_all_skipped_stops_with_a_named_error(tmp_path: Path) -> None:
    from torchrl.envs import RewardScaling

    def nan_rewards(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202 (every reward NaN: every gradient non-finite)
        return default_env_factory(*args, **kwargs).append_transform(RewardScaling(loc=0.0, scale=float("nan")))

    cfg = _cfg("trainer.total_frames=100000", "trainer.checkpoint_every=100", "trainer.max_skipped_iterations=2",
               "trainer.overlap=false")
    with pytest.raises(TrainingDiverged, match=r"at iteration 2: every PPO gradient step of iterations 1..2 was skipped"):
        train(cfg, run_dir=tmp_path / "run", env_factory=nan_rewards)
    assert [m["loss/skipped_share"] for m in read_metrics(tmp_path / "run")] == [1.0, 1.0]
    assert not ckpt.list_checkpoints(tmp_path / "run")


# --- bench learn --eval-only: its overrides applied or refused ---------------------------------------------------
def test_eval_only_overrides_are_applied_or_refused_by_name(tiny_run: Path) -> None:
    from platform.bench.learn import with_overrides

    other = REPO / "envs" / "go1" / "go1.xml"
    run = with_overrides(ckpt.load_run(tiny_run), [f"robot.mjcf={other}", "randomization=none"])
    assert run.cfg.robot.mjcf == str(other) and run.cfg.randomization.name == "none"
    with pytest.raises(ConfigError, match=r"robot.mjcf=/no/such.xml: no such file"):
        with_overrides(ckpt.load_run(tiny_run), ["robot.mjcf=/no/such.xml"])
    with pytest.raises(ConfigError, match=r"--eval-only .*model.hidden_size=32 cannot be applied"):
        with_overrides(ckpt.load_run(tiny_run), ["model.hidden_size=32"])


# --- SIGKILL, then resume: the files stay contiguous, no temp file is left ---------------------------------------
def test_sigkill_during_a_checkpoint_write_then_resume_keeps_metrics_contiguous(tmp_path: Path) -> None:
    run = tmp_path / "run"
    victim = faults.start(*faults.TINY, f"hydra.run.dir={run}")
    kill = faults.kill_when(victim, run, "checkpoint", random.Random(1), timeout_s=300)
    assert kill["killed"], victim.stdout.read()[-2000:]
    assert ckpt.list_checkpoints(run), "killed before the first checkpoint"
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=[f"resume={run}"])
    train(cfg, overrides=[])
    assert faults.check_folder(run, faults.ITERATIONS) == {
        "jsonl_contiguous": True, "csv_contiguous": True, "last_checkpoint": True, "no_temp_files": True}
    assert json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])["frames"] == 32 * faults.ITERATIONS


def test_disk_full_while_writing_metrics_names_the_file(tmp_path: Path) -> None:
    """A full device under metrics.jsonl is one named error (DiskFull, which platform.train prints as one line)."""
    from omegaconf import OmegaConf  # noqa: PLC0415

    from platform.files import DiskFull  # noqa: PLC0415
    from envs.config import compose_config  # noqa: PLC0415
    from platform.learning.config import typed_group  # noqa: PLC0415
    from platform.learning.logging import MetricsLogger  # noqa: PLC0415

    logger = MetricsLogger(tmp_path, typed_group(compose_config(["logger=none"]), "logger"), OmegaConf.create({}), resume=False)

    class FullDevice:
        def write(self, text: str) -> int:
            raise OSError(errno.ENOSPC, "No space left on device")

        def flush(self) -> None: ...

        def close(self) -> None: ...

    logger._file = FullDevice()
    with pytest.raises(DiskFull, match=r"metrics\.jsonl: no space left on the device \(ENOSPC\)"):
        logger.log({"iteration": 1, "frames": 10})
