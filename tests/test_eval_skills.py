"""Skill success (evals/skills.py) on hand-made logs with hand-worked numbers, the rollout's body-pose
fields on a real env, and `python -m platform.bench skills` end to end on a tiny run and library."""

from __future__ import annotations

import json
import math
import types
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule

from envs.demo_clips import demo_clips, stand_height
from platform import go1
from evals.rollout import BodyReader, TrackingLog, run_tracking
from evals.skills import (
    SkillCriteria,
    fall_time_s,
    kicking_foot,
    longest_flight_s,
    skill_start_step,
    skill_trials,
    summarize,
)
from platform import keys
from platform.learning.checkpoint import load_run
from platform.motion import clip as clip_format
from platform.motion.clip import Clip
from platform.motion.state_machine import Reference

REPO = Path(__file__).resolve().parents[1]
CRITERIA = SkillCriteria()


def hand_log(pitch_deg: np.ndarray, foot_height: np.ndarray | None = None, *, fell_at: list[int] | None = None,
             trunk_pos: np.ndarray | None = None, trunk_quat: np.ndarray | None = None) -> TrackingLog:
    """A TrackingLog of B trials x T steps: pitch (B, T) in degrees (pure pitch: r_g = (-sin, 0, -cos));
    trial b terminates on its step fell_at[b] (1-based, 0 = never) and is masked after it."""
    b, t = pitch_deg.shape
    theta = np.radians(pitch_deg)
    state = np.zeros((b, t, 30))
    state[..., 27], state[..., 29] = -np.sin(theta), -np.cos(theta)
    fell_at = fell_at or [0] * b
    steps = np.arange(1, t + 1)[None, :]
    ends = np.array([f if f > 0 else t for f in fell_at])[:, None]
    terminated = (steps == ends) & (np.array(fell_at)[:, None] > 0)
    quat = np.tile([1.0, 0, 0, 0], (b, t, 1)) if trunk_quat is None else trunk_quat
    return TrackingLog(
        dt=0.01, velocity=np.zeros((b, t, 3)), reference=np.zeros((b, t, 19)), robot_state=state,
        action=np.zeros((b, t, 12)), foot_contact=np.ones((b, t, 4), bool), reward=np.zeros((b, t)),
        terminated=terminated, truncated=(steps == t) & ~terminated, alive=steps <= ends,
        clip_index=np.zeros((b, t), np.int64), clip_time=np.broadcast_to(steps, (b, t)).copy(),
        trunk_pos=np.zeros((b, t, 3)) if trunk_pos is None else trunk_pos, trunk_quat=quat,
        foot_height=np.zeros((b, t, 4)) if foot_height is None else foot_height,
    )


def kick_clip() -> Clip:
    """Stand pose, then the FR leg swung forward and up (thigh 0.9 -> -0.5 rad, calf -1.8 -> -1.0 rad)."""
    stand = next(c for c in demo_clips() if c.name == "stand")
    n = 60
    joints = np.tile(stand.joint_pos[0], (n, 1))
    s = np.sin(np.linspace(0, np.pi, n))  # up and back down
    joints[:, 1] = 0.9 - 1.4 * s
    joints[:, 2] = -1.8 + 0.8 * s
    return Clip("kick", "sketch", 100.0, False, stand.base_pos[:1].repeat(n, 0), stand.base_quat[:1].repeat(n, 0),
                joints, skill="kick").validate("test kick")


def test_criteria_defaults_are_the_issue_numbers() -> None:
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("evaluate")
    c = SkillCriteria.from_mapping(cfg.skills)
    assert (c.kick_pitch_deg, c.kick_foot_height_m, c.jump_forward_m, c.required_rate) == (35.0, 0.45, 0.40, 0.9)
    assert dict(c.scenarios) == {"kick": "kick", "jump": "jump"}
    with pytest.raises(KeyError, match="kick_pitch"):
        SkillCriteria.from_mapping({"kick_pitch": 30})
    with pytest.raises(ValueError, match="required_rate"):
        SkillCriteria.from_mapping({"required_rate": 1.5})


