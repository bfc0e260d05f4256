"""TorchRL transforms of the imitation env, composed from the Hydra groups ``reference/`` and ``randomization/``.

- :class:`ReferenceWindow` (group ``reference``: horizon N, pad_to, keep_window): zero-pads the
  env's window of frames t+1 .. t+N (B, N, 19) to pad_to frames and assembles keys.OBSERVATION =
  [robot state (30), window flattened (19 * pad_to)]; the padded frames are exactly zero.
- :class:`ObservationNoise` (group ``randomization``: the four sensor noises of Table 2): adds
  zero-mean Gaussian noise to the robot-state part of keys.OBSERVATION (the policy's input);
  keys.ROBOT_STATE keeps the true state for metrics. The model parameters of Table 2 (masses,
  sizes, friction) and the pushes live in the task (envs/tasks/randomization.py), sampled on reset
  for exactly the reset envs, because they change the simulator rather than a tensor.

Both functions are pure tensor maps (:func:`assemble_observation`, :func:`add_observation_noise`),
shared by the dm_control door.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from envs.config import NoiseConfig
from envs.kernels import noise_kernel
from envs.tasks.imitation import DQ_J, OMEGA, Q_J, R_G, ROBOT_STATE_DIM
from platform import keys
from platform.layouts import ROBOT_STATE, WINDOW
from platform.layouts import observation as observation_layout
from platform.motion.clip import X_REF_DIM


#: attribute set on a window tensor whose observation is already assembled (:func:`mark_assembled`)
_ASSEMBLED = "_assembled_observation"


def mark_assembled(window: torch.Tensor, robot_state: torch.Tensor, observation: torch.Tensor) -> None:
    """Record on ``window`` (B, N, 19) that ``observation`` (B, 30 + 19 * pad_to), a fresh buffer, already
    holds ``robot_state`` (B, 30), then ``window`` (a view of it), then zeros: what :func:`assemble_observation`
    would build. Its next call on this window and robot state returns that buffer instead (once)."""
    setattr(window, _ASSEMBLED, (robot_state, observation))


def assemble_observation(
    robot_state: torch.Tensor, window: torch.Tensor, pad_to: int, *, with_window: bool = True
) -> tuple[torch.Tensor | None, torch.Tensor]:
    """Zero-pad window (B, N, 19) to (B, pad_to, 19) and build the observation (B, 30 + 19 * pad_to).

    A window marked by :func:`mark_assembled` (the compiled task writes the observation straight into its
    buffer) gives that buffer, with no copy, once and only for the same robot-state tensor. CPU tensors. The big buffer is made with numpy (single-threaded): torch would split a
    (256, 638) fill over its OpenMP threads, which compete with MuJoCo's stepping threads
    (measured: 10 ms instead of 20 us on a loaded 2-core machine). The returned window is a
    view into the observation's last 19 * pad_to numbers (no copy); None without ``with_window`` (saves
    its two torch calls where the caller drops it).
    """
    b, n, _ = window.shape
    layout = observation_layout(pad_to)
    state, win = layout[ROBOT_STATE.fields[0].name].start, layout[WINDOW]
    marked = window.__dict__.pop(_ASSEMBLED, None)
    if marked is not None and marked[0] is robot_state and marked[1].shape[1] == layout.dim:
        observation = marked[1]
        return (observation[:, win].view(b, pad_to, X_REF_DIM) if with_window else None), observation
    observation = np.empty((b, layout.dim), dtype=np.float32)
    observation[:, state : state + ROBOT_STATE_DIM] = robot_state.numpy()
    observation[:, win.start : win.start + X_REF_DIM * n] = window.numpy().reshape(b, n * X_REF_DIM)
    observation[:, win.start + X_REF_DIM * n : win.stop] = 0.0  # the padded frames (none at horizon = pad_to)
    observation = torch.from_numpy(observation)
    return (observation[:, win].view(b, pad_to, X_REF_DIM) if with_window else None), observation


def _noise_std(noise: NoiseConfig) -> np.ndarray:
    """Per-column standard deviations (30,) over the robot state: q_j, dq_j, omega, then r_g's rotation vector."""
    std = np.empty(ROBOT_STATE_DIM)
    std[Q_J], std[DQ_J], std[OMEGA], std[R_G] = noise.joint_pos, noise.joint_vel, noise.angular_velocity, noise.posture
    return std


def noise_scale(noise: NoiseConfig) -> np.ndarray:
    """:func:`_noise_std` as float32 (the draw's dtype), built once per noise setting."""
    key = (noise.joint_pos, noise.joint_vel, noise.angular_velocity, noise.posture)
    if key not in _NOISE_SCALES:
        _NOISE_SCALES[key] = _noise_std(noise).astype(np.float32)
    return _NOISE_SCALES[key]


_NOISE_SCALES: dict[tuple[float, ...], np.ndarray] = {}


def add_observation_noise(
    observation: torch.Tensor, noise: NoiseConfig, generator: torch.Generator, *, in_place: bool = False
) -> torch.Tensor:
    """A noisy copy of observation (B, D >= 30) (CPU): Table 2's sensor noises on the robot state.

    q_j += N(0, joint_pos^2), dq_j += N(0, joint_vel^2), trunk angular velocity += N(0, angular_velocity^2);
    r_g is rotated by a rotation vector with i.i.d. N(0, posture^2) components (trunk frame) and
    renormalized, so it stays a unit vector and its angle error is the posture noise. One torch
    draw of (B, 30) standard normals per call (seeded by ``generator``); the arithmetic is one compiled call
    (envs/kernels.py noise_kernel; its numpy oracle: tests/oracle/noise.py). ``in_place``: write into
    ``observation`` (a buffer nothing else holds) instead of a copy.
    """
    out = observation.numpy() if in_place else observation.numpy().copy()
    draw = torch.randn((out.shape[0], ROBOT_STATE_DIM), generator=generator).numpy()
    noise_kernel(out, draw, noise_scale(noise), noise.posture > 0)
    return torch.from_numpy(out)


