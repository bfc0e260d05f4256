"""`python -m platform.play POLICY_DIR_OR_RUN_DIR`: the trained policy as a controller that answers commands.

Commands come from a script (``--commands "stand:2,fast:4,fast-left:3,stand:1,kick,jump"``: a state
for that many seconds, a skill once, as ``python -m platform.motion synth`` reads scripts; the default
is conf/scenario/play.yaml's, the one above), or live:
``--viewer`` (MuJoCo's native viewer; keys 1-9 the states in order, K kick, J jump, space stand) or
``--web`` (a page on http://127.0.0.1:PORT with a button per command and the robot in 3D, for a
headless server through a forwarded port). Without a script or a live input the default script runs.

The controller (platform/deploy) runs the ONNX policy with numpy, mujoco and onnxruntime only. A run
folder (a training run) is exported first, once, to RUN_DIR/policy (``python -m platform.export``).

Options: ``--model MJCF`` (another Go1 model with the same joint names; default: the project's, with
the policy's training robot settings), ``--seconds S`` (run length; default: the script's own),
``--seed S`` (the state machine's), ``--record out.mp4`` (50 fps, real time), ``--realtime`` (paced to
the wall clock; the viewers always are; otherwise as fast as it computes), ``--latency-ms L`` (the
action reaches the motors L ms later), ``--json FILE``.

It prints one JSON line last: ``{"seconds", "falls", "velocity_rmse_mps", "joint_rmse_rad",
"posture_rmse_rad", "skills": {"kick": {"pitch_deg", "foot_m"}, "jump": {"forward_m"}},
"real_time_factor", "policy_p99_us", "step_p99_us", "commands": [...]}``: the tracking errors as
evals/metrics.py defines them, over every tick; each skill's figures as evals/skills.py measures them
(the kick's largest nose-up pitch and kicking-foot height, the jump's forward distance from take-off
to the end of its return to stand); each command with the time it was issued and the time the state
machine reached it. A fall (the training's termination: trunk too low, tilted or touching the ground)
is counted and the robot put back on the reference, as the training env resets an episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")  # --record renders headless unless the user chose a backend; before mujoco loads

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from envs.go1.robot import RobotConfig, load_model  # noqa: E402
from envs.robot_state import R_G  # noqa: E402
from evals.metrics import tracking_metrics  # noqa: E402
from evals.skills import jump_forward, kick_measures, kicking_foot  # noqa: E402
from evals.tracking import TrackingLog, pitch_up_rad  # noqa: E402
from platform.deploy.controller import Controller, Tick  # noqa: E402
from platform.deploy.robot import MujocoRobot, RobotError  # noqa: E402
from platform.deploy.spec import SPEC_FILE, PolicyFileError, PolicySpec, load_spec  # noqa: E402
from platform.files import written_whole  # noqa: E402
from platform.motion.clip import Clip  # noqa: E402
from platform.motion.rotations import gravity_in_trunk, velocity_in_yaw_frame  # noqa: E402
from platform.motion.state_machine import JOINTS, POS, QUAT, CommandError, parse_script  # noqa: E402
from platform.cli import OneLineArgumentParser
from platform.paths import CONFIG_DIR  # noqa: E402

#: the default script: conf/scenario/play.yaml's, which ``python -m platform.evaluate scenarios=[play]`` runs too
PLAY_SCENARIO = CONFIG_DIR / "scenario" / "play.yaml"
VIDEO_FPS = 50  # every second 100 Hz tick is a frame: the video plays in real time
#: the training's fall criteria where a policy's config lacks them (conf/task/imitation.yaml)
FALL_DEFAULTS = {"min_height": 0.12, "max_tilt": 1.2, "trunk_contact": True}


class PlayError(ValueError):
    """Bad input to play: the message names the argument."""


def default_script() -> str:
    """The command script of conf/scenario/play.yaml."""
    return str(yaml.safe_load(PLAY_SCENARIO.read_text())["commands"])


DEFAULT_SCRIPT = default_script()


# --- the policy and the robot ------------------------------------------------------------------------


def resolve_policy(path: str | Path) -> Path:
    """The policy folder of ``path``: itself if it holds policy.json; a training run's RUN_DIR/policy,
    exported now if it is missing or older than the run's newest checkpoint."""
    path = Path(path)
    if (path / SPEC_FILE).is_file():
        return path
    if (path / "checkpoints").is_dir():
        out = path / "policy"
        checkpoints = sorted((path / "checkpoints").glob("*.pt"))
        if not checkpoints:
            raise PlayError(f"{path}: a run folder without checkpoints; train it first")
        if not (out / SPEC_FILE).is_file() or (out / SPEC_FILE).stat().st_mtime < checkpoints[-1].stat().st_mtime:
            from platform.export import export_policy  # the training stack, for a run folder only  # noqa: PLC0415

            print(f"play: exporting {path} to {out} ...", file=sys.stderr)
            export_policy(path, out, progress=sys.stderr.isatty())
        return out
    raise PlayError(f"{path}: neither a policy folder (no {SPEC_FILE}) nor a training run folder (no checkpoints/)")


