"""``python -m platform.export RUN_DIR --out DIR``: a trained run's policy as a folder a controller runs without torch.

DIR gets ``policy.onnx`` (the actor as evaluation loads it, :func:`platform.learning.checkpoint.load_run`:
normalizer, input projection, LSTM, head; the Gaussian mean), ``policy.json``
(:mod:`platform.deploy.spec`: joints, PD gains, action mapping, observation layout, rates, skills) and
``library/`` (the run's motion library, clips deflated). The folder is written whole: into a temp folder
beside DIR, checked, then renamed onto DIR; a DIR that is not a policy folder is never replaced.

The check: a rollout of ``--steps`` steps of the torch actor (deterministic) in the run's training env
(its clips and skill weights, read from the exported library; its randomization; episodes end and reset),
then the same observations through onnxruntime (:class:`platform.deploy.policy.OnnxPolicy`, its state
zeroed where an episode began). The export fails unless every action agrees within ``TOLERANCE`` and the
rollout saw an episode reset. The last stdout line is one JSON object:
``{"onnx", "bytes", "params", "max_abs_diff", "steps", "resets"}``. A run trained with logger=wandb (its
wandb_run_id.txt) gets DIR as an artifact of type "policy" in its W&B run, offline too
(:func:`platform.learning.logging.log_policy_artifact`); a run without one is exported the same, without W&B.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import logging
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless (nothing here renders); before mujoco loads

import numpy as np  # noqa: E402
import onnx  # noqa: E402
import onnxscript.optimizer  # noqa: E402
import torch  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402
from tensordict.nn import TensorDictSequential  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402
from torchrl.modules import LSTMModule  # noqa: E402
from tqdm import tqdm  # noqa: E402

from envs.config import parse_env_settings  # noqa: E402
from platform import go1  # noqa: E402
from envs.go1.robot import RobotConfig, load_model  # noqa: E402
from envs.reference import KNOWN_SKILLS, POLICY_FPS  # noqa: E402
from platform import keys  # noqa: E402
from platform.deploy import spec as policy_format  # noqa: E402
from platform.deploy.policy import INPUTS, META_FINGERPRINT, META_FORMAT, META_VERSION, OUTPUTS, OnnxPolicy  # noqa: E402
from platform.deploy.spec import NUM_JOINTS, PolicySpec  # noqa: E402
from platform.files import umask  # noqa: E402
from platform.learning.checkpoint import CheckpointError, LoadedRun, load_run, make_policy_env  # noqa: E402
from platform.paths import REPO  # noqa: E402
from platform.learning.logging import log_policy_artifact  # noqa: E402
from platform.learning.provenance import git_state, training_commit  # noqa: E402
from platform.learning.sampler import load_training_clips, skill_weighted_clips  # noqa: E402
from platform.motion import clip as clip_format  # noqa: E402
from platform.motion import folder as library_folder  # noqa: E402
from platform.motion import library as motion_library  # noqa: E402
from platform.layouts import X_REF, observation  # noqa: E402
from platform.cli import OneLineArgumentParser

TOLERANCE = 1e-5  # max |action_torch - action_onnx| over the check's steps and envs
OPSET = 18


class ExportError(ValueError):
    """The run cannot be exported as asked; the message names what and why."""


class CheckFailed(RuntimeError):
    """The ONNX policy does not act as the torch policy did (or the check saw no episode reset)."""


# --- the network -----------------------------------------------------------------------------------


class ActorGraph(nn.Module):
    """The deterministic actor as plain modules: obs (B, D), h_in, c_in (layers, B, H) -> action (B, 12), h_out, c_out.

    action = head(LSTM(projection(normalize(obs)))): the Gaussian mean (loc) of the training actor, without
    its std or sampling; normalize is the actor's RunningNorm (clamp((obs - mean) / sqrt(var + eps), +-clip)).
    """

    def __init__(self, norm: nn.Module, projection: nn.Module | None, lstm: nn.LSTM, head: nn.Linear) -> None:
        super().__init__()
        self.norm, self.projection, self.head = copy.deepcopy(norm), copy.deepcopy(projection), copy.deepcopy(head)
        # sequence-first (1, B, E): the ONNX LSTM's own layout, no transposes around it
        self.lstm = nn.LSTM(lstm.input_size, lstm.hidden_size, lstm.num_layers)
        self.lstm.load_state_dict(lstm.state_dict())

    def forward(self, obs: torch.Tensor, h_in: torch.Tensor, c_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = self.norm(obs)
        if self.projection is not None:
            x = self.projection(x)
        y, (h_out, c_out) = self.lstm(x.unsqueeze(0), (h_in, c_in))
        return self.head(y.squeeze(0)), h_out, c_out


def actor_graph(run: LoadedRun) -> ActorGraph:
    """The run's actor (as load_run built it: norm -> [projection ->] LSTMModule -> head -> std -> sampling) as an ActorGraph."""
    parts = list(run.ac.actor.module)
    trunk, projection = parts[1], None
    if isinstance(trunk, TensorDictSequential) and not isinstance(trunk, LSTMModule):
        inner = list(trunk.module)
        projection, trunk = inner[0].module, inner[-1]
    if not isinstance(trunk, LSTMModule):
        raise ExportError(f"{run.path}: the policy is model.name={run.cfg.model.name!r}; export knows the LSTM policy (model=lstm)")
    lstm = trunk.lstm
    if not isinstance(lstm, nn.LSTM) or lstm.bidirectional or lstm.proj_size:
        raise ExportError(f"{run.path}: the policy's LSTM is a {type(lstm).__name__} (bidirectional or projected?); export knows a plain nn.LSTM")
    return ActorGraph(run.ac.obs_norm, projection, lstm, parts[2].module).eval()


