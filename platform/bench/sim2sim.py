"""`python -m platform.bench sim2sim POLICY_DIR --model MJCF`: the exported policy on another Go1 model, beside ours.

Runs the policy with the controller runtime (platform/deploy: the state machine online, the ONNX policy, the PD
law as torque motors at 400 Hz) on the project's model (envs/go1/go1.xml with the policy's training robot
settings, as ``python -m platform.play`` builds it) and on the MJCF ``--model`` (its own bodies, joints, contacts
and solver options; its leg actuators become torque motors with the policy's limits; its own time step is
replaced by the policy's physics rate: both are in the JSON). Each model runs ``--trials`` trials of:

- the locomotion scenarios of conf/evaluate.yaml ``scenarios`` (conf/scenario: stand_trot_pace,
  locomotion_turns), or the scripts of ``--locomotion "stand:1,fast:2;stand:1,slow:2"``;
- kick and jump from stand (conf/evaluate.yaml ``skills.scenarios``: ``stand:1,kick,stand:1``, ...), the skills
  the policy trained on;

scored as ``python -m platform.bench skills`` scores them: evals/skills.py (kick pitch and foot height, jump forward
distance, success against conf/evaluate.yaml ``skills``) and evals/metrics.py (velocity and joint RMSE over the
alive steps). A trial starts on the reference's first frame (lifted by the model's deepest contact penetration)
and ends at its first fall: the training's fall criteria (``python -m platform.play``'s: trunk below min_height,
tilted beyond max_tilt, or touching the ground), without the training's drift terminations.

Trials are batched (platform/deploy/batch.py): the B trials of a script share one reference window and one
onnxruntime call (B, obs_dim) per tick, and MuJoCo's batch API steps their B simulations in one call per physics
step (``--threads``). ``--randomization paper`` (conf/randomization/paper.yaml, envs/tasks/randomization.py) gives
each trial its own model: body masses and inertias x N(1, 0.05) (every body but the world), geom sizes x N(1, 0.05)
(every geom but the floor; mesh, height-field and SDF geoms keep their shape), ground friction ~ U(0.4, 1.2) (the
floor's, and that of every geom whose contacts with the floor take their own: MuJoCo uses a contact's
higher-priority geom's friction, the larger at equal priority), the training's pushes on the trunk and its
observation noise. The floor is the world body's plane; the trunk the free joint's body.

Prints one JSON line: ``{"models": {"train": {...}, "other": {...}}, ...}``, each with ``falls`` (the fall rate
over the locomotion trials), ``velocity_rmse_mps``, ``joint_rmse_rad``, ``kick_success``, ``jump_success``
(counts of ``trials``), per-scenario figures, the skills' medians, and the physics facts (``physics_hz``,
``model_timestep_s``, ``servos``: the leg actuators the model had and the torque motors they became).

``--sweep --out PATH.json``: the robustness sweep, one setting at a time on both models: action latency 10 and 20 ms
(beside the nominal ``--latency-ms``), motor strength 0.8 and 1.2 (the torque a motor realizes for the PD law,
and its limit, scaled: the same as kp, kd and the torque limits x s), ground friction 0.4, 0.8, 1.2 (set as
above, on every trial), and the training's pushes (conf/randomization/paper.yaml ``push``: up to 30 N and 5 N m,
every 2-6 s); one JSON line per setting, then PATH.json (every row) and PATH.png (success and falls per setting,
one line per model), PATH.md (the rows as a markdown table). ``--out`` alone writes the single run's JSON there.

``--ablate --out PATH.json``: which difference between the models costs what. The other model runs as it is, then
with each of its differences from the project's model set to the project's value, one at a time, then all at once
(leg joints' damping, armature, frictionloss; friction cone and impedance ratio; solver options; the foot geoms'
contact fields: only those that differ); PATH.json holds every row, PATH.png their figures as bars, PATH.md the table.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import mujoco
import numpy as np
import yaml
from omegaconf import OmegaConf

from envs.config import ConfigError, NoiseConfig, RandomizationConfig, parse, randomization_preset
from envs.go1.robot import apply_config
from envs.tasks.randomization import Pushes, sample_domain
from evals.metrics import tracking_metrics
from evals.scenarios import Scenario, load_scenario, synthesize_reference
from evals.skills import SKILLS, SkillCriteria, skill_trials, summarize, thresholds
from evals.tracking import TrackingLog, concat_logs
from platform.bench.host import HostClock
from platform.deploy.batch import BatchedController, BatchedMujocoRobots, load_robot
from platform.deploy.policy import OnnxPolicy
from platform.deploy.robot import MujocoRobot, RobotError
from platform.deploy.spec import PolicyFileError, PolicySpec, load_spec
from platform.files import written_whole
from platform.layouts import ROBOT_STATE
from platform.motion.clip import Clip
from platform.motion.folder import load_library
from platform.motion.rotations import gravity_in_trunk, velocity_in_yaw_frame
from platform.motion.state_machine import CommandError
from platform.paths import REPO
from platform.play import PlayError, Script, fall_criteria, fallen, resolve_policy, training_robot_config
from platform.cli import OneLineArgumentParser

EVALUATE_YAML = REPO / "conf" / "evaluate.yaml"
#: geoms whose size does not scale their collision shape (MuJoCo reads it from the asset)
UNSCALED_GEOMS = (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_HFIELD, mujoco.mjtGeom.mjGEOM_SDF, mujoco.mjtGeom.mjGEOM_PLANE)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One condition of a run: what differs from the nominal models (the sweep's rows)."""

    name: str = "nominal"
    latency_ms: float | None = None  # the action reaches the motors this much later (None: --latency-ms)
    motor_strength: float = 1.0  # torque realized and its limit, x this
    friction: float | None = None  # ground friction of every trial (None: the model's own, or the randomization's)
    push: bool = False  # the training's pushes (conf/randomization/paper.yaml push) on the trunk


