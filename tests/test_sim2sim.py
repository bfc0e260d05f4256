"""`python -m platform.bench sim2sim` (platform/bench/sim2sim.py) and its batched trials (platform/deploy/batch.py):
the batch against the single-robot runtime it batches, the randomization on another model, a short run on MuJoCo
Menagerie's Go1 and its JSON, and bad models refused in one line."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from platform.bench.__main__ import SUITES
from platform.bench.sim2sim import (FOOT_FIELDS, main, model_differences, models_under_test, prepared_robot,
                                   randomization_config, set_ground_friction, trial_models)
from platform.deploy.batch import BatchedController, BatchedMujocoRobots, load_robot
from platform.deploy.controller import joint_targets
from platform.deploy.controller import Controller, place_at_reference
from platform.deploy.robot import MujocoRobot
from platform.deploy.spec import load_spec
from platform.play import FALL_DEFAULTS, fallen

REPO = Path(__file__).resolve().parents[1]
MENAGERIE = Path(os.environ.get("GO1_SHARED_DIR", REPO.parent / "shared")) / "reference" / "menagerie_go1" / "scene.xml"
TRAINING_STACK = ("torch", "torchrl", "tensordict", "hydra", "omegaconf")


@pytest.fixture(scope="module")
def menagerie() -> Path:
    if not MENAGERIE.is_file():
        pytest.fail(f"MuJoCo Menagerie's Go1 not found at {MENAGERIE} (../shared/reference/menagerie_go1)")
    return MENAGERIE


def test_batched_robots_follow_the_single_robot_backend(tiny_policy_dir: Path, menagerie: Path) -> None:
    """Row i of the batch and a MujocoRobot given row i's targets (5 ms latency) keep the same states, feet, trunk
    contact and falls, step for step; the batched observation and targets are the Controller's, row by row."""
    spec = load_spec(tiny_policy_dir)
    robots = BatchedMujocoRobots(load_robot(menagerie, spec.joint_names, spec.torque_limits, latency_s=0.005), 2)
    ctl = BatchedController(tiny_policy_dir, robots)
    ctl.reset(command="stand")
    frame, ahead = ctl.sm.last_frame, ctl.sm.frames_ahead(2)
    singles = [MujocoRobot(menagerie, spec.joint_names, spec.torque_limits, latency_s=0.005) for _ in range(2)]
    for single in singles:
        place_at_reference(single, frame, ahead, spec)
    rng = np.random.default_rng(0)
    worst, falls = 0.0, np.zeros(2, bool)
    for _ in range(150):  # random targets: the trunk rocks, a foot lifts, one robot may fall
        q_des = frame[7:19] + 0.4 * rng.standard_normal((2, 12))
        robots.write(q_des, spec.kp, spec.kd)
        robots.advance()
        contact, height = robots.feet()
        for i, single in enumerate(singles):
            single.write(q_des[i], spec.kp, spec.kd)
            single.advance()
            worst = max(worst, float(np.abs(single.data.qpos - robots._qpos[i]).max()))
            assert np.array_equal(single.feet()[0], contact[i]) and np.allclose(single.feet()[1], height[i], atol=1e-12)
            assert single.trunk_contact() == robots.trunk_contact()[i]
            assert fallen(single, FALL_DEFAULTS) == fallen(robots, FALL_DEFAULTS)[i]
        falls |= fallen(robots, FALL_DEFAULTS) & robots.trunk_contact()
    assert worst <= 1e-12, worst
    assert falls.any() and not falls.all()  # both outcomes compared: a robot fell on its trunk, one did not
    single = Controller(tiny_policy_dir, MujocoRobot(menagerie, spec.joint_names, spec.torque_limits))  # its own robot aside
    window, action, q_des, _, _ = single.compute(singles[0].read())
    assert np.array_equal(ctl.observer(robots.read(), window)[0], single.observer(singles[0].read(), window))
    assert np.allclose(joint_targets(spec, window, action[None])[0], q_des, atol=1e-12)


def test_motor_strength_scales_the_gains_and_the_torque_limits(tiny_policy_dir: Path) -> None:
    """Strength 0.8: the states of a robot whose kp, kd and torque limits are 0.8 x the policy's."""
    spec = load_spec(tiny_policy_dir)
    path = REPO / "envs" / "go1" / "go1.xml"
    robots = BatchedMujocoRobots(load_robot(path, spec.joint_names, spec.torque_limits), 1, motor_strength=0.8)
    weak = MujocoRobot(path, spec.joint_names, 0.8 * spec.torque_limits)
    frame = np.concatenate([[0, 0, 0.3, 1, 0, 0, 0], spec.default_pose])
    robots.place(frame, np.stack([frame, frame]), spec)
    place_at_reference(weak, frame, np.stack([frame, frame]), spec)
    for t in range(60):
        q_des = spec.default_pose + 0.5 * np.sin(0.2 * t)
        robots.write(q_des[None], spec.kp, spec.kd)
        weak.write(q_des, 0.8 * spec.kp, 0.8 * spec.kd)
        robots.advance()
        weak.advance()
    assert np.abs(weak.data.qpos - robots._qpos[0]).max() <= 1e-9
    assert np.allclose(robots.rows[0].model.actuator_ctrlrange[robots.actuators, 1], 0.8 * spec.torque_limits)