def test_kick_pitch_36_passes_34_fails_and_a_fall_fails() -> None:
    ref = kick_clip()
    assert kicking_foot(ref) == go1.LEGS.index("FR")
    # Trial 0 pitches up to 36 deg, trial 1 to 34 deg, trial 2 to 36 deg but falls on its step 4.
    pitch = np.array([[0, 20, 36, 30, 0], [0, 20, 34, 30, 0], [0, 20, 36, 30, 0]], float)
    feet = np.zeros((3, 5, 4))
    feet[:, 2, 0] = 0.46  # the FR foot reaches 0.46 m (>= 0.45) in every trial
    feet[:, 3, 1] = 0.9  # FL is not the kicking foot: its height does not count
    trials = skill_trials("kick", hand_log(pitch, feet, fell_at=[0, 0, 4]), ref, CRITERIA)
    np.testing.assert_array_equal(trials.success, [True, False, False])
    np.testing.assert_allclose(trials.measures["pitch_deg"], [36, 34, 36], atol=1e-9)
    np.testing.assert_allclose(trials.measures["foot_height_m"], [0.46, 0.46, 0.46])
    # the height alone decides too: 0.44 m with a 40 deg pitch fails
    feet[0, 2, 0] = 0.44
    pitch[0, 2] = 40
    assert not skill_trials("kick", hand_log(pitch[:1], feet[:1]), ref, CRITERIA).success[0]


def test_fall_time_counts_from_the_skills_first_step() -> None:
    # 4 trials x 6 steps; the skill begins at step 2: trial 1 falls on its 5th step (index 4), trial 2 on
    # its 1st (index 0, before the skill), trials 0 and 3 never
    alive = np.ones((4, 6), bool)
    alive[1, 5:] = False
    alive[2, 1:] = False
    fell = np.array([False, True, True, False])
    np.testing.assert_allclose(fall_time_s(alive, fell, 2, 0.01), [np.nan, 0.02, -0.02, np.nan])
    # the summary's median is over the fallen trials only; none fell: NaN
    trials = skill_trials("kick", hand_log(np.full((3, 5), 36.0), np.full((3, 5, 4), 0.5), fell_at=[0, 4, 2]),
                          kick_clip(), CRITERIA)  # an unlabelled clip: the skill begins at step 0
    np.testing.assert_allclose(trials.fall_s, [np.nan, 0.03, 0.01])
    assert summarize(trials, CRITERIA)["kick_fall_after_s"] == pytest.approx(0.02)
    calm = skill_trials("kick", hand_log(np.full((2, 5), 36.0), np.full((2, 5, 4), 0.5)), kick_clip(), CRITERIA)
    assert np.isnan(summarize(calm, CRITERIA)["kick_fall_after_s"])


def test_kick_pitch_is_the_x_axis_elevation_not_inflated_by_roll() -> None:
    # 34 deg of pitch and 20 deg of roll: r_g = (-sin 34, -cos 34 sin 20 ... ) gives 34 deg (atan2 would give 35.7).
    from platform.motion.rotations import gravity_in_body, quat_from_euler

    r_g = gravity_in_body(quat_from_euler(np.radians(20.0), np.radians(-34.0), 0.0))
    log = hand_log(np.zeros((1, 3)), np.full((1, 3, 4), 0.5))
    log.robot_state[0, 1, 27:30] = r_g
    assert math.degrees(float(log.trunk_pitch[0, 1])) == pytest.approx(34.0, abs=1e-6)
    assert not skill_trials("kick", log, kick_clip(), CRITERIA).success[0]