SWEEP = (
    Setting(), Setting("latency_ms=10", latency_ms=10.0), Setting("latency_ms=20", latency_ms=20.0),
    Setting("motor_strength=0.8", motor_strength=0.8), Setting("motor_strength=1.2", motor_strength=1.2),
    Setting("friction=0.4", friction=0.4), Setting("friction=0.8", friction=0.8), Setting("friction=1.2", friction=1.2),
    Setting("push", push=True),
)


@dataclasses.dataclass(frozen=True)
class ModelUnderTest:
    """A model the policy runs on: its MJCF and what prepares it (the project's: the training robot settings)."""

    name: str  # "train" or "other"
    path: Path
    configure: Callable[[mujoco.MjModel], None] | None = None


@dataclasses.dataclass(frozen=True)
class Case:
    """A scenario's command script and its offline reference (the state machine's frames, their labels)."""

    name: str
    script: str
    reference: Clip
    skill: str  # "locomotion", "kick" or "jump"


# --- models -------------------------------------------------------------------------------------------


def models_under_test(spec: PolicySpec, other: Path) -> dict[str, ModelUnderTest]:
    """The project's model with the policy's training robot settings, and ``other`` as it is."""
    robot_cfg = training_robot_config(spec)
    return {"train": ModelUnderTest("train", robot_cfg.mjcf_path, lambda m: apply_config(m, robot_cfg)),
            "other": ModelUnderTest("other", Path(other))}


def prepared_robot(mut: ModelUnderTest, spec: PolicySpec, latency_ms: float) -> MujocoRobot:
    """The model as the runtime's robot (platform.deploy.batch.load_robot: its checks, torque motors, 400 Hz)."""
    return load_robot(mut.path, spec.joint_names, spec.torque_limits, configure=mut.configure, control_hz=spec.control_hz,
                      physics_hz=spec.physics_hz, latency_s=latency_ms / 1000.0)


def _actuator_kind(model: mujoco.MjModel, a: int) -> str:
    gain, bias = model.actuator_gaintype[a], model.actuator_biastype[a]
    kp, prm = float(model.actuator_gainprm[a, 0]), model.actuator_biasprm[a]
    if gain == mujoco.mjtGain.mjGAIN_FIXED and bias == mujoco.mjtBias.mjBIAS_NONE:
        return f"motor (gear {model.actuator_gear[a, 0]:g})"
    if gain == mujoco.mjtGain.mjGAIN_FIXED and bias == mujoco.mjtBias.mjBIAS_AFFINE and np.isclose(prm[1], -kp):
        return f"position servo (kp {kp:g}, kd {0.0 - prm[2]:g})"
    return f"general (gain type {int(gain)}, bias type {int(bias)})"


def servo_facts(mut: ModelUnderTest, spec: PolicySpec) -> dict[str, Any]:
    """The leg actuators the model has (kind and gains, counted) and what the runtime makes of them."""
    model = mujoco.MjModel.from_xml_path(str(mut.path))
    if mut.configure is not None:
        mut.configure(model)
    joints = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in spec.joint_names}
    kinds: dict[str, int] = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and int(model.actuator_trnid[a, 0]) in joints:
            kind = _actuator_kind(model, a)
            kinds[kind] = kinds.get(kind, 0) + 1
    return {"were": kinds, "became": f"{sum(kinds.values())} torque motors: the controller's PD law (kp {spec.kp[0]:g}, "
                                     f"kd {spec.kd[0]:g}) clipped to the policy's torque limits, at every physics step"}


def ground_geom(model: mujoco.MjModel) -> int | None:
    """The floor: the world body's plane geom (the lowest where there are several); None without one."""
    planes = np.flatnonzero((model.geom_bodyid == 0) & (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE))
    return int(planes[np.argmin(model.geom_pos[planes, 2])]) if planes.size else None


