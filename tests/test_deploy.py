"""The controller runtime (platform/deploy) outside the training stack: its imports, its observation
against the training env's, its robot backend against the training physics, play and its bad inputs."""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from platform import go1
from envs.go1.robot import RobotConfig, load_model
from envs.physics import BatchedPhysics
from platform.deploy.controller import Controller
from platform.deploy.robot import MujocoRobot, RobotError
from platform.deploy.spec import load_spec
from platform.motion.folder import load_library
from platform.motion.state_machine import CommandError, StateMachine, parse_script, synthesize
from platform.play import Script, make_robot

REPO = Path(__file__).resolve().parents[1]
MENAGERIE = Path(os.environ.get("GO1_SHARED_DIR", REPO.parent / "shared")) / "reference" / "menagerie_go1" / "scene.xml"
TRAINING_STACK = ("torch", "torchrl", "tensordict", "hydra", "omegaconf")
SCRIPT = "stand:0.5,fast:1.5,fast-left:1,stand:0.5,kick,stand:0.5"


def _issue_frames(library, script: str) -> list[int]:  # noqa: ANN001
    """The frames before which synthesize issues each command of ``script`` (the first at 0)."""
    sm, frames, t = StateMachine(library, seed=0), [], 0
    for name, seconds in parse_script(script, list(library.states), list(library.skills)):
        sm.command(name)
        frames.append(t)
        if seconds is not None:
            for _ in range(int(round(seconds * sm.fps))):
                sm.step()
                t += 1
        else:
            sm.step()
            t += 1
            while not sm.skill_done:
                sm.step()
                t += 1
    return frames


def test_the_runtime_runs_a_control_loop_without_the_training_stack(tiny_policy_dir: Path) -> None:
    code = f"""
import json, sys
from platform.deploy.controller import Controller
from platform.deploy.robot import MujocoRobot
from platform.deploy.spec import load_spec
from envs.go1.robot import load_model
spec = load_spec({str(tiny_policy_dir)!r})
robot = MujocoRobot(load_model(), spec.joint_names, spec.torque_limits)
controller = Controller({str(tiny_policy_dir)!r}, robot)
labels = set()
for i in range(300):
    if i == 20:
        controller.command("fast")
    labels.add(controller.step().label["label"])
import platform.play  # the command line too
print(json.dumps({{"loaded": [m for m in {TRAINING_STACK!r} if m in sys.modules], "labels": sorted(labels)}}))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["loaded"] == []
    assert "stand->fast" in result["labels"]  # the command reached the state machine


def test_the_runtime_observation_is_the_training_envs_for_the_same_state_and_reference(tiny_policy_dir: Path) -> None:
    """The training env (noise off) and the runtime, on the same MuJoCo state and the same command script
    (the env on the script's synthesized reference, the runtime's state machine online), give the same
    638 numbers within 1e-6, wherever the window does not yet show a command that comes later (the
    offline reference knows the future commands; a controller cannot)."""
    from platform.learning.checkpoint import load_run, make_policy_env
    from torchrl.envs.utils import step_mdp

    spec = load_spec(tiny_policy_dir)
    library = load_library(spec.library_dir)
    reference = synthesize(library, SCRIPT, seed=0)
    issues = _issue_frames(library, SCRIPT)[1:] + [reference.num_frames]
    env = make_policy_env(load_run(spec.training["run_dir"]), [reference], num_envs=1, seed=0, init="start", randomization="none")
    index = env.base_env.physics.index
    robot = make_robot(spec)
    controller = Controller(tiny_policy_dir, robot)
    skills = list(library.skills)
    runner = Script(SCRIPT, [c for c in controller.commands if c not in skills], skills, spec.control_hz)
    controller.reset(command=runner.first)
    runner.start()
    td, compared, worst = env.reset(), 0, 0.0
    for t in range(reference.num_frames - 2):
        qpos, qvel = env.base_env.physics.qpos[0].copy(), env.base_env.physics.qvel[0].copy()
        robot.set_state(qpos[index.root_qpos[:3]], qpos[index.root_qpos[3:]], qpos[index.joint_qpos],
                        qvel[index.root_qvel[:3]], qvel[index.root_qvel[3:]], qvel[index.joint_qvel], clear_penetration=False)
        due = runner.due(t + 1, controller.sm.skill_done)
        if due:
            controller.command(due)
        window, action, _, _, _ = controller.compute(robot.read())
        runtime = controller.observer(robot.read(), window)
        trained = td["observation"][0].numpy()
        valid = min(spec.horizon, next(f for f in issues if f > t + 1) - 2 - t, reference.num_frames - 2 - t)
        end = spec.layout["reference_window"][0] + 19 * max(valid, 0)
        worst = max(worst, float(np.abs(runtime[:end] - trained[:end]).max()))
        compared += end
        td["action"] = torch.from_numpy(action)[None]
        td = env.step(td)
        if bool(td["next", "done"].any()):
            break
        td = step_mdp(td)
        controller.sm.step()
    env.close()
    assert t > 300 and compared > 300 * 300  # most of the script, most of each window
    assert worst <= 1e-6, worst


def test_the_mujoco_backend_is_the_training_physics() -> None:
    """The PD law as torque motors (the runtime) against the training's position servos: the same states."""
    cfg = RobotConfig.from_cfg(None)
    physics = BatchedPhysics(cfg, 1, 1)
    stand = physics.stand_qpos.copy()
    physics.set_state(np.array([0]), stand[None], np.zeros((1, physics.index.nv)))
    robot = MujocoRobot(load_model(cfg), go1.JOINT_NAMES, go1.TORQUE_LIMITS)
    robot.set_state(stand[:3], stand[3:7], stand[7:], clear_penetration=False)
    for t in range(200):
        q_des = np.clip(go1.STAND_JOINTS + 0.3 * np.sin(0.05 * t + np.arange(12)), go1.JOINT_LOWER, go1.JOINT_UPPER)
        physics.step(q_des[None])
        robot.write(q_des, cfg.kp, cfg.kd)
        robot.advance()
    np.testing.assert_allclose(robot.data.qpos, physics.qpos[0], atol=1e-9)
    np.testing.assert_allclose(robot.data.qvel, physics.qvel[0], atol=1e-7)