def test_jump_forward_in_the_takeoff_yaw_frame_facing_plus_y() -> None:
    # Three trials facing +y (yaw 90 deg). Take-off at step 2. Trial 0 ends 0.42 m further along +y
    # (and 0.03 m along x: lateral, ignored): forward 0.42 >= 0.40 passes. Trial 1 moves 0.42 m
    # along +x: sideways for a robot facing +y, forward 0.0 fails. Trial 2 moves like trial 0 but
    # falls on its last step: fails. Rows after an episode's end (trial 3: ends on step 4) are not read.
    t = 6
    quat = np.tile([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], (4, t, 1))
    pos = np.zeros((4, t, 3))
    pos[..., :2] = [1.0, 2.0]
    pos[[0, 2, 3], 3:, 0] += 0.03
    pos[[0, 2, 3], 3:, 1] += 0.42
    pos[1, 3:, 0] += 0.42
    pos[3, 4:, :2] = 0.0  # auto-reset rows after trial 3's end (masked)
    ref = Reference(**{f: getattr(next(c for c in demo_clips() if c.name == "stand"), f) for f in
                       ("name", "source", "fps", "loop", "base_pos", "base_quat", "joint_pos")},
                    labels={"label": np.array(["stand"] * 3 + ["jump"] * 4 + ["stand"] * 93)})
    assert skill_start_step(ref, "jump") == 2  # first "jump" frame 3 is the state after step 2
    log = hand_log(np.zeros((4, t)), fell_at=[0, 0, t, 4], trunk_pos=pos, trunk_quat=quat)
    trials = skill_trials("jump", log, ref, CRITERIA)
    np.testing.assert_allclose(trials.measures["forward_m"], [0.42, 0.0, 0.42, 0.42], atol=1e-12)
    np.testing.assert_array_equal(trials.success, [True, False, False, False])
    assert trials.reference["forward_m"] == pytest.approx(0.0)  # the stand clip does not move


def test_longest_flight_and_summary_hand_worked() -> None:
    contact = np.ones((2, 8, 4), bool)
    contact[0, 2:5] = False  # 3 steps airborne
    contact[0, 6] = False  # 1 more, apart
    contact[1, 1:7] = False  # 6 steps airborne, but the episode ends after step 4 (alive 0..3)
    alive = np.ones((2, 8), bool)
    alive[1, 4:] = False
    np.testing.assert_allclose(longest_flight_s(contact, alive, 0.01), [0.03, 0.03])
    trials = skill_trials("kick", hand_log(np.array([[36.0] * 3] * 10), np.full((10, 3, 4), 0.5),
                                           fell_at=[0] * 9 + [2]), kick_clip(), CRITERIA)
    s = summarize(trials, CRITERIA)
    # 9 of 10 succeed: 0.9 >= required 0.9 passes; one fall in ten.
    assert (s["kick_success"], s["kick_trials"], s["kick_pass"], s["kick_fall_rate"]) == (9, 10, True, 0.1)
    assert s["kick_pitch_deg_median"] == pytest.approx(36.0) and s["kick_foot_height_m_p10"] == pytest.approx(0.5)
    assert s["kick_foot"] == "FR" and 0.05 < s["kick_ref_foot_height_m"] < 0.1  # the swing lifts FR about 6 cm


def test_rollout_records_body_pose_on_a_real_env() -> None:
    from envs.factory import make_env

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["env.threads=1", "task.init=start", "task.action_mode=residual",
                                           "randomization=paper"])
    stand = next(c for c in demo_clips() if c.name == "stand")
    env = make_env(cfg, [stand], num_envs=3, seed=0)
    actor = TensorDictModule(lambda o: torch.zeros(o.shape[0], 12), [keys.OBSERVATION], [keys.ACTION])
    log = run_tracking(env, actor, 40, progress=False)
    assert log.trunk_pos.shape == (3, 40, 3) and log.trunk_quat.shape == (3, 40, 4) and log.foot_height.shape == (3, 40, 4)
    assert log.alive.all()
    # Standing on the reference's stand pose: trunk at the stand height (0.28-0.30 m), feet on the
    # ground (sphere bottom within 5 mm of z = 0: contact penetration and size randomization).
    np.testing.assert_allclose(log.trunk_pos[..., 2], stand_height(), atol=0.02)
    assert np.abs(log.foot_height).max() < 0.005
    assert np.degrees(np.abs(log.trunk_pitch)).max() < 2.0
    # The reader's kinematics equal MuJoCo's own foot-geom positions at an arbitrary pose.
    physics = env.base_env.physics
    model = physics.models()[1]
    data = mujoco.MjData(model)
    data.qpos[:] = physics.qpos[1]
    data.qpos[physics.index.joint_qpos] += np.random.default_rng(0).normal(0.0, 0.4, 12)
    mujoco.mj_forward(model, data)
    view = types.SimpleNamespace(index=physics.index, qpos=data.qpos[None], geom_size=model.geom_size[None])
    feet = physics.index.foot_geoms
    np.testing.assert_allclose(BodyReader(view)()["foot_height"][0],
                               data.geom_xpos[feet, 2] - model.geom_size[feet, 0], atol=1e-9)
    env.close()