def set_ground_friction(model: mujoco.MjModel, floor: int, mu: float) -> None:
    """Sliding friction ``mu`` on every contact with the floor: MuJoCo takes a contact's friction from its geom of
    higher priority, the larger of the two at equal priority; so the floor's, and that of every other geom whose
    priority is at least the floor's (rolling and torsional friction kept)."""
    model.geom_friction[floor, 0] = mu
    others = (model.geom_bodyid != 0) & (model.geom_priority >= model.geom_priority[floor])
    model.geom_friction[others, 0] = mu


def scale_model(model: mujoco.MjModel, mass_scale: np.ndarray, size_scale: np.ndarray) -> None:
    """Body masses and inertias x mass_scale (nbody,), geom sizes (and bounding radii, boxes) x size_scale (ngeom,),
    as the training's physics scales them (envs/physics.py); then MuJoCo's derived constants."""
    model.body_mass[:] *= mass_scale
    model.body_inertia[:] *= mass_scale[:, None]
    model.geom_size[:] *= size_scale[:, None]
    model.geom_rbound[:] *= size_scale
    model.geom_aabb[:, 3:6] *= size_scale[:, None]
    mujoco.mj_setConst(model, mujoco.MjData(model))


def trial_models(robot: MujocoRobot, cfg: RandomizationConfig, friction: float | None, num: int,
                 rng: np.random.Generator) -> tuple[list[mujoco.MjModel] | None, dict[str, Any]]:
    """Each trial's model (copies of the robot's, Table 2's draws of envs/tasks/randomization.py; ``friction`` fixes
    the ground's), or None where every trial runs the nominal one; and what was randomized on which bodies and geoms."""
    model = robot.model
    floor = ground_geom(model)
    unscaled = np.isin(model.geom_type, UNSCALED_GEOMS)
    notes: dict[str, Any] = {"floor_geom": None if floor is None else (model.geom(floor).name or str(floor))}
    if floor is None and (friction is not None or cfg.friction is not None):
        raise RobotError(f"robot model {robot.source}: no plane geom on the world body (the floor): cannot set the ground friction")
    if not (cfg.mass_std or cfg.size_std or cfg.friction is not None or cfg.joint_damping is not None
            or friction is not None):
        return None, notes
    fixed_geoms = unscaled.copy()
    if floor is not None:
        fixed_geoms[floor] = True
    draw = sample_domain(cfg, num, np.arange(model.nbody) == 0, fixed_geoms, rng)
    mu = np.full(num, friction) if friction is not None else draw.friction
    if not (cfg.mass_std or cfg.size_std or cfg.joint_damping is not None) and friction is not None:  # one model
        draw, num = dataclasses.replace(draw, mass_scale=draw.mass_scale[:1], size_scale=draw.size_scale[:1]), 1
    models = []
    for i in range(num):
        m = copy.copy(model)
        scale_model(m, draw.mass_scale[i], draw.size_scale[i])
        if mu is not None:
            set_ground_friction(m, floor, float(mu[i]))
        if draw.damping_scale is not None:  # the model's own damping of each leg joint x the draw
            m.dof_damping[robot.qvel_j] = model.dof_damping[robot.qvel_j] * draw.damping_scale[i]
        models.append(m)
    notes |= {"mass_scaled_bodies": int(model.nbody - 1) if cfg.mass_std else 0,
              "size_scaled_geoms": int((~fixed_geoms).sum()) if cfg.size_std else 0,
              "unscaled_geoms": [model.geom(int(g)).name or str(int(g)) for g in np.flatnonzero(unscaled & (model.geom_bodyid != 0))],
              "friction": [float(mu.min()), float(mu.max())] if mu is not None else None,
              "joint_damping_scale": None if cfg.joint_damping is None else list(cfg.joint_damping)}
    return models, notes


def randomization_config(name: str) -> RandomizationConfig:
    """conf/randomization/<name>.yaml, composed and checked (envs/config.py)."""
    return parse(OmegaConf.to_container(randomization_preset(name), resolve=True), RandomizationConfig, "randomization")


def observation_noise(noise: NoiseConfig, spec: PolicySpec, seed: int) -> Callable[[np.ndarray], None] | None:
    """Table 2's sensor noise on a (B, obs_dim) observation in place, by the training's own function
    (envs/transforms.py add_observation_noise, a torch generator seeded with ``seed``); None without noise."""
    if not any(dataclasses.asdict(noise).values()):
        return None
    import torch  # noqa: PLC0415 (the training's noise function: only when there is noise)

    from envs.transforms import add_observation_noise  # noqa: PLC0415

    if any(spec.field(name) != where for name, where in ROBOT_STATE.slices().items()):
        raise PolicyFileError(f"{spec.root / 'policy.json'}: robot-state layout {spec.layout} is not the training env's: cannot add its noise")
    generator = torch.Generator().manual_seed(int(seed))

    def apply(obs: np.ndarray) -> None:
        add_observation_noise(torch.from_numpy(obs), noise, generator, in_place=True)

    return apply


