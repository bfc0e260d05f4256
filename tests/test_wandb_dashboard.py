"""The W&B dashboard of a training, read back from its offline run with W&B's own reader of the transaction log
(``wandb leet inspect --json``): a resume from an earlier checkpoint leaves a W&B history equal to metrics.jsonl,
the evaluation video plays in real time, the summary holds the final figures, the last checkpoint is an artifact
of type "model"; the mode comes from W&B's own settings and login, never from a credentials file we parse."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from platform.learning.checkpoint import list_checkpoints
from platform.learning.evaluation import video_stride
from platform.learning.logging import WANDB_RUN_ID, final_summary, log_policy_artifact, run_tags
from platform.learning.trainer import read_metrics, train
from tests.test_train_loop import TINY

REPO = Path(__file__).resolve().parents[1]
POLICY_HZ = 100.0  # the Go1 env's policy rate (4 physics steps of 2.5 ms)
VIDEO_STEPS = 10  # policy steps per evaluation video
# 4 iterations of 4 envs x 8 steps, a checkpoint each; evaluation and a video at iterations 2 and 4
ARGS = [*TINY, "+exp=locomotion", "logger=wandb", "trainer.total_frames=128", "trainer.keep_checkpoints=4",
        "trainer.max_minutes=null", "trainer.learning_curve=false", "trainer.eval_every=2", "trainer.eval_envs=2",
        "trainer.eval_steps=10", "logger.video_every=2", f"logger.video_steps={VIDEO_STEPS}", "logger.video_width=64",
        "logger.video_height=48"]


def _cfg(overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=overrides)


def wandb_records(run_dir: Path, run_id: str) -> list[dict]:
    """The records of the offline W&B run ``run_id`` in ``run_dir``/wandb (each of its starts: one transaction log,
    run-<id>.wandb), read by W&B's reader, in the order they were written."""
    records = []
    for path in sorted(run_dir.glob(f"wandb/offline-run-*-{run_id}/run-{run_id}.wandb")):
        out = subprocess.run([sys.executable, "-m", "wandb", "leet", "inspect", "--json", str(path)],
                             capture_output=True, text=True, timeout=120, check=True)
        records += [json.loads(line) for line in out.stdout.splitlines() if line.strip()]
    assert records, f"no W&B run {run_id} under {run_dir}/wandb"
    return records


def history(records: list[dict]) -> dict[int, dict]:
    """{step: the history row logged at that step} (W&B accumulates what one step logs)."""
    rows: dict[int, dict] = {}
    for r in records:
        if r["type"] == "history":
            rows.setdefault(int(r["history"]["step"]["num"]), {}).update(r["history"]["item"])
    return rows


def summary(records: list[dict]) -> dict:
    out: dict = {}
    for r in records:
        if r["type"] == "summary":
            out.update(r["summary"].get("update", {}))
    return out


@pytest.fixture(scope="module")
def resumed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str]:
    """(run folder, the first W&B run id, the W&B run id after the resume): 4 iterations trained, the checkpoints
    of iterations 3 and 4 then lost, and ``resume=`` going on from iteration 2 (iterations 3 and 4 done again)."""
    tmp = tmp_path_factory.mktemp("dashboard")
    with pytest.MonkeyPatch.context() as env:
        for name in ("WANDB_DATA_DIR", "WANDB_CACHE_DIR", "WANDB_CONFIG_DIR"):  # W&B's staging and caches: here
            env.setenv(name, str(tmp / name.lower()))
        run_dir = train(_cfg(ARGS), run_dir=tmp / "run")
        first = (run_dir / WANDB_RUN_ID).read_text()
        for path in list_checkpoints(run_dir)[2:]:
            path.unlink()
        train(_cfg([f"resume={run_dir}"]))
    return run_dir, first, (run_dir / WANDB_RUN_ID).read_text()


@pytest.fixture(scope="module")
def logs(resumed: tuple[Path, str, str]) -> tuple[list[dict], list[dict]]:
    """The records of the W&B run before the resume and of the one after it."""
    run_dir, first, second = resumed
    return wandb_records(run_dir, first), wandb_records(run_dir, second)


