"""Every exp/ preset trains end to end for two tiny iterations on the real batched env, and the
run it leaves behind (metrics.jsonl, checkpoints, load_run, make_policy_env) is what a user reads."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import ExplorationType, set_exploration_type

from platform import keys
from platform.learning.checkpoint import CheckpointError, list_checkpoints, load_checkpoint, load_run, make_policy_env
from platform.learning.trainer import read_metrics, train

REPO = Path(__file__).resolve().parents[1]
TINY = ["env.num_envs=4", "env.threads=1", "trainer.rollout_steps=8", "trainer.total_frames=64",
        "trainer.checkpoint_every=1", "trainer.progress_bar=false", "algo.epochs=1", "algo.minibatches=2"]


def _cfg(overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=[*TINY, *overrides])


@pytest.mark.parametrize("exp", ["locomotion", "kick", "jump", "multi_skill", "horizon_sweep"])
def test_every_exp_trains_two_iterations(exp: str, tmp_path: Path) -> None:
    cfg = _cfg([f"+exp={exp}", "logger=none", "trainer.max_minutes=null"])
    run_dir = train(cfg, run_dir=tmp_path)
    metrics = read_metrics(run_dir)
    assert [m["iteration"] for m in metrics] == [1, 2]
    assert [m["frames"] for m in metrics] == [32, 64]  # 4 envs x 8 steps per iteration
    last = metrics[-1]
    for key in ("reward", "reward/r_v", "reward/r_h", "reward/r_b", "reward/r_tau", "reward/r_j",
                "loss/loss_objective", "loss/loss_critic", "loss/kl_approx", "loss/clip_fraction",
                "action_std", "frames_per_s"):
        assert key in last and last[key] == last[key], key  # present and not NaN
    assert 0.0 <= last["reward"] <= 1.0  # eq. (1): weights sum to 1, every term in [0, 1]
    assert last["action_std"] == pytest.approx(last["std_ceiling"], rel=1e-5) or last["action_std"] < last["std_ceiling"]
    assert [p.name for p in list_checkpoints(run_dir)] == ["ckpt_000001.pt", "ckpt_000002.pt"]
    assert (run_dir / "learning_curve.png").stat().st_size > 0  # drawn when the run ends (trainer.learning_curve)


def test_the_run_reloads_as_a_deterministic_policy(tmp_path: Path) -> None:
    run_dir = train(_cfg(["+exp=locomotion", "logger=csv", "trainer.eval_every=2", "trainer.eval_envs=2",
                          "trainer.eval_steps=10"]), run_dir=tmp_path)
    assert "eval/joint_rmse_rad" in read_metrics(run_dir)[-1]
    assert (run_dir / "metrics.csv").read_text().startswith("iteration,frames")
    run = load_run(run_dir)
    assert (run.iteration, run.frames) == (2, 64)
    # std schedule: at the end of the budget the ceiling is std_final = 0.1
    assert float(run.ac.std_head.ceiling) == pytest.approx(0.1)
    from platform.learning.sampler import load_training_clips

    clips = [c for c in load_training_clips(run.cfg) if c.skill == "locomotion"][:2]
    actions = []
    for _ in range(2):  # two fresh envs, same seed: the deterministic policy must act the same
        env = make_policy_env(run, clips, num_envs=2, seed=3, init="start", randomization="none")
        td = env.reset()
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(3):
                run.actor(td)
                actions.append(td[keys.ACTION].clone())
                _, td = env.step_and_maybe_reset(td)
    assert torch.equal(torch.stack(actions[:3]), torch.stack(actions[3:]))
    assert actions[0].shape == (2, 12)


def test_wandb_offline_run_with_an_evaluation_video(tmp_path: Path) -> None:
    run_dir = train(_cfg(["+exp=locomotion", "logger=wandb", "logger.mode=offline", "logger.video_every=2",
                          "logger.video_steps=10", "trainer.eval_envs=2"]), run_dir=tmp_path)
    import imageio.v2 as imageio

    frames = imageio.mimread(run_dir / "videos" / "iter_000002.mp4")
    assert len(frames) == 10 and frames[0].shape == (240, 320, 3)
    assert frames[0].std() > 5  # a rendered scene, not a blank image
    logged = list((run_dir / "wandb").glob("offline-run-*/files/media/videos/eval/*.mp4"))
    assert logged, "the video is logged to the W&B run"



def test_a_video_that_cannot_be_rendered_costs_the_videos_not_the_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                      caplog: pytest.LogCaptureFixture) -> None:
    import platform.learning.evaluation as evaluation

    def no_opengl(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise RuntimeError("an OpenGL platform library has not been loaded into this process")

    monkeypatch.setattr(evaluation, "render_frame", no_opengl)
    with caplog.at_level("WARNING", logger=evaluation.__name__):
        run_dir = train(_cfg(["+exp=locomotion", "logger=wandb", "logger.mode=offline", "logger.video_every=1",
                              "logger.video_steps=2", "trainer.eval_envs=2"]), run_dir=tmp_path)
    assert [m["iteration"] for m in read_metrics(run_dir)] == [1, 2]  # trained to its end
    assert [r.message for r in caplog.records if "videos:" in r.message] == [
        "videos: RuntimeError: an OpenGL platform library has not been loaded into this process; the run goes on "
        "without videos (check MUJOCO_GL=egl and ffmpeg)"]  # said once, not at every video_every
    assert not list(run_dir.glob("videos/*.mp4"))

def test_a_corrupt_checkpoint_falls_back_loudly(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run_dir = train(_cfg(["+exp=locomotion", "logger=none"]), run_dir=tmp_path)
    newest = list_checkpoints(run_dir)[-1]
    newest.write_bytes(b"not a checkpoint")
    state, path = load_checkpoint(run_dir)
    assert path.name == "ckpt_000001.pt" and state["iteration"] == 1
    assert "corrupt" in capsys.readouterr().out
    with pytest.raises(CheckpointError, match="ckpt_000002.pt"):
        load_checkpoint(run_dir, which="2")


def test_a_rerun_in_the_same_dir_resumes_it(tmp_path: Path) -> None:
    train(_cfg(["+exp=locomotion", "logger=none"]), run_dir=tmp_path)
    train(_cfg(["+exp=locomotion", "logger=none", "trainer.total_frames=96"]), run_dir=tmp_path)  # requeue, bigger budget
    assert [m["frames"] for m in read_metrics(tmp_path)] == [32, 64, 96]
    from platform.learning.config import ConfigError

    with pytest.raises(ConfigError, match="auto_resume"):
        train(_cfg(["+exp=locomotion", "logger=none", "trainer.auto_resume=false"]), run_dir=tmp_path)


@pytest.mark.parametrize(("model", "recurrent", "privileged"), [
    (["model=mlp", "model.privileged_critic=false"], False, False),
    (["model.critic=lstm", "model.privileged_critic=true"], True, True),
    (["model.critic=mlp", "model.privileged_critic=false"], True, False),
    ([], True, True),  # exp/locomotion's own: LSTM policy, privileged MLP critic
])
def test_model_options_train(model: list[str], recurrent: bool, privileged: bool, tmp_path: Path) -> None:
    run_dir = train(_cfg(["+exp=locomotion", "logger=none", *model]), run_dir=tmp_path)
    last = read_metrics(run_dir)[-1]
    assert last["frames"] == 64 and last["loss/loss_critic"] == last["loss/loss_critic"]
    run = load_run(run_dir)
    assert run.ac.recurrent == recurrent
    assert (run.ac.priv_norm is not None) == privileged


def test_bench_learn_eval_only_with_the_replay_baseline(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from platform.bench import learn

    run_dir = train(_cfg(["+exp=locomotion", "logger=none"]), run_dir=tmp_path)
    learn.main(["--eval-only", str(run_dir), "--episodes", "3", "--seconds", "0.3", "--replay-baseline",
                "--eval-skill", "locomotion"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["frames"] == 64 and result["episodes"] == 3 and result["eval_skill"] == "locomotion"
    for key in ("fall_rate", "velocity_rmse_mps", "joint_rmse_rad"):
        assert 0.0 <= result[key] < 10.0 and 0.0 <= result[f"replay_{key}"] < 10.0
    saved = json.loads((run_dir / "bench_learn_locomotion.json").read_text())  # full precision; printed: 4 digits
    assert saved.keys() == result.keys()
    assert all(saved[k] == pytest.approx(v, abs=1e-4) for k, v in result.items() if isinstance(v, float))
    assert (run_dir / "learning_curve.png").stat().st_size > 0
    assert result["protocol"] == "continue"
    # 4-second episodes: a transition runs on into its end state's loop; under clip-end it stops at its last frame
    lengths = {}
    for protocol in ("continue", "clip-end"):
        learn.main(["--eval-only", str(run_dir), "--episodes", "24", "--seconds", "4", "--eval-skill", "locomotion",
                    "--protocol", protocol])
        lengths[protocol] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["mean_episode_s"]
    assert lengths["continue"] > lengths["clip-end"] + 0.5
    assert (run_dir / "bench_learn_locomotion_clip-end.json").is_file()


def test_weight_average_is_saved_and_loads_as_the_policy(tmp_path: Path) -> None:
    # trainer.ema_decay=0.5 over 2 iterations: EMA = 0.5 * w1 + 0.5 * w2 (the first update copies w1)
    run_dir = train(_cfg(["+exp=locomotion", "logger=none", "trainer.ema_decay=0.5"]), run_dir=tmp_path)
    first, _ = load_checkpoint(run_dir, "1")
    last, _ = load_checkpoint(run_dir, "2")
    assert last["ema_updates"] == 2
    names = [n for n, _ in load_run(run_dir, weights="live").ac.modules().named_parameters()]
    moved = [n for n in names if not torch.equal(first["model"][n], last["model"][n])]
    assert moved, "the update moved some weights"
    for n in names:
        torch.testing.assert_close(last["model_ema"][n], 0.5 * first["model"][n] + 0.5 * last["model"][n])
    for n, v in last["model"].items():  # buffers (normalizer, std ceiling) are the live ones
        if n not in names:
            assert torch.equal(last["model_ema"][n], v), n
    assert load_run(run_dir).weights == "ema" and load_run(run_dir, weights="live").weights == "live"
    ema = dict(load_run(run_dir).ac.modules().named_parameters())
    assert torch.equal(ema[moved[0]], last["model_ema"][moved[0]])
    with pytest.raises(ValueError, match="weights"):
        load_run(run_dir, weights="best")


@pytest.mark.parametrize("overlap", [False, True])
def test_tail_average_is_the_mean_of_the_moving_average_from_swa_start_on(tmp_path: Path, overlap: bool) -> None:
    # 4 iterations of 32 frames, trainer.swa_start=0.5: the batches that bring training to 2/4, 3/4 and 4/4
    # of its frames are folded in, so the final tail average is the mean of checkpoints 2-4's EMA weights
    run_dir = train(_cfg(["+exp=locomotion", "logger=none", "trainer.total_frames=128", "trainer.keep_checkpoints=10",
                          "trainer.ema_decay=0.5", "trainer.swa_start=0.5", f"trainer.overlap={str(overlap).lower()}"]),
                    run_dir=tmp_path)
    states = [load_checkpoint(run_dir, str(i))[0] for i in (1, 2, 3, 4)]
    assert "model_swa" not in states[0] and [s["swa_updates"] for s in states[1:]] == [1, 2, 3]
    assert [m["swa_updates"] for m in read_metrics(run_dir)] == [0, 1, 2, 3]
    names = [n for n, _ in load_run(run_dir, weights="live").ac.modules().named_parameters()]
    swa = states[3]["model_swa"]
    for n in names:
        torch.testing.assert_close(swa[n], sum(s["model_ema"][n] for s in states[1:]) / 3)
    for n, v in states[3]["model"].items():  # buffers (normalizer, std ceiling) are the live ones
        if n not in names:
            assert torch.equal(swa[n], v), n
    assert any(not torch.equal(swa[n], states[3]["model_ema"][n]) for n in names)
    # evaluation loads the tail average where a checkpoint holds one, else the moving average
    assert load_run(run_dir).weights == "swa"
    loaded = dict(load_run(run_dir).ac.modules().named_parameters())
    assert all(torch.equal(loaded[n], swa[n]) for n in names)
    assert load_run(run_dir, "1").weights == "ema"
    with pytest.raises(CheckpointError, match="swa_start"):
        load_run(run_dir, "1", weights="swa")
    # the same average built after the fact from the stored checkpoints (python -m platform.evaluate average)
    from platform.evaluate import main as evaluate_main

    evaluate_main(["average", str(run_dir), "--from", "2", "--out", str(tmp_path / "avg")])
    after = load_run(tmp_path / "avg")
    assert (after.weights, after.iteration) == ("swa", 4)
    offline = dict(after.ac.modules().named_parameters())
    for n in names:
        torch.testing.assert_close(offline[n], swa[n])
    assert sorted(p.name for p in run_dir.glob("checkpoints/*.pt")) == [f"ckpt_00000{i}.pt" for i in (1, 2, 3, 4)]
    with pytest.raises(SystemExit, match="python -m platform.evaluate: error: .*new folder"):  # one line
        evaluate_main(["average", str(run_dir), "--from", "2", "--out", str(run_dir)])
    with pytest.raises(SystemExit, match="between iterations 7"):
        evaluate_main(["average", str(run_dir), "--from", "7", "--out", str(tmp_path / "none")])


def test_the_periodic_evaluation_runs_the_weights_a_checkpoint_would_load(tmp_path: Path) -> None:
    from platform.learning.trainer import Trainer

    evaluated = ["trainer.eval_every=1", "trainer.eval_envs=2", "trainer.eval_steps=10"]
    cfg = _cfg(["+exp=locomotion", "logger=none", "trainer.total_frames=128", "trainer.keep_checkpoints=10",
                "trainer.ema_decay=0.5", "trainer.swa_start=0.5", *evaluated])
    trainer = Trainer(cfg, tmp_path / "auto")
    trainer.run()
    metrics = read_metrics(tmp_path / "auto")
    # iteration 1: no tail average yet, so the moving average (what load_run(..., "1") loads); then the tail average
    assert [m["eval/weights"] for m in metrics] == ["ema", "swa", "swa", "swa"]
    assert [load_run(tmp_path / "auto", str(i)).weights for i in (1, 2, 3, 4)] == ["ema", "swa", "swa", "swa"]
    assert all(m["eval/joint_rmse_rad"] == m["eval/joint_rmse_rad"] for m in metrics)
    actor = trainer.evaluator.actor()
    params = dict(actor.named_parameters())
    swa = dict(zip(trainer.swa.names, trainer.swa.params))
    shared = [n for n in params if f"actor.{n}" in swa]
    assert shared and all(torch.equal(params[n], swa[f"actor.{n}"]) for n in shared)
    assert any(not torch.equal(params[n], dict(trainer.ac.actor.named_parameters())[n]) for n in shared)
    for (n, b), (_, live) in zip(actor.named_buffers(), trainer.ac.actor.named_buffers()):  # the live normalizer
        assert torch.equal(b, live), n
    live_run = _cfg(["+exp=locomotion", "logger=none", "trainer.ema_decay=0.5", "trainer.eval_weights=live", *evaluated])
    train(live_run, run_dir=tmp_path / "live")
    assert [m["eval/weights"] for m in read_metrics(tmp_path / "live")] == ["live", "live"]
    for bad, key in (("trainer.eval_weights=ema", "ema_decay"), ("trainer.eval_weights=swa", "swa_start"),
                     ("trainer.eval_weights=best", "trainer.eval_weights")):
        with pytest.raises(Exception, match=key):
            train(_cfg(["+exp=locomotion", "logger=none", bad]), run_dir=tmp_path / "bad")


def test_skill_trials_during_training_are_what_bench_skills_scores(tmp_path: Path) -> None:
    from platform.bench.skills import main as bench_skills
    from platform.learning.evaluation import EVAL_SEED_OFFSET

    run_dir = train(_cfg(["+exp=multi_skill", "logger=wandb", "logger.mode=offline", "logger.skill_videos=true",
                          "logger.video_width=96", "logger.video_height=72",
                          "trainer.max_minutes=null", "trainer.skills_every=2", "trainer.skills_trials=3"]), run_dir=tmp_path)
    metrics = read_metrics(run_dir)
    assert "skills/kick_success_rate" not in metrics[0]  # iteration 1: not due
    logged = metrics[-1]
    assert logged["eval/weights"] == load_run(run_dir).weights == "swa"  # multi_skill's tail average, from progress 0.5
    # the same trials, scored the way the bench scores the checkpoint written at that iteration
    scored = bench_skills(["--run", str(run_dir), "--trials", "3", "--seed", str(EVAL_SEED_OFFSET), "--no-progress"])
    for skill in ("kick", "jump"):
        assert logged[f"skills/{skill}_trials"] == 3
        for figure in ("success_rate", "fall_rate"):
            assert logged[f"skills/{skill}_{figure}"] == scored[f"{skill}_{figure}"], (skill, figure)
    assert logged["skills/kick_pitch_deg_median"] == pytest.approx(scored["kick_pitch_deg_median"])
    assert logged["skills/jump_forward_m_median"] == pytest.approx(scored["jump_forward_m_median"])
    # logger.skill_videos: one MP4 per skill of that round's trials (a failed one where there is one), on W&B too
    import imageio.v2 as imageio

    for skill in ("kick", "jump"):
        (video,) = (run_dir / "videos").glob(f"skills_000002_{skill}_trial*.mp4")
        outcome = video.stem.rsplit("_", 1)[1]
        assert outcome == ("fail" if logged[f"skills/{skill}_success_rate"] < 1 else "success"), video.name
        assert imageio.mimread(video)[0].shape == (72, 192, 3)  # the trial and its reference, 96 x 72 each
    logged_videos = list((run_dir / "wandb").glob("offline-run-*/files/media/videos/video/*.mp4"))
    assert len(logged_videos) == 2, logged_videos
    with pytest.raises(Exception, match="trainer.skills_every"):
        train(_cfg(["+exp=multi_skill", "logger=none", "trainer.skills_every=-1"]), run_dir=tmp_path / "bad")


def test_the_training_command_runs_its_skill_trials_inside_hydra(tmp_path: Path) -> None:
    """``python -m platform.train`` (a Hydra app: the trials compose the evaluation's randomization inside it)."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "platform.train", *TINY, "+exp=multi_skill", "logger=none", "trainer.max_minutes=null",
           "trainer.skills_every=2", "trainer.skills_trials=2", f"hydra.run.dir={tmp_path / 'run'}"]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    logged = read_metrics(tmp_path / "run")[-1]
    assert logged["iteration"] == 2 and logged["skills/kick_trials"] == logged["skills/jump_trials"] == 2