# --- scenarios ----------------------------------------------------------------------------------------


def cases(spec: PolicySpec, criteria: SkillCriteria, evaluate: dict[str, Any], locomotion: str | None) -> list[Case]:
    """The locomotion scenarios (conf/evaluate.yaml's of skill locomotion, or the ';'-separated scripts
    ``locomotion``) and each trained skill's scenario, with their references (the state machine, offline)."""
    library = load_library(spec.library_dir)
    seed = int(evaluate.get("scenario_seed", 0))
    if locomotion is None:
        walks = [s for s in map(load_scenario, evaluate["scenarios"]) if s.skill == "locomotion" and s.commands]
    else:
        walks = [Scenario(f"script{i}", commands=s.strip()) for i, s in enumerate(locomotion.split(";")) if s.strip()]
    named = [(w, "locomotion") for w in walks] + [(load_scenario(criteria.scenarios[k]), k) for k in SKILLS if k in spec.skills]
    return [Case(s.name, s.commands, synthesize_reference(library, s, seed), skill) for s, skill in named]


# --- trials -------------------------------------------------------------------------------------------


class BatchRecorder:
    """Per tick, for the B trials: what evals/tracking.py's TrackingLog holds (play's Recorder, batched)."""

    def __init__(self, num: int, steps: int) -> None:
        z = lambda *shape: np.zeros((num, steps, *shape))  # noqa: E731
        self.velocity, self.reference, self.robot_state, self.action = z(3), z(19), z(30), z(12)
        self.foot_contact, self.foot_height, self.trunk_pos, self.trunk_quat = z(4).astype(bool), z(4), z(3), z(4)
        self.alive, self.terminated = z().astype(bool), z().astype(bool)

    def add(self, t: int, robots: BatchedMujocoRobots, reference: np.ndarray, action: np.ndarray, alive: np.ndarray,
            fallen: np.ndarray) -> None:
        state = robots.read()
        self.velocity[:, t] = velocity_in_yaw_frame(state.quat, robots.base_lin_vel, state.omega)
        self.robot_state[:, t] = np.concatenate([state.q_j, state.dq_j, state.omega, gravity_in_trunk(state.quat)], axis=1)
        self.reference[:, t], self.action[:, t] = reference, action
        self.foot_contact[:, t], self.foot_height[:, t] = robots.feet()
        self.trunk_pos[:, t], self.trunk_quat[:, t] = robots.base_pos, state.quat
        self.alive[:, t], self.terminated[:, t] = alive, fallen

    def log(self, dt: float) -> TrackingLog:
        minus = np.full(self.alive.shape, -1)
        return TrackingLog(dt=dt, velocity=self.velocity, reference=self.reference, robot_state=self.robot_state,
                           action=self.action, foot_contact=self.foot_contact, reward=np.zeros(self.alive.shape),
                           terminated=self.terminated, truncated=np.zeros(self.alive.shape, bool), alive=self.alive,
                           clip_index=minus, clip_time=minus, trunk_pos=self.trunk_pos, trunk_quat=self.trunk_quat,
                           foot_height=self.foot_height)


@dataclasses.dataclass
class Disturbances:
    """What a trial meets besides its model: observation noise, pushes (envs/tasks/randomization.py's schedule)."""

    noise: Callable[[np.ndarray], None] | None
    pushes: Pushes | None
    rng: np.random.Generator


def run_scenario(ctl: BatchedController, scenario: Case, termination: dict[str, Any],
                 disturb: Disturbances) -> TrackingLog:
    """The B trials of one script: ``ctl``'s robots from the reference's first frame until its last, each until
    its first fall. The online state machine emits the offline reference's frames (checked every tick)."""
    robots, fps = ctl.robots, ctl.spec.control_hz
    skills = [c for c in ctl.commands if c in ctl.controller.library.skills]
    runner = Script(scenario.script, [c for c in ctl.commands if c not in skills], skills, fps)
    ctl.reset(command=runner.first)
    runner.start()
    if disturb.pushes is not None:
        disturb.pushes.reset(np.arange(robots.num), disturb.rng)
    ref = scenario.reference
    frames = np.concatenate([ref.base_pos, ref.base_quat, ref.joint_pos], axis=1)
    steps = ref.num_frames - 1
    rec, active = BatchRecorder(robots.num, steps), np.ones(robots.num, dtype=bool)
    for t in range(steps):
        due = runner.due(t + 1, ctl.sm.skill_done)
        if due:
            ctl.command(due)
        wrench = disturb.pushes.step(disturb.rng) if disturb.pushes is not None else None
        tick = ctl.step(noise=disturb.noise, wrench=wrench, active=active)
        if not np.allclose(tick.frame, frames[t + 1], atol=1e-9):
            raise RuntimeError(f"sim2sim: scenario {scenario.name}: the state machine's frame {t + 1} differs from the reference's")
        fallen_now = active & fallen(robots, termination)
        rec.add(t, robots, tick.reference, tick.action, active, fallen_now)
        active &= ~fallen_now
    return rec.log(1.0 / fps)