def training_robot_config(spec: PolicySpec) -> RobotConfig:
    """The robot settings the policy trained with (its run config's ``robot`` node)."""
    node = dict((spec.training.get("config") or {}).get("robot") or {})
    return RobotConfig.from_cfg(node)


def make_robot(spec: PolicySpec, model: str | Path | None = None, latency_ms: float = 0.0) -> MujocoRobot:
    """The simulated robot: the project's model with the training's robot settings, or the MJCF ``model``
    (its own bodies, contacts and solver options; physics at the policy's physics rate)."""
    robot_cfg = training_robot_config(spec)
    mj_model = load_model(robot_cfg) if model is None else model
    robot = MujocoRobot(mj_model, spec.joint_names, spec.torque_limits, control_hz=spec.control_hz,
                        physics_hz=spec.physics_hz, latency_s=latency_ms / 1000.0)
    if model is None:
        robot.source = str(robot_cfg.mjcf_path)
    return robot


# --- commands ---------------------------------------------------------------------------------------


class Script:
    """A command script played tick by tick with :func:`platform.motion.state_machine.synthesize`'s timing:
    a STATE:SECONDS item holds for that many frames from the frame it is issued before; a skill item
    holds until the skill has played and the machine is back in stand."""

    def __init__(self, script: str, states: list[str], skills: list[str], fps: float) -> None:
        self.items = parse_script(script, states, skills)
        self.fps = fps
        self.index = 0
        self.until: int | None = None  # frames emitted when the current timed item ends

    @property
    def first(self) -> str:
        return self.items[0][0]

    def start(self) -> None:
        """The first item is issued before frame 0 (Controller.reset(command=...)); one frame emitted."""
        self._hold(0, emitted=0)

    def _hold(self, index: int, emitted: int) -> None:
        seconds = self.items[index][1]
        self.until = None if seconds is None else emitted + int(round(seconds * self.fps))

    def due(self, emitted: int, skill_done: bool) -> str | None | bool:
        """Before the tick that emits frame ``emitted``: the command to issue now, None, or False once the
        script has ended."""
        timed_over = self.until is not None and emitted >= self.until
        skill_over = self.until is None and skill_done
        if not (timed_over or skill_over):
            return None
        self.index += 1
        if self.index >= len(self.items):
            return False
        self._hold(self.index, emitted)
        return self.items[self.index][0]