def test_a_run_without_the_average_refuses_weights_ema(tmp_path: Path) -> None:
    run_dir = train(_cfg(["+exp=locomotion", "logger=none"]), run_dir=tmp_path)
    assert load_run(run_dir).weights == "live"
    with pytest.raises(CheckpointError, match="ema_decay"):
        load_run(run_dir, weights="ema")
    with pytest.raises(Exception, match="ema_decay"):
        train(_cfg(["+exp=locomotion", "logger=none", "trainer.ema_decay=1.0"]), run_dir=tmp_path / "bad")
    with pytest.raises(CheckpointError, match="swa_start"):
        load_run(run_dir, weights="swa")
    with pytest.raises(Exception, match="trainer.swa_start"):
        train(_cfg(["+exp=locomotion", "logger=none", "trainer.swa_start=1.0"]), run_dir=tmp_path / "bad_swa")


def test_select_best_takes_the_second_half_and_the_lowest_skill(tmp_path: Path) -> None:
    from platform.bench.skills import select_best

    def row(it: int, kick: float, jump: float) -> dict:
        return {"iteration": it, "frames": 100 * it, "seed": 100, "trials": 50, "kick_success_rate": kick,
                "jump_success_rate": jump, "kick_success": int(50 * kick), "jump_success": int(50 * jump)}

    rows = [row(1, 1.0, 1.0), row(2, 0.9, 0.5), row(3, 0.8, 0.9), row(4, 1.0, 0.8), row(5, 0.5, 1.0)]
    best = select_best(rows)  # iteration 1 is best but in the first half; 3 and 4 tie at 0.8: the later
    assert (best["iteration"], best["candidates"], best["kick_success"]) == (4, 3, 50)
    # the tail average's rows with each checkpoint's moving average beside them: the better of the pairs wins,
    # a tie at the same checkpoint goes to the row (the tail average)
    swa = [{**r, "weights": "swa"} for r in rows]
    ema = [{**row(3, 0.95, 0.9), "weights": "ema"}, {**row(4, 1.0, 0.8), "weights": "ema"}]
    best = select_best(swa, ema)
    assert (best["iteration"], best["weights"], best["candidates"]) == (3, "ema", 5)
    best = select_best(swa, ema[1:])
    assert (best["iteration"], best["weights"]) == (4, "swa")
    run_dir = train(_cfg(["+exp=locomotion", "logger=none"]), run_dir=tmp_path)
    with pytest.raises(CheckpointError, match="best_checkpoint.json"):
        load_run(run_dir, "best")
    (run_dir / "best_checkpoint.json").write_text(json.dumps({"iteration": 1, "weights": "live"}))
    assert (load_run(run_dir, "best").iteration, load_run(run_dir, "best").weights) == (1, "live")
    (run_dir / "best_checkpoint.json").write_text("{}")
    with pytest.raises(CheckpointError, match="not a checkpoint choice"):
        load_run(run_dir, "best")