def test_latency_delays_the_motor_command_by_whole_physics_steps() -> None:
    """10 ms at 400 Hz: a command reaches the motors 4 physics steps (one tick) later, exactly."""
    late = MujocoRobot(load_model(), go1.JOINT_NAMES, go1.TORQUE_LIMITS, latency_s=0.010)
    now = MujocoRobot(load_model(), go1.JOINT_NAMES, go1.TORQUE_LIMITS)
    for robot in (late, now):
        robot.set_state(np.array([0, 0, 0.29]), np.array([1.0, 0, 0, 0]), go1.STAND_JOINTS)
        robot.hold(go1.STAND_JOINTS, 150.0, 2.0)
    assert late.latency_steps == 4
    previous = go1.STAND_JOINTS
    for t in range(60):
        q_des = go1.STAND_JOINTS + 0.2 * np.sin(0.1 * t)
        late.write(q_des, 150.0, 2.0)
        now.write(previous, 150.0, 2.0)  # what the late robot's motors are given during this tick
        late.advance()
        now.advance()
        previous = q_des
    np.testing.assert_array_equal(late.data.qpos, now.data.qpos)


def test_menagerie_go1_runs_on_the_backend_at_400_hz() -> None:
    if not MENAGERIE.is_file():
        pytest.fail(f"MuJoCo Menagerie's Go1 not found at {MENAGERIE} (../shared/reference/menagerie_go1)")
    robot = MujocoRobot(MENAGERIE, go1.JOINT_NAMES, go1.TORQUE_LIMITS)
    assert robot.physics_hz == 400.0 and robot.model_timestep == pytest.approx(0.002) and robot.substeps == 4
    lift = robot.set_state(np.array([0, 0, 0.25]), np.array([1.0, 0, 0, 0]), go1.STAND_JOINTS)
    assert lift >= 0.0
    robot.hold(go1.STAND_JOINTS, 150.0, 2.0)
    for _ in range(100):
        robot.advance()
    assert robot.base_pos[2] > 0.2  # held up by the PD law on its own collision geoms
    contact, height = robot.feet()
    assert contact.all() and np.all((height > -0.03) & (height < 0.01))  # its soft feet (solimp width 31 mm) sink ~2 cm


def test_a_model_without_the_go1_joints_is_refused_by_name(tmp_path: Path) -> None:
    box = tmp_path / "box.xml"
    box.write_text("<mujoco><worldbody><body><freejoint/><geom type='box' size='.1 .1 .1'/></body></worldbody></mujoco>")
    with pytest.raises(RobotError, match=r"lacks the Go1 joint\(s\) \['FR_hip_joint'"):
        MujocoRobot(box, go1.JOINT_NAMES, go1.TORQUE_LIMITS)


def test_an_unknown_command_is_refused_with_the_allowed_ones(tiny_policy_dir: Path) -> None:
    spec = load_spec(tiny_policy_dir)
    controller = Controller(tiny_policy_dir, make_robot(spec))
    with pytest.raises(CommandError, match=r"unknown command 'dance'; allowed: stand, .*kick, jump"):
        controller.command("dance")


def test_play_runs_a_script_in_order_and_reports_it(tiny_policy_dir: Path, tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "platform.play", str(tiny_policy_dir), "--commands", "stand:0.5,slow:1,kick,stand:0.5",
         "--json", str(tmp_path / "play.json")],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == json.loads((tmp_path / "play.json").read_text())
    for key in ("seconds", "falls", "velocity_rmse_mps", "joint_rmse_rad", "posture_rmse_rad", "real_time_factor",
                "policy_p99_us", "step_p99_us"):
        assert np.isfinite(result[key]), key
    assert [c["command"] for c in result["commands"]] == ["stand", "slow", "kick", "stand"]
    reached = [c["reached_s"] for c in result["commands"]]
    assert None not in reached and reached == sorted(reached)  # every command reached, in order
    assert set(result["skills"]) == {"kick"} and np.isfinite(result["skills"]["kick"]["pitch_deg"])