def padded(log: TrackingLog, steps: int) -> TrackingLog:
    """``log`` extended to ``steps`` steps with steps that do not count (alive False), for concat_logs."""
    extra = steps - log.num_steps

    def pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, np.zeros((a.shape[0], extra, *a.shape[2:]), a.dtype)], axis=1)

    fields = {f.name: pad(getattr(log, f.name)) for f in dataclasses.fields(TrackingLog) if f.name != "dt"}
    return TrackingLog(dt=log.dt, **fields)


def score(logs: dict[str, TrackingLog], cases: list[Case], criteria: SkillCriteria) -> dict[str, Any]:
    """A model's figures: locomotion by evals/metrics.py over every locomotion trial, skills by evals/skills.py."""
    loco = [c for c in cases if c.skill == "locomotion"]
    out: dict[str, Any] = {}
    if loco:
        steps = max(logs[c.name].num_steps for c in loco)
        m = tracking_metrics(concat_logs([padded(logs[c.name], steps) for c in loco]))
        out |= {"falls": m["fall_rate"], "velocity_rmse_mps": m["velocity_rmse_mps"], "joint_rmse_rad": m["joint_rmse_rad"],
                "locomotion_trials": m["episodes"]}
    out["scenarios"] = {}
    for c in cases:
        m = tracking_metrics(logs[c.name])
        row = {"fall_rate": m["fall_rate"], "velocity_rmse_mps": m["velocity_rmse_mps"], "joint_rmse_rad": m["joint_rmse_rad"],
               "posture_rmse_rad": m["posture_rmse_rad"], "seconds": round(logs[c.name].num_steps * logs[c.name].dt, 2)}
        if c.skill != "locomotion":
            summary = summarize(skill_trials(c.skill, logs[c.name], c.reference, criteria), criteria)
            out[f"{c.skill}_success"] = summary[f"{c.skill}_success"]
            row |= {k[len(c.skill) + 1 :]: v for k, v in summary.items() if k != f"{c.skill}_success"}
        out["scenarios"][c.name] = row
    for skill in SKILLS:
        out.setdefault(f"{skill}_success", None)  # a skill the policy did not train
    return out


# --- a run --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class RunContext:
    """What every model and setting of one invocation shares."""

    spec: PolicySpec
    policy: OnnxPolicy
    cases: list[Case]
    criteria: SkillCriteria
    termination: dict[str, Any]
    randomization: RandomizationConfig
    push: Any  # the training's push config (conf/randomization/paper.yaml), for the sweep's push setting
    trials: int
    seed: int
    latency_ms: float
    threads: int
    progress: bool


def run_model(ctx: RunContext, mut: ModelUnderTest, setting: Setting) -> dict[str, Any]:
    """One model's trials of every scenario under ``setting``: its figures and physics facts."""
    start = time.perf_counter()
    latency = ctx.latency_ms if setting.latency_ms is None else setting.latency_ms
    robot = prepared_robot(mut, ctx.spec, latency)
    seeds = np.random.SeedSequence([ctx.seed, 0 if mut.name == "train" else 1])
    rng = np.random.default_rng(seeds)
    models, notes = trial_models(robot, ctx.randomization, setting.friction, ctx.trials, rng)
    robots = BatchedMujocoRobots(robot, ctx.trials, models=models, motor_strength=setting.motor_strength, threads=ctx.threads)
    ctl = BatchedController(ctx.policy, robots, seed=0)
    push = ctx.push if setting.push else (ctx.randomization.push if ctx.randomization.push.enabled else None)
    disturb = Disturbances(observation_noise(ctx.randomization.noise, ctx.spec, ctx.seed), None, rng)
    if push is not None:
        disturb.pushes = Pushes(push, ctx.trials, 1.0 / ctx.spec.control_hz)
    logs = {}
    for case in ctx.cases:
        t0 = time.perf_counter()
        logs[case.name] = run_scenario(ctl, case, ctx.termination, disturb)
        if ctx.progress:
            print(f"sim2sim [{setting.name}] {mut.name}: {case.name} ({logs[case.name].num_steps / ctx.spec.control_hz:.1f} s "
                  f"x {ctx.trials} trials) in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return {"model": str(mut.path), "trials": ctx.trials, **score(logs, ctx.cases, ctx.criteria),
            "physics_hz": robots.physics_hz, "model_timestep_s": robots.model_timestep, "servos": servo_facts(mut, ctx.spec),
            "latency_ms": robots.latency_steps / robots.physics_hz * 1000.0, "motor_strength": setting.motor_strength,
            "randomization": notes, "seconds": round(time.perf_counter() - start, 2)}