def export_onnx(graph: ActorGraph, path: Path, spec: PolicySpec) -> None:
    """torch.onnx's exporter (torch.export based, opset 18) with a dynamic batch axis, the LSTM outputs read
    through one Squeeze each (:func:`squeeze_lstm_outputs`), constants folded, then the metadata OnnxPolicy
    checks (format, version, layout fingerprint)."""
    batch = torch.export.Dim("batch")
    args = (torch.zeros(2, spec.obs_dim), torch.zeros(spec.lstm_layers, 2, spec.lstm_hidden),
            torch.zeros(spec.lstm_layers, 2, spec.lstm_hidden))
    # the exporter's progress lines go to stderr, not stdout; its warnings are about torch internals
    # (nn.LSTM's _flat_weights, size checks, the batch axis's name, torchvision's absent ops), not this graph
    with contextlib.redirect_stdout(sys.stderr), torch.no_grad(), warnings.catch_warnings(), _quiet("torch.onnx"):
        warnings.simplefilter("ignore", category=UserWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        program = torch.onnx.export(graph, args, None, input_names=list(INPUTS), output_names=list(OUTPUTS),
                                    opset_version=OPSET, dynamo=True, external_data=False, verbose=False,
                                    dynamic_shapes={"obs": {0: batch}, "h_in": {1: batch}, "c_in": {1: batch}})
    model = onnxscript.optimizer.optimize(squeeze_lstm_outputs(program.model_proto), input_size_limit=1 << 24,
                                          output_size_limit=1 << 24)
    model.doc_string = f"go1 policy: {spec.training['run_dir']} iteration {spec.training['iteration']} ({spec.training['weights']} weights)"
    onnx.helper.set_model_props(model, {META_FORMAT: policy_format.FORMAT, META_VERSION: str(policy_format.VERSION),
                                        META_FINGERPRINT: policy_format.layout_fingerprint(spec)})
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, str(path))