class ReferenceWindow(Transform):
    """Pad the reference window to ``pad_to`` frames and assemble keys.OBSERVATION.

    in_keys: [ROBOT_STATE (B, 30), REFERENCE_WINDOW (B, horizon, 19)];
    out_keys: [OBSERVATION (B, 30 + 19 * pad_to)] and, with ``keep_window``, REFERENCE_WINDOW
    (B, pad_to, 19) (a view into the observation). By default the separate window is dropped: its
    numbers are the observation's last 19 * pad_to, and every extra key costs TorchRL time per step.
    """

    def __init__(self, horizon: int, pad_to: int, keep_window: bool = False) -> None:
        if not 1 <= horizon <= pad_to:
            raise ValueError(f"reference.horizon must be in [1, reference.pad_to={pad_to}], got {horizon}")
        out_keys = [keys.REFERENCE_WINDOW, keys.OBSERVATION] if keep_window else [keys.OBSERVATION]
        super().__init__(in_keys=[keys.ROBOT_STATE, keys.REFERENCE_WINDOW], out_keys=out_keys)
        self.horizon = horizon
        self.pad_to = pad_to
        self.keep_window = keep_window

    @property
    def obs_dim(self) -> int:
        return observation_layout(self.pad_to).dim

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        window = next_tensordict.get(keys.REFERENCE_WINDOW)
        if window.shape[-2] != self.horizon:
            raise ValueError(f"ReferenceWindow: the env gives {window.shape[-2]} frames, expected horizon {self.horizon}")
        padded, observation = assemble_observation(next_tensordict.get(keys.ROBOT_STATE), window, self.pad_to, with_window=self.keep_window)
        if self.keep_window:
            next_tensordict.set(keys.REFERENCE_WINDOW, padded)
        else:
            del next_tensordict[keys.REFERENCE_WINDOW]
        next_tensordict.set(keys.OBSERVATION, observation)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def reset_rows(self, rows: dict) -> dict:
        """The reset effect on just the k reset rows, a flat dict {key: (k, ...) tensor} (or a
        TensorDict): ImitationTransformedEnv's lean reset. The same numbers as :meth:`_call`."""
        window = rows[keys.REFERENCE_WINDOW]
        padded, observation = assemble_observation(rows[keys.ROBOT_STATE], window, self.pad_to, with_window=self.keep_window)
        if self.keep_window:
            rows[keys.REFERENCE_WINDOW] = padded
        else:
            del rows[keys.REFERENCE_WINDOW]
        rows[keys.OBSERVATION] = observation
        return rows

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch = observation_spec.shape
        if self.keep_window:
            observation_spec[keys.REFERENCE_WINDOW] = Unbounded(shape=(*batch, self.pad_to, X_REF_DIM))
        else:
            del observation_spec[keys.REFERENCE_WINDOW]
        observation_spec[keys.OBSERVATION] = Unbounded(shape=(*batch, self.obs_dim))
        return observation_spec


class ObservationNoise(Transform):
    """Table 2's observation noise on the robot-state part of keys.OBSERVATION (in place of the key).

    ``generator`` is the env's ``torch_generator`` (reseeded by ``env.set_seed``). ``in_place``:
    noise the step's observation in its own buffer, for use right after ReferenceWindow, whose
    observation is a fresh buffer every call (make_env composes them so; saves a (B, 638) copy).
    """

    def __init__(self, noise: NoiseConfig, generator: torch.Generator, *, in_place: bool = False) -> None:
        super().__init__(in_keys=[keys.OBSERVATION], out_keys=[keys.OBSERVATION])
        self.noise = noise
        self.generator = generator
        self.in_place = in_place

    def noised(self, observation: torch.Tensor, in_place: bool) -> torch.Tensor:
        """:func:`add_observation_noise` with this transform's noise and generator (every path noises here)."""
        return add_observation_noise(observation, self.noise, self.generator, in_place=in_place)

    def _apply_transform(self, observation: torch.Tensor) -> torch.Tensor:
        return self.noised(observation, self.in_place)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """Transform._call for the one key, without its generic key loop."""
        observation = next_tensordict.get(keys.OBSERVATION)
        return next_tensordict.set(keys.OBSERVATION, self._apply_transform(observation))

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """Noise the reset rows only: on a partial reset TorchRL keeps the other rows from the input."""
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None or bool(reset.all()):
            return self._call(tensordict_reset)
        ids = reset.reshape(-1).nonzero().squeeze(-1)
        observation = tensordict_reset.get(keys.OBSERVATION).clone()
        observation[ids] = self.noised(observation[ids], False)
        tensordict_reset.set(keys.OBSERVATION, observation)
        return tensordict_reset

    def reset_rows(self, rows: dict) -> dict:
        """Noise just the k reset rows (a flat dict {key: (k, ...) tensor}, or a TensorDict): the same
        (k, 30) draw as :meth:`_reset` makes."""
        rows[keys.OBSERVATION] = self.noised(rows[keys.OBSERVATION], self.in_place)
        return rows

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        return observation_spec  # same key, same shape