def test_paper_randomization_maps_onto_menagerie(tiny_policy_dir: Path, menagerie: Path) -> None:
    """Each trial's Menagerie model: masses and sizes scaled (the world and the floor kept), and the ground friction
    it drew is the friction MuJoCo gives a foot-floor contact (its feet have priority 1 over the floor's 0)."""
    spec = load_spec(tiny_policy_dir)
    robot = load_robot(menagerie, spec.joint_names, spec.torque_limits)
    models, notes = trial_models(robot, randomization_config("paper"), None, 3, np.random.default_rng(0))
    nominal, floor = robot.model, mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert len(models) == 3 and notes["floor_geom"] == "floor" and notes["mass_scaled_bodies"] == nominal.nbody - 1
    for m in models:
        ratio = m.body_mass[1:] / nominal.body_mass[1:]
        assert m.body_mass[0] == nominal.body_mass[0] and np.all((ratio > 0.7) & (ratio < 1.3)) and np.ptp(ratio) > 0
        assert np.array_equal(m.geom_size[floor], nominal.geom_size[floor])
        data = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, data, 0)
        mujoco.mj_forward(m, data)
        feet = [i for i in range(data.ncon) if floor in (data.contact.geom1[i], data.contact.geom2[i])]
        mu = m.geom_friction[floor, 0]
        assert feet and 0.4 <= mu <= 1.2 and all(data.contact.friction[i, 0] == pytest.approx(mu) for i in feet)
    set_ground_friction(models[0], floor, 0.4)
    assert models[0].geom_friction[mujoco.mj_name2id(models[0], mujoco.mjtObj.mjOBJ_GEOM, "FR"), 0] == 0.4


def test_robust_randomization_scales_menageries_own_joint_damping(tiny_policy_dir: Path, menagerie: Path) -> None:
    """The training's joint-damping draws act on the model's own damping (Menagerie: 2 on thigh and calf, 1 on the
    abduction), joint by joint, within x [0.5, 2.5]; the trunk's free joint keeps its own."""
    spec = load_spec(tiny_policy_dir)
    robot = load_robot(menagerie, spec.joint_names, spec.torque_limits)
    models, notes = trial_models(robot, randomization_config("robust"), None, 4, np.random.default_rng(0))
    nominal = robot.model.dof_damping[robot.qvel_j]
    assert sorted(set(nominal.tolist())) == [1.0, 2.0] and notes["joint_damping_scale"] == [0.5, 2.5]
    for m in models:
        ratio = m.dof_damping[robot.qvel_j] / nominal
        assert np.all((ratio >= 0.5) & (ratio <= 2.5)) and np.unique(ratio).size == 12
        assert np.array_equal(m.dof_damping[:6], robot.model.dof_damping[:6])


def test_ablation_names_menageries_differences_and_undoes_them(tiny_policy_dir: Path, menagerie: Path) -> None:
    """Menagerie differs from the project's model in joint damping, friction cone and foot contacts (not in armature
    or frictionloss); each edit sets those fields to the project's values, by joint and foot name."""
    spec = load_spec(tiny_policy_dir)
    muts = models_under_test(spec, menagerie)
    train, other = (prepared_robot(muts[k], spec, 0.0) for k in ("train", "other"))
    edits = model_differences(train, other)
    assert {"joint_damping", "friction_cone", "foot_contact", "all_of_the_above"} <= set(edits)
    assert "joint_armature" not in edits and "joint_frictionloss" not in edits
    model = copy.copy(other.model)
    edits["all_of_the_above"](model)
    assert np.array_equal(model.dof_damping[other.qvel_j], train.model.dof_damping[train.qvel_j])
    assert model.opt.cone == train.model.opt.cone and model.opt.impratio == train.model.opt.impratio
    for field in FOOT_FIELDS:
        assert np.array_equal(getattr(model, field)[other._find_feet()], getattr(train.model, field)[train._find_feet()]), field
    assert not np.array_equal(other.model.dof_damping[other.qvel_j], train.model.dof_damping[train.qvel_j])  # the source is kept
    assert not model_differences(train, train)


