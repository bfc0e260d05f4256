"""The imitation env's TorchRL transform: :class:`ObservationNoise`, from the Hydra group ``randomization/``.

It adds Table 2's four sensor noises (zero-mean Gaussian) to the robot-state part of keys.OBSERVATION (the
policy's input); keys.ROBOT_STATE keeps the true state for metrics. The model parameters of Table 2 (masses,
sizes, friction) and the pushes live in the task (envs/tasks/randomization.py), sampled on reset for exactly the
reset envs, because they change the simulator rather than a tensor. The env itself emits the assembled
observation (envs/batched_env.py). The noise is a pure tensor map, :func:`add_observation_noise`, which the
dm_control door shares.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs.transforms import Transform

from envs.config import NoiseConfig
from envs.kernels import noise_kernel
from envs.tasks.imitation import DQ_J, OMEGA, Q_J, R_G, ROBOT_STATE_DIM
from platform import keys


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


class ObservationNoise(Transform):
    """Table 2's observation noise on the robot-state part of keys.OBSERVATION (in place of the key).

    ``generator`` is the env's ``torch_generator`` (reseeded by ``env.set_seed``). ``in_place``:
    noise the step's observation in its own buffer, for an env whose observation is a fresh buffer
    that nothing else noises (the imitation env's is: make_env sets it; saves a (B, 638) copy).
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
