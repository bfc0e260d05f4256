"""The numpy oracle of the observation noise (envs/transforms.py add_observation_noise, whose arithmetic is
envs/kernels.py noise_kernel): the same torch draw, the formulas in numpy."""

from __future__ import annotations

import numpy as np
import torch

from envs.config import NoiseConfig
from envs.robot_state import DQ_J, OMEGA, Q_J, R_G, ROBOT_STATE_DIM
from envs.transforms import ObservationNoise, noise_scale

_CROSS_A = np.array([1, 2, 0])  # (a x b)_i = a_{i+1} b_{i+2} - a_{i+2} b_{i+1}
_CROSS_B = np.array([2, 0, 1])


def _rotate(v: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """Rotate vectors v (B, 3) by rotation vectors (B, 3) (Rodrigues), numpy.

    v cos(a) + (k x v) sin(a) + k (k . v)(1 - cos(a)), k the unit axis and a the angle.
    """
    angle = np.sqrt(np.einsum("bi,bi->b", rotvec, rotvec))[:, None]
    axis = rotvec / np.maximum(angle, 1e-12)
    cos = np.cos(angle)
    cross = axis[:, _CROSS_A] * v[:, _CROSS_B] - axis[:, _CROSS_B] * v[:, _CROSS_A]
    dot = np.einsum("bi,bi->b", axis, v)[:, None]
    return v * cos + cross * np.sin(angle) + axis * (dot * (1.0 - cos))


def numpy_observation_noise(observation: torch.Tensor, noise: NoiseConfig, generator: torch.Generator, *,
                            in_place: bool = False) -> torch.Tensor:  # fmt: skip
    """add_observation_noise in numpy: the additive noises, then r_g rotated by the draw's rotation vector and
    renormalized."""
    out = observation.numpy() if in_place else observation.numpy().copy()
    draw = torch.randn((out.shape[0], ROBOT_STATE_DIM), generator=generator).numpy()
    draw *= noise_scale(noise)
    for field in (Q_J, DQ_J, OMEGA):  # additive noise; r_g is rotated below
        out[:, field] += draw[:, field]
    if noise.posture > 0:
        r_g = _rotate(out[:, R_G].astype(np.float64), draw[:, R_G].astype(np.float64))
        out[:, R_G] = r_g / np.maximum(np.sqrt(np.einsum("bi,bi->b", r_g, r_g)), 1e-12)[:, None]
    return torch.from_numpy(out)


class NumpyObservationNoise(ObservationNoise):
    """ObservationNoise whose every path noises with :func:`numpy_observation_noise`."""

    def noised(self, observation: torch.Tensor, in_place: bool) -> torch.Tensor:
        return numpy_observation_noise(observation, self.noise, self.generator, in_place=in_place)