def test_sim2sim_on_menagerie_reports_both_models(tiny_policy_dir: Path, menagerie: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    """A few trials of a short walk, the kick and the jump, with the paper's randomization: one JSON line with each
    model's figures, finite, and the physics facts (400 Hz, the models' own time steps, Menagerie's servos)."""
    assert SUITES["sim2sim"] == "platform.bench.sim2sim"
    out = tmp_path / "sim2sim.json"
    main([str(tiny_policy_dir), "--model", str(menagerie), "--trials", "2", "--locomotion", "stand:0.3,fast:0.7",
          "--randomization", "paper", "--out", str(out), "--no-progress"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result == json.loads(out.read_text())
    assert set(result["models"]) == {"train", "other"} and result["trials_per_s"] > 0
    for name, m in result["models"].items():
        assert m["trials"] == 2 and m["locomotion_trials"] == 2
        for key in ("falls", "velocity_rmse_mps", "joint_rmse_rad"):
            assert isinstance(m[key], float) and np.isfinite(m[key]), (name, key)
        assert all(isinstance(m[k], int) and 0 <= m[k] <= 2 for k in ("kick_success", "jump_success"))
        assert set(m["scenarios"]) == {"script0", "kick", "jump"}
        assert np.isfinite(m["scenarios"]["kick"]["pitch_deg_median"]) and np.isfinite(m["scenarios"]["jump"]["forward_m_median"])
        assert m["physics_hz"] == 400.0 and m["randomization"]["floor_geom"] == "floor"
    assert result["models"]["train"]["model_timestep_s"] == pytest.approx(0.0025)
    assert result["models"]["other"]["model_timestep_s"] == pytest.approx(0.002)
    assert result["models"]["other"]["servos"]["were"] == {"position servo (kp 100, kd 0)": 12}


def _legs_without_feet(path: Path) -> Path:
    """A free body with the Go1's 12 leg joints and their motors, but no foot geoms."""
    mass = "<inertial pos='0 0 0' mass='0.5' diaginertia='1e-3 1e-3 1e-3'/>"
    legs = "".join(
        f"<body name='{leg}_hip' pos='{x} {y} 0'>{mass}<joint name='{leg}_hip_joint' axis='1 0 0'/>"
        f"<body name='{leg}_thigh'>{mass}<joint name='{leg}_thigh_joint' axis='0 1 0'/>"
        f"<body name='{leg}_calf' pos='0 0 -0.2'><joint name='{leg}_calf_joint' axis='0 1 0'/>"
        f"<geom name='{leg}_shin' type='capsule' size='0.02' fromto='0 0 0 0 0 -0.2'/></body></body></body>"
        for leg, x, y in (("FR", 0.2, -0.1), ("FL", 0.2, 0.1), ("RR", -0.2, -0.1), ("RL", -0.2, 0.1)))
    motors = "".join(f"<motor joint='{leg}_{j}_joint'/>" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf"))
    path.write_text(f"<mujoco><worldbody><geom name='floor' type='plane' size='1 1 0.1'/><body name='trunk' pos='0 0 0.4'>"
                    f"<freejoint/><geom type='box' size='0.2 0.1 0.05'/>{legs}</body></worldbody>"
                    f"<actuator>{motors}</actuator></mujoco>")
    return path


@pytest.mark.parametrize(("model", "message"), [
    ("box", r"lacks the Go1 joint(s) ['FR_hip_joint'"),
    ("legs", "no foot geom named FR_foot or FR"),
    ("missing", "no such MJCF file"),
])
def test_a_model_it_cannot_run_is_one_line_naming_what_is_missing(tiny_policy_dir: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture, model: str, message: str) -> None:
    path = {"box": tmp_path / "box.xml", "legs": _legs_without_feet(tmp_path / "legs.xml"), "missing": tmp_path / "none.xml"}[model]
    if model == "box":
        path.write_text("<mujoco><worldbody><body><freejoint/><geom type='box' size='.1 .1 .1'/></body></worldbody></mujoco>")
    with pytest.raises(SystemExit) as exit_:
        main([str(tiny_policy_dir), "--model", str(path), "--trials", "1", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and message in err and str(path) in err and len(err.splitlines()) == 1, err


def test_the_batch_stays_outside_the_training_stack() -> None:
    code = ("import sys, json; import platform.deploy.batch; "
            f"print(json.dumps([m for m in {TRAINING_STACK!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.mark.slow  # six variants x three scenarios: about a minute
def test_ablation_writes_its_rows_plot_and_table(tiny_policy_dir: Path, menagerie: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    """--ablate: the project's model, Menagerie as it is, then Menagerie with each difference set to ours; the JSON,
    the bar plot and the markdown table, one row per variant."""
    out = tmp_path / "ablate.json"
    main([str(tiny_policy_dir), "--model", str(menagerie), "--trials", "1", "--locomotion", "stand:0.2,fast:0.3",
          "--ablate", "--out", str(out), "--no-progress"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    settings = [r["setting"] for r in result["rows"]]
    assert settings[:2] == ["project model", "other model"] and "other, joint_damping as ours" in settings
    assert settings[-1] == "other, all_of_the_above as ours"
    assert [list(r["models"]) for r in result["rows"]] == [["train"]] + [["other"]] * (len(settings) - 1)
    assert out.with_suffix(".png").stat().st_size > 10_000
    table = out.with_suffix(".md").read_text().splitlines()
    assert len(table) == 2 + len(settings) and table[3].startswith("| other model | other (menagerie_go1/scene.xml) |")