def run_setting(ctx: RunContext, muts: dict[str, ModelUnderTest], setting: Setting) -> dict[str, Any]:
    """Both models under one setting: ``{"setting", its values, "models": {"train": ..., "other": ...}}``."""
    values = dataclasses.asdict(setting) | {"latency_ms": ctx.latency_ms if setting.latency_ms is None else setting.latency_ms}
    return {"setting": values.pop("name"), **values, "models": {name: run_model(ctx, mut, setting) for name, mut in muts.items()}}


def throughput(ctx: RunContext, seconds: float, settings: int) -> dict[str, float]:
    """Trials per wall second (every model, scenario and setting) and simulated robot-seconds per wall second."""
    trials = ctx.trials * len(ctx.cases) * 2 * settings
    robot_s = ctx.trials * 2 * settings * sum((c.reference.num_frames - 1) / ctx.spec.control_hz for c in ctx.cases)
    return {"seconds": round(seconds, 2), "trials_per_s": round(trials / seconds, 3), "robot_seconds_per_s": round(robot_s / seconds, 1)}


# --- ablation: which difference between the models costs what ------------------------------------------

#: the solver options of mjOption that the ablation's "solver" difference sets to the project model's
SOLVER_OPTIONS = ("integrator", "solver", "iterations", "ls_iterations", "tolerance", "noslip_iterations")
#: the contact fields of the foot geoms that the "foot_contact" difference sets to the project model's
FOOT_FIELDS = ("geom_condim", "geom_solimp", "geom_solref", "geom_margin", "geom_gap", "geom_friction", "geom_priority")


def model_differences(train: MujocoRobot, other: MujocoRobot) -> dict[str, Callable[[mujoco.MjModel], None]]:
    """Each way ``other``'s model differs from the project's, as an edit that sets it to the project's value: the
    leg joints' damping, armature and frictionloss (joint by joint, by name), the friction cone and its impedance
    ratio, the solver options, the foot geoms' contact fields (foot by foot); only the differences there are.
    What no edit reaches (bodies' inertias, the collision shapes) is what remains with every edit applied."""
    tm, om = train.model, other.model
    edits: dict[str, Callable[[mujoco.MjModel], None]] = {}

    def dof_field(field: str) -> None:
        value = getattr(tm, field)[train.qvel_j].copy()
        if not np.allclose(getattr(om, field)[other.qvel_j], value):
            edits[field.replace("dof_", "joint_")] = lambda m: getattr(m, field).__setitem__(other.qvel_j, value)

    for field in ("dof_damping", "dof_armature", "dof_frictionloss"):
        dof_field(field)
    cone = (int(tm.opt.cone), float(tm.opt.impratio))
    if cone != (int(om.opt.cone), float(om.opt.impratio)):
        edits["friction_cone"] = lambda m: (setattr(m.opt, "cone", cone[0]), setattr(m.opt, "impratio", cone[1]))
    solver = {k: getattr(tm.opt, k) for k in SOLVER_OPTIONS}
    if any(getattr(om.opt, k) != v for k, v in solver.items()):
        edits["solver"] = lambda m: [setattr(m.opt, k, v) for k, v in solver.items()]
    tf, of = train._find_feet(), other._find_feet()
    feet = {f: getattr(tm, f)[tf].copy() for f in FOOT_FIELDS}
    if any(not np.array_equal(getattr(om, f)[of], v) for f, v in feet.items()):
        edits["foot_contact"] = lambda m: [getattr(m, f).__setitem__(of, v) for f, v in feet.items()]
    if len(edits) > 1:
        every = list(edits.values())
        edits["all_of_the_above"] = lambda m: [edit(m) for edit in every]
    return edits


def run_ablation(ctx: RunContext, muts: dict[str, ModelUnderTest]) -> list[dict[str, Any]]:
    """The project's model, the other as it is, then the other with each difference set to the project's value
    (one row each, and all of them at once): ``{"setting", "models": {name: figures}}`` per row."""
    train, other = (prepared_robot(muts[k], ctx.spec, ctx.latency_ms) for k in ("train", "other"))
    rows = [{"setting": "project model", "models": {"train": run_model(ctx, muts["train"], Setting("project model"))}},
            {"setting": "other model", "models": {"other": run_model(ctx, muts["other"], Setting("other model"))}}]
    for name, edit in model_differences(train, other).items():
        mut = dataclasses.replace(muts["other"], configure=edit)
        rows.append({"setting": f"other, {name} as ours", "models": {"other": run_model(ctx, mut, Setting(name))}})
    return rows