# --- the command -----------------------------------------------------------------------------------


def write_skill_library(root: Path) -> Path:
    """A library folder: the demo stand state, the hand-made kick and a 'jump' that slides 0.3 m forward."""
    stand = next(c for c in demo_clips() if c.name == "stand")
    n = 50
    slide = stand.base_pos[:1].repeat(n, 0) + np.linspace(0, 0.3, n)[:, None] * [1.0, 0, 0]
    jump = Clip("jump", "trajopt", 100.0, False, slide, stand.base_quat[:1].repeat(n, 0),
                stand.joint_pos[:1].repeat(n, 0), skill="jump").validate("test jump")
    clips = {"stand": stand, "kick": kick_clip(), "jump": jump}
    entries = {}
    for name, c in clips.items():
        entries[name] = {"file": f"clips/{name}.npz", "skill": c.skill, "source": c.source, "from_data": False,
                         "loop": c.loop, "frames": c.num_frames}
        clip_format.save(c, root / entries[name]["file"])
    graph = {"version": 1, "fps": 100.0, "states": {"stand": "stand"}, "transitions": {},
             "skills": {"kick": "kick", "jump": "jump"}, "clips": entries}
    (root / "graph.json").write_text(json.dumps(graph))
    return root


def cfg_overrides() -> list[str]:
    """A tiny run: 3 iterations of 2 envs x 8 steps, a checkpoint after each."""
    return ["env.num_envs=2", "env.threads=1", "trainer.total_frames=48", "trainer.rollout_steps=8",
            "trainer.checkpoint_every=1", "trainer.progress_bar=false", "reference.horizon=2", "logger=none"]