def test_overlap_learns_each_batch_one_update_behind(tmp_path: Path) -> None:
    # trainer.overlap: batch k is collected by the parameters of update k - 1 while update k runs on a
    # second thread; a drain (before each checkpoint) learns the pending batch and equalizes the two copies
    from platform.learning.trainer import Trainer

    cfg = _cfg(["+exp=locomotion", "logger=none", "trainer.overlap=true", "model.encoder=8", "trainer.total_frames=1000"])
    trainer = Trainer(cfg, tmp_path)
    trainer._restart_env()
    params = lambda ac: [p.detach().clone() for p in ac.modules().parameters()]  # noqa: E731
    start = params(trainer.ac)
    first = trainer._iteration()  # collects batch 1; nothing to learn yet
    assert "loss/loss_objective" not in first and trainer._pending is not None
    assert all(torch.equal(a, b) for a, b in zip(params(trainer.ac), start))
    assert all(torch.equal(a, b) for a, b in zip(params(trainer.behaviour), start))
    second = trainer._iteration()  # learns batch 1 beside collecting batch 2 (by the start parameters)
    assert second["loss/loss_objective"] == second["loss/loss_objective"] and second["update_s"] > 0
    learned = params(trainer.ac)
    assert not all(torch.equal(a, b) for a, b in zip(learned, start)), "the update moved the weights"
    assert all(torch.equal(a, b) for a, b in zip(params(trainer.behaviour), learned)), "behaviour took them after"
    # the normalizer: the behaviour copy folded both batches; the learner trained with batch 2's collection stats next
    assert trainer.behaviour.obs_norm.count == 2 * 32 and trainer._pending[1]["obs.count"] == 32
    trainer._drain(second)
    assert trainer._pending is None
    assert all(torch.equal(a, b) for a, b in zip(params(trainer.behaviour), params(trainer.ac)))
    assert torch.equal(trainer.ac.obs_norm.mean, trainer.behaviour.obs_norm.mean) and trainer.ac.obs_norm.count == 64