def plot_ablation(rows: list[dict[str, Any]], trials: int, path: Path) -> Path:
    """Velocity RMSE, fall rate and skill success per ablation row (bars); written whole."""
    from evals.figures import save_figure  # noqa: PLC0415 (first: it selects the Agg backend)

    import matplotlib.pyplot as plt  # noqa: PLC0415

    figures = [next(iter(r["models"].values())) for r in rows]
    panels = [("velocity_rmse_mps", "velocity RMSE (m/s)"), ("joint_rmse_rad", "joint RMSE (rad)"), ("falls", "fall rate"),
              ("kick_success", "kick success"), ("jump_success", "jump success")]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 4.2), sharey=False)
    y = np.arange(len(rows))
    for ax, (key, label) in zip(axes, panels):
        values = [(f[key] / trials if key.endswith("_success") else f[key]) if f.get(key) is not None else np.nan for f in figures]
        ax.barh(y, values, color=["tab:green"] + ["tab:blue"] * (len(rows) - 1))
        ax.set(title=label, yticks=y, yticklabels=[r["setting"] for r in rows] if ax is axes[0] else [])
        ax.invert_yaxis()
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"what the other model's differences cost ({trials} trials per scenario)")
    fig.tight_layout()
    return save_figure(fig, path)


# --- output -------------------------------------------------------------------------------------------

SUMMARY = ("falls", "velocity_rmse_mps", "joint_rmse_rad", "kick_success", "jump_success")