def test_bench_skills_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from platform.bench.__main__ import main
    from platform.learning.trainer import train

    lib = write_skill_library(tmp_path / "library")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=cfg_overrides())
    run = train(cfg, run_dir=tmp_path / "run", clips=list(demo_clips()))
    main(["skills", "--run", str(run), "--trials", "2", "--library", str(lib), "--no-progress"])
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    saved = json.loads((Path(run) / "bench_skills.json").read_text())
    assert last["kick_trials"] == saved["kick_trials"] == 2 and saved["jump_trials"] == 2
    for key in ("kick_success", "kick_pitch_deg_median", "kick_foot_height_m_median", "jump_success",
                "jump_forward_m_median", "kick_fall_rate", "jump_fall_rate", "kick_ref_pitch_deg"):
        assert key in saved, key
    assert saved["jump_ref_forward_m"] == pytest.approx(0.3, abs=0.01)  # the slide's own 0.3 m
    assert saved["kick_foot"] == "FR"
    with pytest.raises(SystemExit, match="unknown"):
        main(["skills", "--run", str(run), "--skills", "backflip", "--library", str(lib)])
    # an earlier checkpoint gets its own files; the last checkpoint's stay as they were
    main(["skills", "--run", str(run), "--which", "1", "--trials", "2", "--library", str(lib), "--no-progress"])
    assert json.loads((Path(run) / "bench_skills_it1.json").read_text())["iteration"] == 1
    assert json.loads((Path(run) / "bench_skills.json").read_text()) == saved
    # the curve: 3 iterations of 16 frames, checkpoints 1, 2, 3; --every 2 scores 2 and the last, 3
    capsys.readouterr()
    main(["skills", "--run", str(run), "--every", "2", "--trials", "2", "--library", str(lib), "--no-progress"])
    curve = json.loads((Path(run) / "bench_skills_curve.json").read_text())["rows"]
    assert [r["iteration"] for r in curve] == [2, 3] and [r["frames"] for r in curve] == [32, 48]
    assert all(0 <= r["kick_success"] <= 2 and r["jump_trials"] == 2 for r in curve)
    assert (Path(run) / "bench_skills_curve.png").stat().st_size > 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iteration"] == [2, 3]
    with pytest.raises(SystemExit):
        main(["skills", "--run", str(run), "--every", "2", "--which", "1"])
    assert "--every takes a positive number of iterations and no --which" in capsys.readouterr().err
    # a run with the tail average from a quarter of training on: --select also scores each of those checkpoints'
    # moving average, and the choice names the weights it was made with
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        avg_cfg = compose("config", overrides=[*cfg_overrides(), "trainer.ema_decay=0.5", "trainer.swa_start=0.25"])
    averaged = train(avg_cfg, run_dir=tmp_path / "averaged", clips=list(demo_clips()))
    main(["skills", "--run", str(averaged), "--every", "1", "--select", "--trials", "2", "--library", str(lib), "--no-progress"])
    saved_curve = json.loads((Path(averaged) / "bench_skills_curve.json").read_text())
    assert [r["weights"] for r in saved_curve["rows"]] == ["swa", "swa", "swa"]
    assert [(r["iteration"], r["weights"]) for r in saved_curve["alternatives"]] == [(1, "ema"), (2, "ema"), (3, "ema")]
    choice = json.loads((Path(averaged) / "best_checkpoint.json").read_text())
    assert choice["candidates"] == 4 and choice["weights"] in ("swa", "ema")  # iterations 2 and 3 (the second half), twice
    assert load_run(averaged, "best").weights == choice["weights"]
    # one skill on a changed preset: its own file, the change recorded
    main(["skills", "--run", str(run), "--trials", "2", "--library", str(lib), "--no-progress", "--skills", "jump",
          "--randomization-set", "friction=[0.4,0.5]", "--randomization-set", "push.enabled=false"])
    changed = list(Path(run).glob("bench_skills_jump_paper-*.json"))
    assert len(changed) == 1 and json.loads(changed[0].read_text())["randomization_set"] == ["friction=[0.4,0.5]", "push.enabled=false"]
    assert "kick_trials" not in json.loads(changed[0].read_text())
    assert json.loads((Path(run) / "bench_skills.json").read_text()) == saved
    with pytest.raises(SystemExit, match="python -m platform.bench skills: error: .*no key 'frction'"):  # one line, no traceback
        main(["skills", "--run", str(run), "--library", str(lib), "--randomization-set", "frction=[0.4,0.5]"])
    with pytest.raises(SystemExit, match=r"error: .*ckpt_000099.pt does not exist; available: \['ckpt_000001.pt'"):
        main(["skills", "--run", str(run), "--library", str(lib), "--which", "99"])


def test_randomization_preset_applies_changes() -> None:
    from envs.config import randomization_preset

    cfg = randomization_preset("paper", ["friction=[0.4,0.5]", "push.enabled=false", "mass_std=0.0"])
    assert list(cfg.friction) == [0.4, 0.5] and cfg.push.enabled is False and cfg.mass_std == 0.0
    assert cfg.size_std == 0.05  # untouched
    robust = randomization_preset("robust", ["joint_damping=[1.0,3.0]"])  # a preset on a defaults list
    assert robust.name == "robust" and list(robust.joint_damping) == [1.0, 3.0] and list(robust.friction) == [0.4, 1.2]
    with pytest.raises(ValueError, match="is no preset"):
        randomization_preset("papr")
    with pytest.raises(ValueError, match="KEY=VALUE"):
        randomization_preset("paper", ["friction"])


def test_curve_iterations_takes_the_multiples_and_the_last() -> None:
    from platform.bench.skills import curve_iterations

    assert curve_iterations([50, 100, 150, 200, 230], 100) == [100, 200, 230]
    assert curve_iterations([100, 200], 100) == [100, 200]  # the last already a multiple: not twice
    assert curve_iterations([7], 100) == [7]