class LiveCommands:
    """Commands from a live input (viewer keys, web buttons): queued to the controller as they arrive."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller

    def __call__(self, name: str) -> None:
        try:
            self.controller.command(name)
        except CommandError as error:
            print(f"play: {error}", file=sys.stderr)


def viewer_keys(commands: list[str], skills: list[str]) -> dict[int, str]:
    """Key codes (GLFW) -> commands: 1-9 the states in order, K kick, J jump, space stand."""
    keys: dict[int, str] = {}
    states = [c for c in commands if c not in skills]
    for i, state in enumerate(states[:9]):
        keys[ord(str(i + 1))] = state
    for skill in skills:
        keys[ord(skill[0].upper())] = skill
    if "stand" in states:
        keys[32] = "stand"
    return keys


# --- recording ---------------------------------------------------------------------------------------


@dataclasses.dataclass
class Recorder:
    """Per tick: what the metrics read (evals/tracking.py's TrackingLog fields) and the controller's times."""

    velocity: list = dataclasses.field(default_factory=list)
    reference: list = dataclasses.field(default_factory=list)
    frame: list = dataclasses.field(default_factory=list)
    robot_state: list = dataclasses.field(default_factory=list)
    action: list = dataclasses.field(default_factory=list)
    foot_contact: list = dataclasses.field(default_factory=list)
    foot_height: list = dataclasses.field(default_factory=list)
    trunk_pos: list = dataclasses.field(default_factory=list)
    trunk_quat: list = dataclasses.field(default_factory=list)
    fell: list = dataclasses.field(default_factory=list)
    label: list = dataclasses.field(default_factory=list)
    policy_s: list = dataclasses.field(default_factory=list)
    compute_s: list = dataclasses.field(default_factory=list)

    def add(self, tick: Tick, robot: MujocoRobot, fell: bool) -> None:
        state = robot.read()
        quat = state.quat[None]
        self.velocity.append(velocity_in_yaw_frame(quat, robot.base_lin_vel[None], state.omega[None])[0])
        self.robot_state.append(np.concatenate([state.q_j, state.dq_j, state.omega, gravity_in_trunk(quat)[0]]))
        self.reference.append(tick.reference)
        self.frame.append(tick.frame)
        self.action.append(tick.action)
        contact, height = robot.feet()
        self.foot_contact.append(contact)
        self.foot_height.append(height)
        self.trunk_pos.append(robot.base_pos)
        self.trunk_quat.append(state.quat)
        self.fell.append(fell)
        self.label.append(tick.label)
        self.policy_s.append(tick.policy_s)
        self.compute_s.append(tick.compute_s)

    def log(self, dt: float) -> TrackingLog:
        """One episode (B = 1) of the ticks recorded, every tick counted."""
        t = len(self.velocity)
        arr = lambda name: np.asarray(getattr(self, name))[None]  # noqa: E731
        fell = np.asarray(self.fell, dtype=bool)[None]
        return TrackingLog(
            dt=dt, velocity=arr("velocity"), reference=arr("reference"), robot_state=arr("robot_state"), action=arr("action"),
            foot_contact=arr("foot_contact"), reward=np.zeros((1, t)), terminated=fell, truncated=np.zeros((1, t), bool),
            alive=np.ones((1, t), bool), clip_index=np.full((1, t), -1), clip_time=np.full((1, t), -1),
            trunk_pos=arr("trunk_pos"), trunk_quat=arr("trunk_quat"), foot_height=arr("foot_height"),
        )


def fall_criteria(spec: PolicySpec) -> dict[str, Any]:
    """The policy's training fall criteria (task.termination: min_height, max_tilt, trunk_contact)."""
    return FALL_DEFAULTS | dict(((spec.training.get("config") or {}).get("task") or {}).get("termination") or {})


def fallen(robot: Any, termination: dict[str, Any]) -> Any:
    """The training's fall: trunk below min_height, tilted beyond max_tilt, or (trunk_contact) touching the ground.
    One MujocoRobot: a bool; a batch (platform.deploy.batch.BatchedMujocoRobots): (B,) bool."""
    quat = np.asarray(robot.read().quat)
    r_g = gravity_in_trunk(quat.reshape(-1, 4))
    low = np.asarray(robot.base_pos).reshape(-1, 3)[:, 2] < float(termination["min_height"])
    tilted = -r_g[:, 2] < np.cos(float(termination["max_tilt"]))
    out = low | tilted | (bool(termination["trunk_contact"]) & np.asarray(robot.trunk_contact()).reshape(-1))
    return bool(out[0]) if quat.ndim == 1 else out


def skill_figures(rec: Recorder) -> dict[str, dict[str, float]]:
    """Each skill's figures over its occurrences (the weakest one where it ran more than once): the kick's
    largest pitch (deg) and kicking-foot height (m) over its clip; the jump's forward distance (m) from its
    first tick to the last tick before the next command (the return to stand included)."""
    kinds = [lab["kind"] == "skill" for lab in rec.label]
    labels = [lab["label"] for lab in rec.label]
    t = len(labels)
    out: dict[str, dict[str, Any]] = {}
    start = 0
    while start < t:
        if not kinds[start]:
            start += 1
            continue
        skill = labels[start]
        end = start
        while end < t and labels[end] == skill:
            end += 1
        # the skill's segment runs on through the stand it returns to, until the next command takes over
        tail = end
        while tail < t and rec.label[tail]["command"] == "stand" and not kinds[tail]:
            tail += 1
        alive = np.zeros((1, t), bool)
        if skill == "kick":
            alive[0, start:end] = True
            frames = np.asarray(rec.frame[start:end])
            ref = Clip("kick", "synthetic", 100.0, False, frames[:, POS], frames[:, QUAT], frames[:, JOINTS], "kick")
            foot = kicking_foot(ref)
            pitch = pitch_up_rad(np.asarray(rec.robot_state)[None, :, R_G])
            got = kick_measures(pitch, np.asarray(rec.foot_height)[None], alive, foot)
            figures = {"pitch_deg": float(got["pitch_deg"][0]), "foot_m": float(got["foot_height_m"][0])}
        elif skill == "jump":
            alive[0, start:tail] = True
            forward = jump_forward(np.asarray(rec.trunk_pos)[None], np.asarray(rec.trunk_quat)[None], alive, start)
            figures = {"forward_m": float(forward[0])}
        else:
            figures = {}
        entry = out.setdefault(skill, {"count": 0})
        entry["count"] += 1
        for key, value in figures.items():
            entry[key] = min(entry.get(key, np.inf), value)
        start = tail
    return out


def executed(events: list[tuple[int, str]], rec: Recorder, dt: float) -> list[dict[str, Any]]:
    """Each command issued (frame, name: before the state machine emitted that frame) with the time of the first
    frame it emitted of that state's loop or that skill (None if it never did); times in seconds of frames."""
    out = []
    for frame, name in events:
        # tick i (0-based) emits frame i + 1 and records its label
        reached = next((i + 1 for i in range(max(frame - 1, 0), len(rec.label)) if rec.label[i]["label"] == name), None)
        out.append({"command": name, "issued_s": round(frame * dt, 3),
                    "reached_s": None if reached is None else round(reached * dt, 3)})
    return out


def percentile_us(seconds: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(seconds) * 1e6, q)) if seconds else float("nan")