def test_play_records_a_real_time_video_written_whole(tiny_policy_dir: Path, tmp_path: Path) -> None:
    import imageio.v2 as iio

    out = subprocess.run([sys.executable, "-m", "platform.play", str(tiny_policy_dir), "--commands", "stand:2", "--seconds", "0.6",
                          "--record", str(tmp_path / "play.mp4")], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    reader = iio.get_reader(tmp_path / "play.mp4")
    assert reader.get_meta_data()["fps"] == 50 and reader.count_frames() == 30  # every second 100 Hz tick: real time
    assert not list(tmp_path.glob(".play.mp4*"))  # written whole


@pytest.mark.parametrize(("argv", "message"), [
    (["--commands", "stand:1,dance:2"], "unknown command 'dance'"),
    (["--model", "/nonexistent.xml"], "no such MJCF file"),
    (["--seconds", "-1"], "--seconds must be > 0"),
])
def test_play_refuses_bad_input_in_one_line(tiny_policy_dir: Path, argv: list[str], message: str) -> None:
    out = subprocess.run([sys.executable, "-m", "platform.play", str(tiny_policy_dir), *argv], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_play_refuses_a_folder_that_is_no_policy(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "platform.play", str(tmp_path)], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and "neither a policy folder" in out.stderr


def test_a_key_in_mujocos_viewer_commands_the_controller(tiny_policy_dir: Path) -> None:
    """play --viewer on a virtual screen (Xvfb): the key K reaches the controller as the kick command."""
    for tool in ("Xvfb", "xdotool"):
        if not any((Path(d) / tool).is_file() for d in os.environ.get("PATH", "/usr/bin").split(os.pathsep)):
            pytest.fail(f"{tool} not found: `make test` installs Debian's xvfb and xdotool")
    ready, told = os.pipe()  # Xvfb writes the display it took there once it accepts clients
    screen = subprocess.Popen(["Xvfb", "-displayfd", str(told), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(told,))
    os.close(told)
    told_display = b""
    while not told_display.endswith(b"\n") and select.select([ready], [], [], 30)[0]:
        chunk = os.read(ready, 32)
        if not chunk:
            break
        told_display += chunk
    os.close(ready)
    if not told_display.strip():
        screen.kill()
        pytest.fail(f"Xvfb did not start (exit code {screen.poll()})")
    display = ":" + told_display.decode().strip()
    env = os.environ | {"DISPLAY": display, "MUJOCO_GL": "glfw"}
    try:
        play = subprocess.Popen([sys.executable, "-m", "platform.play", str(tiny_policy_dir), "--viewer", "--seconds", "8"],
                                cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        found = subprocess.run(["xdotool", "search", "--sync", "--name", "MuJoCo"], env=env, capture_output=True,
                               text=True, timeout=60)
        assert found.stdout.split(), f"no viewer window: {found.returncode} {found.stderr!r}; play: {play.poll()}"
        window = found.stdout.split()[0]
        time.sleep(1.0)  # the viewer's first frames
        subprocess.run(["xdotool", "windowfocus", "--sync", window], env=env, check=True, timeout=10)
        subprocess.run(["xdotool", "key", "k"], env=env, check=True, timeout=10)  # to the focused window, as typed
        out, err = play.communicate(timeout=60)
    finally:
        screen.terminate()
        screen.wait(timeout=10)
    assert play.returncode == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert [c["command"] for c in result["commands"]] == ["kick"], result["commands"]
    assert result["commands"][0]["reached_s"] is not None  # the state machine played it


SHIPPED = REPO / "policies" / "go1_multi_skill"


def test_the_shipped_policy_plays_the_default_script_as_make_play_does() -> None:
    """The committed policy on the default script (conf/scenario/play.yaml), the project's model: every command
    reached in order, no fall, the kick and the jump at conf/evaluate.yaml's bars."""
    import yaml

    from platform.play import DEFAULT_SCRIPT, play

    bars = yaml.safe_load((REPO / "conf" / "evaluate.yaml").read_text())["skills"]
    result = play(Controller(SHIPPED, make_robot(load_spec(SHIPPED))), script=DEFAULT_SCRIPT)
    assert [c["command"] for c in result["commands"]] == [name for name, _ in parse_script(
        DEFAULT_SCRIPT, list(load_library(SHIPPED / "library").states), ["kick", "jump"])]
    reached = [c["reached_s"] for c in result["commands"]]
    assert None not in reached and reached == sorted(reached)
    assert result["falls"] == 0
    kick, jump = result["skills"]["kick"], result["skills"]["jump"]
    assert kick["pitch_deg"] >= bars["kick_pitch_deg"] and kick["foot_m"] >= bars["kick_foot_height_m"], kick
    assert jump["forward_m"] >= bars["jump_forward_m"], jump