def test_bench_skills_names_an_untrained_skill() -> None:
    from platform.learning.closed_loop import PolicyRun
    from platform.bench.skills import chosen_skills

    def run_with(weights: dict[str, float]) -> PolicyRun:
        loaded = types.SimpleNamespace(cfg=OmegaConf.create({"trainer": {"skill_weights": weights}}))
        return PolicyRun("r", Path("runs/r"), 32, 0, loaded)

    with pytest.raises(SystemExit, match=r"did not train kick or jump .*locomotion"):
        chosen_skills(run_with({"locomotion": 1.0}), None)
    with pytest.raises(SystemExit, match=r"did not train \['jump'\]"):
        chosen_skills(run_with({"kick": 1.0}), "kick,jump")
    assert chosen_skills(run_with({"locomotion": 0.6, "kick": 0.2, "jump": 0.2}), None) == ["kick", "jump"]
    assert chosen_skills(run_with({}), None) == ["kick", "jump"]  # empty weights: every skill


def test_report_skill_table_from_scenario_evals() -> None:
    from evals.tracking import ScenarioEval
    from platform.report import References, markdown_tables, skill_markdown, skill_rows
    from evals.scenarios import Scenario
    from evals.skills import thresholds

    ref = kick_clip()
    feet = np.zeros((2, 4, 4))
    feet[:, 1, 0] = 0.47
    pitch = np.array([[0, 37, 10, 0]], float)
    logs = [hand_log(pitch, feet[:1]), hand_log(pitch, feet[1:], fell_at=[3])]
    ev = ScenarioEval("p", 16, "kick", False, [0, 1], logs, np.zeros(ref.num_frames), ref, "residual", 0.1)
    loco = ScenarioEval("p", 16, "trot", True, [0], logs[:1], np.zeros(ref.num_frames), ref, "residual", 0.1)
    scenarios = [Scenario("kick", commands="stand:1,kick,stand:1", study=False, skill="kick"),
                 Scenario("trot", commands="slow:2")]
    refs = References(scenarios, {"kick": ref, "trot": ref}, {}, {})
    rows = skill_rows([ev, loco], refs, CRITERIA)  # the locomotion scenario gives no row
    assert len(rows) == 1
    # two seeds pooled: seed 0's trial succeeds (37 deg, 0.47 m), seed 1's falls on step 3
    row = rows[0]
    assert (row["skill"], row["success"], row["trials"], row["pass"], row["fall_rate"]) == ("kick", 1, 2, False, 0.5)
    md = "\n".join(skill_markdown(rows, thresholds(CRITERIA)))
    assert "| p | 16 | kick | 1 / 2 | no | 0.500 | pitch_deg 37.000" in md
    report = {"bins": {"names": [], "edges": [0.0]}, "fraction_per_bin": {"beyond": 0}, "reference_counts": {"beyond": 0},
              "predictability": {"fit": {}}, "horizons": [], "summary": [], "skills": rows,
              "skill_criteria": thresholds(CRITERIA)}
    assert "## Skill success" in markdown_tables(report)


def test_bench_skills_reads_the_scenario_folder_it_is_given(tmp_path: Path) -> None:
    """`bench skills scenario_dir=DIR`: the skill's scenario comes from DIR (as the report reads it), not conf/scenario."""
    from evals.scenarios import skill_reference
    from platform.motion import library

    lib = library.load_library(library.ensure_default_library(library.REPO_ROOT / ".cache/motion", None, progress=False))
    criteria = SkillCriteria.from_mapping({"scenarios": {"kick": "kick"}})
    plain = skill_reference(lib, "kick", criteria, 0)
    (tmp_path / "kick.yaml").write_text('name: kick\ndescription: "a longer stand"\ncommands: "stand:2,kick,stand:1"\nstudy: false\nskill: kick\n')
    longer = skill_reference(lib, "kick", criteria, 0, str(tmp_path))
    assert longer.num_frames - plain.num_frames == pytest.approx(100, abs=20)  # one second more of stand
    with pytest.raises(ValueError, match="no .*jump.yaml"):
        skill_reference(lib, "jump", SkillCriteria.from_mapping({"scenarios": {"jump": "jump"}}), 0, str(tmp_path))