# --- the loop ----------------------------------------------------------------------------------------


def play(
    controller: Controller,
    *,
    script: str | None = DEFAULT_SCRIPT,
    seconds: float | None = None,
    realtime: bool = False,
    record: Path | None = None,
    on_tick: Callable[[Tick], bool] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Run the controller on a simulated robot until the script ends (or ``seconds``; a live session: until
    ``on_tick`` returns False) and measure it; the result is play's JSON object."""
    robot = controller.robot
    if not isinstance(robot, MujocoRobot):
        raise PlayError("play: needs a simulated robot (platform.deploy.robot.MujocoRobot)")
    spec, dt = controller.spec, controller.dt
    termination = fall_criteria(spec)
    runner = None
    events: list[tuple[int, str]] = []  # (frame, command): issued before the state machine emitted that frame
    if script is not None:
        skills = [c for c in controller.commands if c in controller.library.skills]
        runner = Script(script, [c for c in controller.commands if c not in skills], skills, spec.control_hz)
        controller.reset(command=runner.first)
        runner.start()
        events.append((0, runner.first))
    else:
        controller.reset()
    limit = None if seconds is None else int(round(seconds * spec.control_hz))
    video = _Video(robot, record) if record is not None else None
    rec, falls = Recorder(), 0
    wall0 = time.perf_counter()
    bar = _progress(progress, limit)
    ok = False
    try:
        while limit is None or controller.steps < limit:
            if runner is not None:
                due = runner.due(controller.steps + 1, controller.sm.skill_done)
                if due is False:
                    if limit is None:
                        break
                    runner = None
                elif due is not None:
                    controller.command(due)
            tick = controller.step()
            events += [(controller.steps, name) for name in tick.commands]
            fell = fallen(robot, termination)
            rec.add(tick, robot, fell)
            if video is not None:
                video.frame(controller.steps)
            if fell:
                falls += 1
                controller.restart_from_reference()
            if on_tick is not None and on_tick(tick) is False:
                break
            if realtime:
                lag = wall0 + controller.time_s - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
            if bar is not None:
                bar.update(1)
        ok = True
    except KeyboardInterrupt:  # a live session ends with Ctrl-C: measured as far as it ran
        ok = True
    finally:
        if bar is not None:
            bar.close()
        if video is not None:
            video.close(keep=ok)
    wall = time.perf_counter() - wall0
    if not rec.velocity:
        raise PlayError("play: no tick ran (--seconds 0?)")
    metrics = tracking_metrics(rec.log(dt))
    result = {
        "seconds": round(controller.time_s, 3),
        "falls": falls,
        "velocity_rmse_mps": metrics["velocity_rmse_mps"],
        "joint_rmse_rad": metrics["joint_rmse_rad"],
        "posture_rmse_rad": metrics["posture_rmse_rad"],
        "skills": skill_figures(rec),
        "real_time_factor": controller.time_s / wall if wall > 0 else float("inf"),
        "policy_p99_us": percentile_us(rec.policy_s, 99),
        "step_p99_us": percentile_us(rec.compute_s, 99),
        "commands": executed(events, rec, dt),
        "model": robot.source,  # the MJCF (the project's: envs/go1/go1.xml with the policy's robot settings)
        "physics_hz": robot.physics_hz,
        "model_timestep_s": robot.model_timestep,
        "latency_ms": robot.latency_steps / robot.physics_hz * 1000.0,
    }
    if record is not None:
        result["video"] = str(record)
    return result


def _progress(enabled: bool, total: int | None):  # noqa: ANN202
    if not enabled:
        return None
    from tqdm import tqdm  # noqa: PLC0415 (optional: a progress bar on a terminal)

    return tqdm(total=total, unit="tick", desc="play", file=sys.stderr, leave=False)


class _Video:
    """An MP4 of the run: every second tick rendered (50 fps: real time), the camera following the trunk."""

    def __init__(self, robot: MujocoRobot, path: Path, width: int = 640, height: int = 480) -> None:
        import imageio.v2 as imageio  # noqa: PLC0415 (only when recording)
        import mujoco  # noqa: PLC0415

        self.robot = robot
        self.path = Path(path)
        self.renderer = mujoco.Renderer(robot.model, height=height, width=width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = robot.trunk_body
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.6, 120.0, -20.0
        self._whole = written_whole(self.path, ".tmp.mp4")
        tmp = self._whole.__enter__()
        self.writer = imageio.get_writer(str(tmp), fps=VIDEO_FPS, codec="libx264", quality=7, macro_block_size=8,
                                         format="FFMPEG")
        self.every = max(1, int(round(robot.control_hz / VIDEO_FPS)))

    def frame(self, step: int) -> None:
        if step % self.every:
            return
        self.renderer.update_scene(self.robot.data, camera=self.camera)
        self.writer.append_data(self.renderer.render())

    def close(self, keep: bool = True) -> None:
        """Finish the file and move it into place (``keep``), or drop it (the run failed)."""
        self.writer.close()
        self.renderer.close()
        if keep:
            self._whole.__exit__(None, None, None)
        else:
            self._whole.__exit__(RuntimeError, RuntimeError("play failed"), None)


# --- command line ------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(prog="python -m platform.play", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", type=Path, help="an exported policy folder (policy.json + policy.onnx) or a training run folder")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--commands", default=None, help=f"a command script (default: {DEFAULT_SCRIPT!r} without a live input)")
    live.add_argument("--viewer", action="store_true", help="MuJoCo's viewer with keys: 1-9 states, K kick, J jump, space stand")
    live.add_argument("--web", action="store_true", help="a web page with a button per command on http://HOST:PORT")
    p.add_argument("--port", type=int, default=8080, help="--web's port (default 8080)")
    p.add_argument("--host", default="127.0.0.1", help="--web's address (default 127.0.0.1: forward the port to reach it)")
    p.add_argument("--model", type=Path, default=None, help="another Go1 MJCF with the project's joint names (default: the project's)")
    p.add_argument("--seconds", type=float, default=None, help="run length (default: the script's own; live: until closed)")
    p.add_argument("--seed", type=int, default=0, help="the state machine's seed")
    p.add_argument("--record", type=Path, default=None, help="write an MP4 of the run (50 fps, real time)")
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock (the viewers always are)")
    p.add_argument("--latency-ms", type=float, default=0.0, help="the action reaches the motors this much later (ms)")
    p.add_argument("--json", type=Path, default=None, help="also write the JSON result to this file")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.seconds is not None and not args.seconds > 0:
            raise PlayError(f"--seconds must be > 0, got {args.seconds}")
        if not (np.isfinite(args.latency_ms) and args.latency_ms >= 0):
            raise PlayError(f"--latency-ms must be >= 0, got {args.latency_ms}")
        policy_dir = resolve_policy(args.policy)
        spec = load_spec(policy_dir)
        robot = make_robot(spec, args.model, args.latency_ms)
        controller = Controller(policy_dir, robot, seed=args.seed)
        if args.viewer or args.web:
            result = _live(controller, args)
        else:
            result = play(controller, script=args.commands or DEFAULT_SCRIPT, seconds=args.seconds, realtime=args.realtime,
                          record=args.record, progress=sys.stderr.isatty())
    except (PlayError, PolicyFileError, RobotError, CommandError, OSError) as error:
        print(f"python -m platform.play: {error}", file=sys.stderr)
        return 2
    line = json.dumps(result)
    if args.json is not None:
        with written_whole(args.json, ".tmp") as tmp:
            Path(tmp).write_text(line + "\n")
    print(line)
    return 0


def _live(controller: Controller, args: argparse.Namespace) -> dict[str, Any]:
    """A live session: commands from the viewer's keys or the web page until the window closes (or --seconds)."""
    live = LiveCommands(controller)
    if args.web:
        from platform.deploy.web import WebViewer  # noqa: PLC0415 (viser: only for --web)

        web = WebViewer(controller.robot.model, controller.commands, live, port=args.port, host=args.host)
        print(f"play: open {web.url} (from another machine: ssh -L {args.port}:127.0.0.1:{args.port} HOST)", file=sys.stderr)

        def on_tick(tick: Tick) -> bool:
            web.update(controller.robot.data, controller.status())
            return True

        try:
            return play(controller, script=None, seconds=args.seconds, realtime=True, record=args.record, on_tick=on_tick)
        finally:
            web.close()
    import mujoco.viewer  # noqa: PLC0415 (a display: only for --viewer)

    skills = [c for c in controller.commands if c in controller.library.skills]
    keys = viewer_keys(controller.commands, skills)
    print("play: keys " + ", ".join(f"{'space' if k == 32 else chr(k)} {c}" for k, c in keys.items()), file=sys.stderr)

    def on_key(code: int) -> None:
        if code in keys:
            live(keys[code])

    before = set(threading.enumerate())
    try:
        with mujoco.viewer.launch_passive(controller.robot.model, controller.robot.data, key_callback=on_key) as viewer:
            def on_tick(tick: Tick) -> bool:
                viewer.sync()
                return viewer.is_running()

            return play(controller, script=None, seconds=args.seconds, realtime=True, record=args.record, on_tick=on_tick)
    finally:
        # the viewer's render thread (a daemon) still tears its window down after close(): wait for it, or glfw's
        # terminate at interpreter exit races it (a segmentation fault)
        for thread in set(threading.enumerate()) - before:
            thread.join(timeout=5.0)


if __name__ == "__main__":
    sys.exit(main())