def plot_sweep(rows: list[dict[str, Any]], trials: int, path: Path) -> Path:
    """Kick and jump success rates and the locomotion fall rate per setting, one line per model; written whole."""
    from evals.figures import save_figure  # noqa: PLC0415 (first: it selects the Agg backend)

    import matplotlib.pyplot as plt  # noqa: PLC0415

    panels = [(k, "success rate") for k in ("kick_success", "jump_success")] + [("falls", "fall rate")]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 3.8), sharex=True)
    x = np.arange(len(rows))
    for ax, (key, label) in zip(axes, panels):
        for model in rows[0]["models"]:
            values = [r["models"][model].get(key) for r in rows]
            y = [np.nan if v is None else (v / trials if key.endswith("_success") else v) for v in values]
            ax.plot(x, y, "o-", label=f"{model}: {Path(rows[0]['models'][model]['model']).name}")
        title = "locomotion falls" if key == "falls" else key.replace("_", " ")
        ax.set(title=f"{title} ({trials} trials each)", ylabel=label, ylim=(-0.03, 1.03))
        ax.set_xticks(x, [r["setting"] for r in rows], rotation=45, ha="right")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def markdown_table(rows: list[dict[str, Any]], trials: int) -> str:
    """The rows (the sweep's or the ablation's) as a markdown table: one line per setting and model."""
    lines = ["| setting | model | locomotion falls | velocity RMSE (m/s) | joint RMSE (rad) | kick | jump |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        for name, m in row["models"].items():
            def num(key: str, fmt: str) -> str:
                return "-" if m.get(key) is None else format(m[key], fmt)
            lines.append(f"| {row['setting']} | {name} ({Path(m['model']).parent.name}/{Path(m['model']).name}) | "
                         f"{num('falls', '.3f')} | {num('velocity_rmse_mps', '.3f')} | {num('joint_rmse_rad', '.3f')} | "
                         f"{num('kick_success', 'd')}/{trials} | {num('jump_success', 'd')}/{trials} |")
    return "\n".join(lines) + "\n"


def _write_rows(path: Path, result: dict[str, Any], rows: list[dict[str, Any]], trials: int,
                plot: Callable[[list[dict[str, Any]], int, Path], Path]) -> None:
    """PATH.json (every row), PATH.png (the plot) and PATH.md (the table), each written whole."""
    _write_json(path, result)
    plot(rows, trials, path.with_suffix(".png"))
    with written_whole(path.with_suffix(".md"), ".md.tmp") as tmp:
        tmp.write_text(markdown_table(rows, trials))


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float as None (strict JSON: a figure without a value, e.g. the fall
    time of trials that did not fall)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value.item() if isinstance(value, np.generic) else value


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    with written_whole(path, ".json.tmp") as tmp:
        tmp.write_text(json.dumps(payload, indent=1) + "\n")


def _line(result: dict[str, Any]) -> str:
    parts = []
    for name, m in result["models"].items():
        figures = ", ".join(f"{k} {m[k]:.3f}" if isinstance(m[k], float) else f"{k} {m[k]}" for k in SUMMARY if k in m)
        parts.append(f"{name}: {figures}")
    return f"[{result.get('setting', 'nominal')}] " + "; ".join(parts)


# --- command line -------------------------------------------------------------------------------------


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = OneLineArgumentParser(prog="python -m platform.bench sim2sim", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", type=Path, help="an exported policy folder (or a training run folder: exported first)")
    p.add_argument("--model", type=Path, required=True, help="the other Go1 MJCF (e.g. ../shared/reference/menagerie_go1/scene.xml)")
    p.add_argument("--trials", type=int, default=100, help="trials per scenario and model (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomization draws, pushes and noise")
    p.add_argument("--latency-ms", type=float, default=0.0, help="the action reaches the motors this much later (ms)")
    p.add_argument("--randomization", default="none", help="conf/randomization preset: none (default), paper or robust")
    p.add_argument("--locomotion", default=None,
                   help="';'-separated command scripts instead of conf/evaluate.yaml's locomotion scenarios")
    p.add_argument("--sweep", action="store_true", help="the robustness sweep (latency, motor strength, friction, push); needs --out")
    p.add_argument("--ablate", action="store_true",
                   help="the other model with each of its differences from ours set to ours, one at a time; needs --out")
    p.add_argument("--out", type=Path, default=None, help="write the JSON here (the sweep, the ablation: every row, and PATH.png)")
    p.add_argument("--threads", type=int, default=1, help="MuJoCo's stepping threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(list(argv))
    if args.trials < 1 or args.threads < 1:
        p.error(f"--trials and --threads must be >= 1, got {args.trials}, {args.threads}")
    if not (np.isfinite(args.latency_ms) and args.latency_ms >= 0):
        p.error(f"--latency-ms must be >= 0, got {args.latency_ms}")
    if (args.sweep or args.ablate) and args.out is None:
        p.error("--sweep and --ablate write their rows and plot next to --out PATH.json: give --out")
    if args.sweep and args.ablate:
        p.error("--sweep and --ablate are two runs: give one")
    return args


def context(args: argparse.Namespace, spec: PolicySpec) -> RunContext:
    """The policy, the criteria, the scenarios and the randomization of one invocation."""
    evaluate = yaml.safe_load(EVALUATE_YAML.read_text())
    criteria = SkillCriteria.from_mapping(evaluate.get("skills"))
    termination = fall_criteria(spec)
    return RunContext(spec=spec, policy=OnnxPolicy(spec), cases=cases(spec, criteria, evaluate, args.locomotion),
                      criteria=criteria, termination=termination, randomization=randomization_config(args.randomization),
                      push=dataclasses.replace(randomization_config("paper").push, enabled=True), trials=args.trials,
                      seed=args.seed, latency_ms=args.latency_ms, threads=args.threads, progress=not args.no_progress)


def main(argv: Sequence[str]) -> dict[str, Any]:
    """The command line (module docstring); bad input (a model, a policy, a script) is one line on stderr, exit 2."""
    args = _parse(argv)
    try:
        return _run(args)
    except (RobotError, PolicyFileError, PlayError, CommandError, ConfigError, FileNotFoundError) as error:
        if os.environ.get("PLATFORM_TRACEBACK"):
            raise
        print(f"python -m platform.bench sim2sim: error: {error}", file=sys.stderr)
        sys.exit(2)


def _run(args: argparse.Namespace) -> dict[str, Any]:
    clock, start = HostClock(), time.perf_counter()
    spec = load_spec(resolve_policy(args.policy))
    muts = models_under_test(spec, args.model)
    prepared_robot(muts["other"], spec, 0.0)  # bad input (joints, actuators, feet) first
    ctx = context(args, spec)
    header = {"suite": "sim2sim", "policy": str(ctx.spec.root), "trials": ctx.trials, "seed": ctx.seed,
              "randomization": args.randomization, "threads": ctx.threads, **thresholds(ctx.criteria),
              "scenarios": {c.name: c.script for c in ctx.cases}}
    if args.ablate:
        rows = [finite(header | row) for row in run_ablation(ctx, muts)]
        for row in rows:
            print(_line(row), file=sys.stderr)
        result = finite(header | {"rows": rows} | {"seconds": round(time.perf_counter() - start, 2)} | clock.figures())
        _write_rows(args.out, result, rows, ctx.trials, plot_ablation)
        print(json.dumps(result))
        return result
    if not args.sweep:
        result = finite(header | run_setting(ctx, muts, Setting()) | throughput(ctx, time.perf_counter() - start, 1) | clock.figures())
        if args.out is not None:
            _write_json(args.out, result)
        print(_line(result), file=sys.stderr)
        print(json.dumps(result))
        return result
    rows = []
    for setting in SWEEP:
        rows.append(finite(header | run_setting(ctx, muts, setting)))
        print(_line(rows[-1]), file=sys.stderr)
        print(json.dumps(rows[-1]), flush=True)
    result = finite(header | {"rows": rows} | throughput(ctx, time.perf_counter() - start, len(SWEEP)) | clock.figures())
    _write_rows(args.out, result, rows, ctx.trials, plot_sweep)
    return result