def squeeze_lstm_outputs(model: onnx.ModelProto) -> onnx.ModelProto:
    """The model with each forward LSTM's output Y (S, 1, B, H), where the exporter reads it as torch's (S, B, H)
    through Transpose(0, 2, 1, 3) and a Reshape (with a batch axis, a dozen shape ops per layer run at every
    call), read through one Squeeze(axis 1) instead: the same numbers, about 10 of 60 us per call saved
    (batch 1, one thread). Nodes left unused are for the optimizer to drop; a graph without the pattern is
    returned as it is."""
    graph = model.graph
    readers: dict[str, list[onnx.NodeProto]] = {}
    for node in graph.node:
        for name in node.input:
            readers.setdefault(name, []).append(node)
    renamed: dict[str, str] = {}
    outputs = {o.name for o in graph.output}
    for node in list(graph.node):
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        if node.op_type != "LSTM" or attrs.get("direction", b"forward") != b"forward" or attrs.get("layout", 0) != 0:
            continue
        y = node.output[0]
        transposes = [n for n in readers.get(y, []) if n.op_type == "Transpose"
                      and list(onnx.helper.get_attribute_value(n.attribute[0])) == [0, 2, 1, 3]]
        reshapes = [n for t in transposes for n in readers.get(t.output[0], []) if n.op_type == "Reshape"]
        if len(transposes) != 1 or len(reshapes) != 1 or reshapes[0].output[0] in outputs:
            continue
        squeezed = f"{y}_squeezed"
        renamed[reshapes[0].output[0]] = squeezed
        position = list(graph.node).index(node) + 1
        graph.node.insert(position, onnx.helper.make_node("Squeeze", [y, _SQUEEZE_AXES], [squeezed]))
    if renamed:
        graph.initializer.append(onnx.helper.make_tensor(_SQUEEZE_AXES, onnx.TensorProto.INT64, [1], [1]))
        for node in graph.node:
            node.input[:] = [renamed.get(name, name) for name in node.input]
    return model


_SQUEEZE_AXES = "lstm_y_squeeze_axes"


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    """Within the block, ``logger`` says errors only."""
    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


# --- policy.json -----------------------------------------------------------------------------------


def _joints(value: float | np.ndarray) -> np.ndarray:
    """A per-joint (12,) float64 array of a scalar (a config's gain) or an array in joint order."""
    return np.broadcast_to(np.asarray(value, dtype=np.float64), (NUM_JOINTS,)).copy()


def policy_spec(run: LoadedRun, graph: ActorGraph, root: Path, lib: library_folder.MotionLibrary, trained: Sequence[str]) -> PolicySpec:
    """The spec of run's policy (its network as ``graph``), from the training code's constants and the run's config.

    trained: the names of the library clips the run trained on (skill weight > 0)."""
    settings = parse_env_settings(run.cfg)
    robot = RobotConfig.from_cfg(run.cfg.get("robot"))
    lstm = graph.lstm
    pad_to = settings.reference.pad_to
    layout = observation(pad_to).spans()
    obs_dim = int(run.ac.obs_norm.mean.numel())
    if sum(size for _, size in layout.values()) != obs_dim:
        raise ExportError(f"{run.path}: the network reads {obs_dim} numbers, the env's layout {layout} gives "
                          f"{sum(s for _, s in layout.values())}")
    skills = {lib.clips[name].skill for name in trained}
    return PolicySpec(
        root=root,
        joint_names=tuple(go1.JOINT_NAMES),
        default_pose=_joints(go1.STAND_JOINTS),
        kp=_joints(robot.kp),
        kd=_joints(robot.kd),
        torque_limits=_joints(go1.TORQUE_LIMITS),
        joint_lower=_joints(go1.JOINT_LOWER),
        joint_upper=_joints(go1.JOINT_UPPER),
        action_mode=settings.task.action_mode,
        action_scale=float(settings.task.action_scale),
        obs_dim=obs_dim,
        layout=layout,
        frame_layout=X_REF.spans(),
        horizon=settings.reference.horizon,
        pad_to=pad_to,
        control_hz=float(POLICY_FPS),
        physics_hz=1.0 / float(load_model(robot).opt.timestep),
        lstm_layers=lstm.num_layers,
        lstm_hidden=lstm.hidden_size,
        skills=tuple(s for s in KNOWN_SKILLS if s in skills) + tuple(sorted(skills - set(KNOWN_SKILLS))),
        states=tuple(state for state, name in lib.states.items() if name in trained),
        training=_training(run),
    )


def _training(run: LoadedRun) -> dict[str, Any]:
    """Where the policy came from: the run's config, the commit it was started from (its run_info.json; null where
    the run predates that record), the repository's commit at export time, the checkpoint and its weights."""
    run_dir = run.path.parent.parent.resolve()
    return {
        "config": OmegaConf.to_container(run.cfg, resolve=True),
        "commit": training_commit(run_dir),
        "export_commit": git_state(REPO)["commit"],
        "iteration": run.iteration,
        "frames": run.frames,
        "weights": run.weights,
        "run_dir": str(run_dir),
        "checkpoint": run.path.name,
    }


# --- the library -----------------------------------------------------------------------------------