def test_bench_skills_replay_baseline_is_the_reference_under_action_zero(tmp_path: Path) -> None:
    from platform.bench.skills import main
    from platform.learning.trainer import train

    lib = write_skill_library(tmp_path / "library")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[*cfg_overrides(), "task.action_mode=residual", "task.action_scale=0.5"])
    run = train(cfg, run_dir=tmp_path / "run", clips=list(demo_clips()))
    scored = {which: main(["--run", str(run), "--which", which, "--trials", "2", "--library", str(lib),
                           "--no-progress", "--replay-baseline"]) for which in ("1", "3")}
    for skill in ("kick", "jump"):
        for figure in ("success_rate", "fall_rate", "trials"):
            assert f"replay_{skill}_{figure}" in scored["1"], (skill, figure)
    # action 0 whatever the checkpoint: the replay's figures are the same at iterations 1 and 3
    def replayed(result: dict) -> dict:  # NaN (no fall: no fall time) as None, so that equal figures compare equal
        return {k: None if isinstance(v, float) and v != v else v for k, v in result.items() if k.startswith("replay_")}

    replay = replayed(scored["1"])
    assert replay == replayed(scored["3"])
    assert scored["1"]["kick_pitch_deg_median"] != scored["3"]["kick_pitch_deg_median"]  # the policies' differ
    assert json.loads((Path(run) / "bench_skills_it1.json").read_text())["replay_jump_success"] == replay["replay_jump_success"]
    # a curve scores the replay once, with its first checkpoint
    main(["--run", str(run), "--every", "1", "--select", "--trials", "2", "--library", str(lib), "--no-progress",
          "--replay-baseline"])
    assert json.loads((Path(run) / "best_checkpoint.json").read_text())["iteration"] in (2, 3)  # the replay is no candidate
    rows = json.loads((Path(run) / "bench_skills_curve.json").read_text())["rows"]
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert replayed(rows[0]) == replay and not any(k.startswith("replay_") for r in rows[1:] for k in r)
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        absolute = train(compose("config", overrides=cfg_overrides()), run_dir=tmp_path / "absolute", clips=list(demo_clips()))
    with pytest.raises(SystemExit, match="residual"):
        main(["--run", str(absolute), "--trials", "2", "--library", str(lib), "--no-progress", "--replay-baseline"])


def test_bench_skills_videos_show_a_successful_and_a_failed_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import imageio.v2 as imageio

    from platform.bench.skills import main
    from platform.learning.trainer import train
    from platform.motion.render import render_poses

    lib = write_skill_library(tmp_path / "library")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=cfg_overrides())
    run = Path(train(cfg, run_dir=tmp_path / "run", clips=list(demo_clips())))
    result = main(["--run", str(run), "--trials", "3", "--library", str(lib), "--no-progress", "--videos", "--video-size", "96x72"])
    printed = [line.split("video: ", 1)[1] for line in capsys.readouterr().out.splitlines() if line.startswith("video: ")]
    for skill in ("kick", "jump"):
        videos = sorted(run.glob(f"bench_skills_{skill}_trial*.mp4"))
        outcomes = sorted(p.stem.rsplit("_", 1)[1] for p in videos)
        successes = result[f"{skill}_success"]
        assert outcomes == sorted((["success"] if successes else []) + (["fail"] if successes < 3 else [])), (skill, outcomes)
        for path in videos:
            assert str(path) in printed
            with imageio.get_reader(path) as reader:
                frames = [frame for frame in reader]
            assert frames and frames[0].shape == (72, 192, 3)  # the trial, and the reference beside it
            assert frames[0].std() > 5  # a rendered scene, not a blank image
    assert not list(run.glob(".*.mp4"))  # no temp file left (platform.files.written_whole)
    with pytest.raises(SystemExit):
        main(["--run", str(run), "--every", "1", "--videos", "--library", str(lib)])
    with pytest.raises(SystemExit):
        main(["--run", str(run), "--videos", "--video-size", "big", "--library", str(lib)])
    with pytest.raises(ValueError, match=r"\(T, 3\), \(T, 4\), \(T, 12\)"):
        render_poses(np.zeros((5, 3)), np.zeros((4, 4)), np.zeros((5, 12)), 100.0, tmp_path / "bad.mp4")