def test_after_a_resume_the_wandb_history_is_metrics_jsonl(resumed: tuple[Path, str, str],
                                                         logs: tuple[list[dict], list[dict]]) -> None:
    run_dir, first, second = resumed
    metrics = read_metrics(run_dir)
    assert [m["iteration"] for m in metrics] == [1, 2, 3, 4]
    before, after = history(logs[0]), history(logs[1])
    assert second != first and sorted(before) == [1, 2, 3, 4]  # the first run keeps what it logged
    assert sorted(after) == [m["iteration"] for m in metrics]  # no gap, no step twice
    for m in metrics:
        row = after[m["iteration"]]
        numbers = {k: v for k, v in m.items() if isinstance(v, (int, float))}
        assert {k: row[k] for k in numbers} == pytest.approx(numbers, rel=1e-12), m["iteration"]
    for step in (3, 4):  # the iterations done again are the new ones, not the lost ones: their own timings
        # (iteration_s: unrounded perf_counter seconds, which two runs of an iteration never share; wall_s is
        # rounded to ms, and a redone iteration can take the same ms)
        assert after[step]["iteration_s"] == pytest.approx(metrics[step - 1]["iteration_s"], rel=1e-12)
        assert after[step]["iteration_s"] != before[step]["iteration_s"]
    run = next(r["run"] for r in logs[1] if r["type"] == "run")
    assert run["notes"] == f"resumed training; replaces W&B run {first}; iterations 1-2 logged again from metrics.jsonl"


def test_the_evaluation_video_plays_in_real_time(resumed: tuple[Path, str, str],
                                                logs: tuple[list[dict], list[dict]]) -> None:
    import imageio.v2 as imageio

    run_dir, _, second = resumed
    rows = history(logs[1])
    (wandb_dir,) = run_dir.glob(f"wandb/offline-run-*-{second}")
    for step in (2, 4):  # iteration 2's video logged again from videos/, iteration 4's logged as it was made
        assert read_metrics(run_dir)[step - 1]["eval/video"] == f"videos/iter_{step:06d}.mp4"
        logged = wandb_dir / "files" / rows[step]["eval/video.path"]  # the reader flattens a media item
        reader = imageio.get_reader(logged)
        frames, fps = reader.count_frames(), reader.get_meta_data()["fps"]
        assert fps == POLICY_HZ / video_stride(POLICY_HZ) == 100.0  # written at the rate the frames were rendered
        assert frames / fps == pytest.approx(VIDEO_STEPS / POLICY_HZ)  # 10 policy steps: 0.1 s


def test_the_summary_holds_the_final_figures_and_the_checkpoint_is_an_artifact(
        resumed: tuple[Path, str, str], logs: tuple[list[dict], list[dict]]) -> None:
    run_dir, _, second = resumed
    records = logs[1]
    last = read_metrics(run_dir)[-1]
    held = summary(records)
    assert held["final/iteration"] == 4 and held["final/frames"] == 128 and held["final/eval_iteration"] == 4
    assert held["final/eval/weights"] == last["eval/weights"]  # the weights the figures are of
    for key in ("eval/joint_rmse_rad", "eval/fall_rate"):
        assert held[f"final/{key}"] == pytest.approx(last[key])
    (artifact,) = [r["artifact"] for r in records if r["type"] == "artifact"]
    assert (artifact["type"], artifact["name"]) == ("model", f"model-{second}")
    assert [c["path"] for c in artifact["manifest"]["contents"]] == ["ckpt_000004.pt"]
    metrics = {r["metric"].get("name") or r["metric"].get("glob_name"): r["metric"] for r in records if r["type"] == "metric"}
    assert {"frames", "wall_s"} <= set(metrics) and metrics["*"]["step_metric"] == "frames"  # the x axes


def test_run_tags_are_the_experiment_and_the_overrides() -> None:
    overrides = ["+exp=multi_skill", "trainer.max_minutes=30", "hydra.run.dir=runs/x", "hydra/launcher=slurm",
                 "seed=1", "seed=1", "motion.mocap_dir=" + "d" * 80]
    assert run_tags(overrides) == ["multi_skill", "trainer.max_minutes=30", "seed=1", ("motion.mocap_dir=" + "d" * 80)[:64]]