def copy_library(src: Path, dst: Path) -> library_folder.MotionLibrary:
    """The library at src re-written at dst: its graph.json as is, every clip deflated; returns dst read back
    by the runtime's reader (platform.motion.folder)."""
    lib = library_folder.load_library(src)
    for name, clip in lib.clips.items():
        clip_format.save(clip, dst / lib.graph["clips"][name]["file"], compress=True)
    shutil.copyfile(src / library_folder.GRAPH_FILE, dst / library_folder.GRAPH_FILE)
    return library_folder.load_library(dst)


# --- the check -------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Rollout:
    """A recorded rollout of the torch policy: per step and env."""

    observation: np.ndarray  # (T, B, obs_dim) float32
    is_init: np.ndarray  # (T, B) bool: an episode starts at this step (the LSTM state is zero)
    action: np.ndarray  # (T, B, 12) float32

    @property
    def resets(self) -> int:
        """Episode starts after the first step."""
        return int(self.is_init[1:].sum())


def training_env_cfg(run: LoadedRun, library_dir: Path) -> DictConfig:
    """The run's config reading the library at library_dir, stepping on one thread."""
    cfg = copy.deepcopy(run.cfg)
    OmegaConf.set_struct(cfg, False)
    cfg.motion.library = str(library_dir)
    cfg.env.threads = 1
    return cfg


def torch_rollout(run: LoadedRun, library_dir: Path, steps: int, num_envs: int, seed: int, progress: bool) -> Rollout:
    """``steps`` steps of the deterministic torch actor in the run's training env (its clips at their skill
    weights from the library at library_dir, its initialization and randomization)."""
    cfg = training_env_cfg(run, library_dir)
    clips, weights = skill_weighted_clips(load_training_clips(cfg), cfg.trainer.get("skill_weights") or {})
    env_run = dataclasses.replace(run, cfg=cfg)
    env = make_policy_env(env_run, clips, num_envs=num_envs, seed=seed, init=cfg.task.init, randomization=None, clip_weights=weights)
    obs_dim = int(run.ac.obs_norm.mean.numel())
    out = Rollout(np.empty((steps, num_envs, obs_dim), np.float32), np.empty((steps, num_envs), bool),
                  np.empty((steps, num_envs, 12), np.float32))
    try:
        td = env.reset()
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for t in tqdm(range(steps), desc="check: torch rollout", unit="step", file=sys.stderr, disable=not progress):
                out.observation[t] = td.get(keys.OBSERVATION).numpy()
                out.is_init[t] = td.get(keys.IS_INIT).reshape(-1).numpy()
                run.actor(td)
                out.action[t] = td.get(keys.ACTION).numpy()
                _, td = env.step_and_maybe_reset(td)
    finally:
        env.close()
    return out


def onnx_max_abs_diff(policy: OnnxPolicy, rollout: Rollout) -> float:
    """max |a_onnx - a_torch| over the rollout's steps and envs, the ONNX state zeroed where is_init."""
    policy.reset(np.ones(rollout.is_init.shape[1], dtype=bool))
    worst = 0.0
    for obs, is_init, action in zip(rollout.observation, rollout.is_init, rollout.action):
        policy.reset(is_init)
        worst = max(worst, float(np.abs(policy(obs) - action).max()))
    return worst


# --- the folder ------------------------------------------------------------------------------------


def refuse_foreign_folder(out: Path) -> None:
    """Raise ExportError if ``out`` exists and is neither a policy folder (policy.json) nor an empty folder."""
    if out.exists() and not (out.is_dir() and ((out / policy_format.SPEC_FILE).is_file() or not any(out.iterdir()))):
        raise ExportError(f"--out {out}: exists and is not a policy folder (no {policy_format.SPEC_FILE}); refusing to replace it")