def test_csv_log_widens_its_header_when_new_keys_arrive(tmp_path: Path) -> None:
    from platform.learning.config import typed_group
    from platform.learning.logging import MetricsLogger

    cfg = _cfg(["logger=csv"])
    logger = MetricsLogger(tmp_path, typed_group(cfg, "logger"), cfg, resume=False)
    logger.log({"iteration": 1, "reward": 0.5})
    logger.log({"iteration": 2, "reward": 0.6, "loss/kl": 0.01})
    logger.close()
    import csv

    with (tmp_path / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows == [{"iteration": "1", "reward": "0.5", "loss/kl": ""}, {"iteration": "2", "reward": "0.6", "loss/kl": "0.01"}]


@pytest.mark.parametrize("extra", [[], ["algo.entropy_coeff=0.01", "model.privileged_critic=true"]], ids=["defaults", "entropy+privileged"])
def test_the_parallel_critic_learns_exactly_what_the_joint_loss_learns(extra: list[str], tmp_path: Path) -> None:
    # algo.parallel_critic: the critic's loss and backward on a second thread; same weights, same statistics
    from platform.learning.trainer import Trainer

    results = []
    for parallel in ("true", "false"):
        cfg = _cfg(["+exp=locomotion", "logger=none", "model.encoder=8", "env.num_envs=8", "algo.epochs=2",
                    f"algo.parallel_critic={parallel}", *extra])
        trainer = Trainer(cfg, tmp_path / parallel)
        trainer._restart_env()
        assert (trainer.ppo.actor_loss is not None) == (parallel == "true")
        batch = trainer.rollout.collect()
        trainer.ppo.compute_advantages(batch)
        stats = trainer.ppo.update(batch, generator=trainer.generator)
        trainer.ppo.close()
        results.append(([p.detach().clone() for p in trainer.ac.modules().parameters()], stats))
    (split, split_stats), (joint, joint_stats) = results
    assert all(torch.equal(a, b) for a, b in zip(split, joint))
    assert split_stats == joint_stats and "loss/loss_critic" not in split_stats and split_stats["loss_critic"] > 0


def test_bench_train_prints_the_figures_as_its_last_line(capsys: pytest.CaptureFixture) -> None:
    from platform.bench.train import main

    main(["--num-envs", "4", "--threads", "1", "--iterations", "1", "trainer.rollout_steps=8"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["frames"] == 4 * 8 and result["num_envs"] == 4 and result["rollout_steps"] == 8
    assert result["train_frames_per_s"] > 0 and result["env_frames_per_s"] > 0
    # (the JSON rounds to 4 decimals: a tiny run's ratio of ~0.05 carries 1e-3 of relative rounding)
    assert result["ratio"] == pytest.approx(result["train_frames_per_s"] / result["env_frames_per_s"], rel=1e-3, abs=1e-4)
    assert result["overlap"] is True and result["parallel_critic"] is True
    # exp/locomotion's update and critic, the preset bench train measures
    assert (result["epochs"], result["minibatches"], result["critic"]) == (1, 2, "mlp+privileged")
    # CPU time cannot exceed cores x wall time, so no measured ratio beats the packing bound
    assert result["train_cpu_s_per_iteration"] > 0 and result["env_cpu_s_per_iteration"] > 0
    assert 0 < result["ratio"] <= result["packing_bound_ratio"] * 1.05
    assert result["cpu_model"] and isinstance(result["bf16_native"], bool)


def test_bench_lstm_times_every_variant(capsys: pytest.CaptureFixture) -> None:
    from platform.bench.lstm import main

    main(["--repeats", "1"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["repeats"] == 1 and result["minibatch_gflop_per_s"] > 0
    for name in ("minibatch_75x24_ms", "no_recurrence_1800x1_ms", "segments_300x24_ms", "aten_75x24_ms", "python_loop_75x24_ms"):
        assert result[name] > 0
    assert torch.backends.mkldnn.enabled  # the ATen variant gives oneDNN back


def test_failure_sampling_moves_the_clip_weights_to_the_clips_that_fall(tmp_path: Path) -> None:
    # trainer.failure_sampling: each clip's weight x (1 + strength x its termination rate), set on the env
    from tensordict import TensorDict

    from platform.learning.trainer import Trainer

    cfg = _cfg(["+exp=multi_skill", "logger=none", "trainer.failure_sampling=2.0", "trainer.failure_sampling_decay=0.0"])
    trainer = Trainer(cfg, tmp_path)
    skills = [c.skill for c in trainer.clips]
    kick, loco = skills.index("kick"), skills.index("locomotion")
    base = torch.tensor(trainer.clip_weights, dtype=torch.float64)
    # one batch (2 envs x 3 steps): two kick episodes ended, one of them by a fall; one locomotion episode, no fall
    clip = torch.tensor([[kick, kick, loco], [kick, loco, loco]])
    done = torch.tensor([[True, False, True], [True, False, False]]).unsqueeze(-1)
    terminated = torch.tensor([[True, False, False], [False, False, False]]).unsqueeze(-1)
    nxt = TensorDict({keys.CLIP_INDEX: clip, keys.DONE: done, keys.TERMINATED: terminated}, batch_size=[2, 3])
    out: dict[str, float] = {}
    trainer._clip_outcomes(nxt, out)
    assert out["kick/termination_rate"] == 0.5 and out["locomotion/termination_rate"] == 0.0
    assert "jump/termination_rate" not in out  # no jump episode ended
    expected = base.clone()
    expected[kick] *= 1.0 + 2.0 * 0.5
    expected /= expected.sum()
    probs = torch.as_tensor(trainer._clip_env.task.clip_probs, dtype=torch.float64)
    assert torch.allclose(probs, expected), "the env's next resets draw from the new weights"
    kick_share = sum(float(w) for w, s in zip(expected, skills) if s == "kick")
    assert out["kick/sample_share"] == pytest.approx(kick_share) and kick_share > float(base[[s == "kick" for s in skills]].sum())
    assert sum(out[f"{s}/sample_share"] for s in set(skills)) == pytest.approx(1.0)
    # a whole run: the state is saved in each checkpoint and the shares are logged
    run_dir = train(_cfg(["+exp=multi_skill", "logger=none", "trainer.failure_sampling=2.0"]), run_dir=tmp_path / "run")
    state, _ = load_checkpoint(run_dir)
    assert len(state["failure_sampling"]["rate"]) == len(trainer.clips)
    assert all("kick/sample_share" in m for m in read_metrics(run_dir))


def test_the_jump_drift_limit_applies_from_trainer_base_drift_from(tmp_path: Path) -> None:
    import numpy as np

    from platform.learning.trainer import Trainer

    cfg = _cfg(["+exp=multi_skill", "logger=none", "trainer.max_minutes=null"])
    assert cfg.trainer.base_drift_from == 0.5 and dict(cfg.task.termination.max_base_drift) == {"jump": 0.1}
    trainer = Trainer(cfg, tmp_path / "direct")
    task = trainer._clip_env.task
    jump = np.array([c.skill == "jump" for c in trainer.clips])
    trainer._apply_schedules()
    assert np.isinf(task.drift_limit).all()  # progress 0 < 0.5: off
    trainer.frames = cfg.trainer.total_frames // 2
    trainer._apply_schedules()
    assert jump.any() and (task.drift_limit[jump] == 0.1).all() and np.isinf(task.drift_limit[~jump]).all()
    # a whole run: off on the first iteration (progress 0), on from the second (progress 0.5)
    run_dir = train(cfg, run_dir=tmp_path / "run")
    assert [m["base_drift_on"] for m in read_metrics(run_dir)] == [0.0, 1.0]
    with pytest.raises(ValueError, match=r"trainer.base_drift_from=1.5 must be in \[0, 1\]"):
        Trainer(_cfg(["+exp=multi_skill", "logger=none", "trainer.base_drift_from=1.5"]), tmp_path / "bad")


def _trainer_and_batch(tmp_path: Path, *overrides: str):  # noqa: ANN202
    """A tiny exp/locomotion Trainer and one collected batch with its advantages."""
    from platform.learning.trainer import Trainer

    trainer = Trainer(_cfg(["+exp=locomotion", "logger=none", "model.encoder=8", "env.num_envs=8", *overrides]), tmp_path)
    trainer._restart_env()
    batch = trainer.rollout.collect()
    trainer.ppo.compute_advantages(batch)
    return trainer, batch


def test_the_update_reuses_the_inputs_the_behaviour_copy_normalized(tmp_path: Path) -> None:
    # the overlapped trainer: the behaviour copy's log-probabilities normalize the batch; the update then keeps
    # those inputs (behaviour_done) and learns exactly what it learns when it normalizes the batch itself
    trainer, batch = _trainer_and_batch(tmp_path, "algo.epochs=2")
    dtype, ac = trainer.ppo.input_dtype, trainer.ac
    start = copy.deepcopy((ac.modules().state_dict(), trainer.ppo.state_dict()))  # (optimizer and lr)
    results = []
    for reuse in (True, False):
        ac.modules().load_state_dict(start[0])
        trainer.ppo.load_state_dict(copy.deepcopy(start[1]))
        b = batch.clone()
        trainer.ppo.behaviour_log_prob(b)
        assert b.get(keys.OBSERVATION_NORM).dtype == dtype
        if not reuse:
            b.del_(keys.OBSERVATION_NORM)
        stats = trainer.ppo.update(b, generator=torch.Generator().manual_seed(0), behaviour_done=True)
        results.append(([p.detach().clone() for p in ac.modules().parameters()], stats))
    trainer.ppo.close()
    assert all(torch.equal(x, y) for x, y in zip(results[0][0], results[1][0])) and results[0][1] == results[1][1]
    # held inputs are kept only with reuse and only in the requested dtype
    planted = torch.full_like(batch.get(keys.OBSERVATION), 7.0).to(dtype)
    for reuse, held_dtype, kept in ((True, dtype, True), (False, dtype, False), (True, torch.float16, False)):
        b = batch.clone()
        b.set(keys.OBSERVATION_NORM, planted.to(held_dtype))
        if ac.priv_norm is not None:  # exp/locomotion's privileged critic: its normalized input is held as well
            b.set(keys.PRIVILEGED_NORM, ac.priv_norm(b.get(keys.PRIVILEGED)))
        with ac.normalized_once(b, dtype, reuse=reuse):
            assert bool((b.get(keys.OBSERVATION_NORM) == 7.0).all()) == kept


def test_an_update_whose_gradients_are_not_finite_is_skipped_not_applied(tmp_path: Path) -> None:
    # a minibatch whose loss overflows (an objective of 6e22, later a NaN gradient, as a 2 x 2 update can give) must not write NaN into the
    # policy: its step is skipped and counted, and a sound batch still trains
    trainer, batch = _trainer_and_batch(tmp_path, "algo.epochs=1")
    params = lambda: [p.detach().clone() for p in trainer.ac.modules().parameters()]  # noqa: E731
    before = params()
    poisoned = batch.clone()
    poisoned.set(keys.ADVANTAGE, torch.full_like(batch.get(keys.ADVANTAGE), float("inf")))
    stats = trainer.ppo.update(poisoned, generator=torch.Generator().manual_seed(0))
    assert stats["skipped_share"] == 1.0 and not math.isfinite(stats["grad_norm"])
    assert all(torch.equal(a, b) for a, b in zip(before, params()))
    stats = trainer.ppo.update(batch, generator=torch.Generator().manual_seed(0))
    trainer.ppo.close()
    assert stats["skipped_share"] == 0.0 and math.isfinite(stats["grad_norm"])
    after = params()
    assert all(torch.isfinite(p).all() for p in after) and not all(torch.equal(a, b) for a, b in zip(before, after))