def test_final_summary_takes_each_family_from_its_last_round() -> None:
    rows = [{"iteration": 1, "frames": 32, "wall_s": 1.0, "reward": 0.1},
            {"iteration": 2, "frames": 64, "wall_s": 2.0, "reward": 0.2, "eval/fall_rate": 0.5, "eval/weights": "live",
             "eval/video": "videos/iter_000002.mp4"},
            {"iteration": 3, "frames": 96, "wall_s": 3.0, "reward": 0.3, "skills/kick_success_rate": 0.25,
             "eval/weights": "ema"}]
    assert final_summary(rows) == {
        "final/iteration": 3, "final/frames": 96, "final/wall_s": 3.0, "final/reward": 0.3,
        "final/eval/fall_rate": 0.5, "final/eval/weights": "live", "final/eval_iteration": 2,  # iteration 3: skills only
        "final/skills/kick_success_rate": 0.25, "final/skills_iteration": 3}


def test_video_stride_keeps_the_frame_rate_at_most_100() -> None:
    assert [video_stride(hz) for hz in (50.0, 100.0, 200.0, 250.0)] == [1, 1, 2, 3]  # 50, 100, 100, 83.3 fps


def _mode(tmp_path: Path, **env: str) -> str:
    """platform.learning.logging.wandb_mode (logger.mode null) in a fresh process whose home is ``tmp_path``
    (no credentials file there) and whose W&B environment is only ``env``."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith("WANDB_")}
    clean.update(HOME=str(tmp_path), WANDB_CONFIG_DIR=str(tmp_path / ".config"), WANDB_SILENT="true", **env)
    code = ("from envs.config import compose_config; from platform.learning.config import typed_group; "
            "from platform.learning.logging import wandb_mode; print(wandb_mode(typed_group(compose_config(), 'logger')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env={**clean, "PYTHONPATH": str(REPO)},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()[-1]


def test_the_mode_is_what_wandb_settings_and_login_say(tmp_path: Path) -> None:
    key = "0123456789abcdef0123456789abcdef01234567"  # an API key's form; never sent (no verification, silent)
    assert _mode(tmp_path) == "offline"  # no login: offline, no prompt
    assert _mode(tmp_path, WANDB_API_KEY=key) == "online"  # W&B finds credentials
    assert _mode(tmp_path, WANDB_API_KEY=key, WANDB_MODE="disabled") == "disabled"
    subprocess.run([sys.executable, "-m", "wandb", "offline"], cwd=tmp_path, capture_output=True, timeout=120, check=True,
                   env={**os.environ, "HOME": str(tmp_path), "WANDB_CONFIG_DIR": str(tmp_path / ".config")})
    assert _mode(tmp_path, WANDB_API_KEY=key) == "offline"  # `wandb offline` in this folder wins over the key


def test_an_exported_policy_is_an_artifact_of_its_run_and_needs_no_wandb_run(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WANDB_DATA_DIR", str(tmp_path / "wandb_data"))
    policy = tmp_path / "policy"
    policy.mkdir()
    (policy / "policy.json").write_text("{}")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    assert log_policy_artifact(run_dir, policy, _cfg(["logger=wandb"]), {}) is None  # no W&B run: nothing logged
    assert log_policy_artifact(run_dir, policy, _cfg(["logger=csv"]), {}) is None
    assert not (run_dir / "wandb").exists()
    (run_dir / WANDB_RUN_ID).write_text("abcd1234")
    assert log_policy_artifact(run_dir, policy, _cfg(["logger=wandb"]), {"iteration": 7}) == "policy-abcd1234"
    (artifact,) = [r["artifact"] for r in wandb_records(run_dir, "abcd1234") if r["type"] == "artifact"]
    assert artifact["type"] == "policy" and [c["path"] for c in artifact["manifest"]["contents"]] == ["policy.json"]
    metadata = artifact["metadata"]
    assert (json.loads(metadata) if isinstance(metadata, str) else metadata) == {"iteration": 7}