@contextlib.contextmanager
def written_policy_folder(out: Path) -> Iterator[Path]:
    """Yield a temp folder beside ``out`` to fill; when the block ends without an error it replaces ``out``
    (a policy folder or an empty one; anything else is refused before any work); on an error it is removed."""
    refuse_foreign_folder(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp"))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~umask())  # a plain folder's permissions, not mkdtemp's 0o700
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --- the command -----------------------------------------------------------------------------------


def export_policy(run_dir: str | Path, out: str | Path, *, which: str = "last", steps: int = 2000, num_envs: int = 4,
                  seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """Export run_dir's policy to the folder ``out`` and check it (module docstring); returns the summary
    (the command's JSON line). Raises ExportError / CheckpointError for bad input, CheckFailed when the check fails."""
    run_dir, out = Path(run_dir), Path(out)
    if steps < 2 or num_envs < 1:
        raise ExportError(f"--steps {steps} / --envs {num_envs}: need at least 2 steps and 1 env")
    if out.resolve() == run_dir.resolve():
        raise ExportError(f"--out {out} is the run folder itself: give a new folder")
    refuse_foreign_folder(out)
    run = _load(run_dir, which)
    graph = actor_graph(run)
    with written_policy_folder(out) as tmp:
        lib = copy_library(motion_library.run_library(run.cfg, progress=progress), tmp / policy_format.LIBRARY_DIR)
        trained, _ = skill_weighted_clips(list(lib.clips.values()), run.cfg.trainer.get("skill_weights") or {})
        spec = policy_spec(run, graph, tmp, lib, [c.name for c in trained])
        export_onnx(graph, spec.onnx_path, spec)
        policy_format.write_spec(tmp, spec)
        rollout = torch_rollout(run, spec.library_dir, steps, num_envs, seed, progress)
        summary = {
            "onnx": str(out / policy_format.ONNX_FILE),
            "bytes": spec.onnx_path.stat().st_size,
            "params": sum(p.numel() for p in graph.parameters()),
            "max_abs_diff": onnx_max_abs_diff(OnnxPolicy(policy_format.load_spec(tmp)), rollout),
            "steps": steps,
            "resets": rollout.resets,
        }
        if rollout.resets < 1:
            raise CheckFailed(f"the check's rollout of {steps} steps x {num_envs} envs saw no episode reset; raise --steps: {json.dumps(summary)}")
        if not summary["max_abs_diff"] <= TOLERANCE:
            raise CheckFailed(f"ONNX and torch actions differ by {summary['max_abs_diff']:.3g} > {TOLERANCE} over {steps} steps "
                              f"x {num_envs} envs; {out} not written: {json.dumps(summary)}")
    # the training's W&B run (wandb_run_id.txt), where it has one, gets the folder as an artifact of type "policy"
    name = log_policy_artifact(run_dir, out, run.cfg, {**summary, "iteration": run.iteration, "weights": run.weights})
    if name is not None:
        print(f"W&B: {out} logged as the artifact {name} of the run's W&B run", flush=True)
    return summary


def _load(run_dir: Path, which: str) -> LoadedRun:
    """load_run (the weights evaluation loads), with a checkpoint that does not build the policy reported as such."""
    if not run_dir.is_dir():
        raise CheckpointError(f"RUN_DIR {run_dir}: no such folder")
    try:
        return load_run(run_dir, which=which)
    except CheckpointError:
        raise
    except (KeyError, RuntimeError, TypeError) as err:  # a state dict or config that does not fit the policy
        raise CheckpointError(f"{run_dir}: the checkpoint does not load as a policy ({type(err).__name__}: {str(err).splitlines()[0]})") from err


#: bad input (a path, a checkpoint, a config value, a clip: each error names it): exit code 2 with one line
BAD_INPUT = (ValueError, CheckpointError, FileNotFoundError)


def main(argv: Sequence[str] | None = None) -> None:
    parser = OneLineArgumentParser(prog="python -m platform.export", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a training run (its checkpoints/)")
    parser.add_argument("--out", type=Path, required=True, help="the policy folder to write (replaced if it is one)")
    parser.add_argument("--which", default="last", help="'last', 'best' or an iteration number (default: last)")
    parser.add_argument("--steps", type=int, default=2000, help="policy steps of the check's rollout (default 2000)")
    parser.add_argument("--envs", type=int, default=4, help="envs of the check's rollout (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the check's env (default 0)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        summary = export_policy(args.run_dir, args.out, which=args.which, steps=args.steps, num_envs=args.envs, seed=args.seed)
    except CheckFailed as err:
        print(f"{parser.prog}: check failed: {err}", file=sys.stderr)
        sys.exit(1)
    except BAD_INPUT as err:
        if os.environ.get("PLATFORM_TRACEBACK"):
            raise
        print(f"{parser.prog}: error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
