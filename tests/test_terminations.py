"""The termination conditions of envs/terminations.py on hand-made rows, with the shipped thresholds of
conf/task/imitation.yaml (min_height 0.12 m, max_tilt 1.2 rad, max_height_error 0.15 m, max_posture_error 0.8,
max_joint_error 1.0 rad) packed as the env packs them (envs/kernels.py pack_params). The kernel's composition of
them is compared with the numpy oracle in tests/test_env_kernels.py."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from envs import terminations
from envs.config import TaskConfig, compose_config, parse
from envs.kernels import pack_params
from platform.layouts import MEASUREMENT, TARGET

EPISODE_STEPS = 1000
H, RG, QJ = MEASUREMENT["height"], MEASUREMENT["r_g"], MEASUREMENT["q_j"]
H_HAT, RG_HAT, QJ_HAT = TARGET["h_hat"], TARGET["rg_hat"], TARGET["qj_hat"]


@pytest.fixture(scope="module")
def task() -> TaskConfig:
    return parse(compose_config().task, TaskConfig, "task")


@pytest.fixture(scope="module")
def params(task: TaskConfig) -> np.ndarray:
    return pack_params(task, EPISODE_STEPS)


def standing(height: float = 0.3, tilt: float = 0.0) -> np.ndarray:
    """A measurement row: the trunk at ``height`` m, its z axis tilted by ``tilt`` rad about the trunk's y axis."""
    m = np.zeros(MEASUREMENT.dim)
    m[H.start] = height
    m[RG] = (math.sin(tilt), 0.0, -math.cos(tilt))
    return m


def reference(height: float = 0.3) -> np.ndarray:
    """A target row: upright at ``height`` m, every joint at 0 rad."""
    ref = np.zeros(TARGET.dim)
    ref[H_HAT.start] = height
    ref[RG_HAT] = (0.0, 0.0, -1.0)
    return ref


def test_the_shipped_thresholds_are_the_ones_checked(task: TaskConfig) -> None:
    t = task.termination
    assert (t.min_height, t.max_tilt, t.trunk_contact) == (0.12, 1.2, True)
    assert (t.max_height_error, t.max_posture_error, t.max_joint_error) == (0.15, 0.8, 1.0)


def test_a_trunk_below_min_height_falls(params: np.ndarray) -> None:
    assert not terminations.fell(standing(0.3), params, False)
    assert not terminations.fell(standing(0.13), params, False)
    assert terminations.fell(standing(0.11), params, False)


def test_a_tilt_beyond_max_tilt_falls(params: np.ndarray) -> None:
    assert not terminations.fell(standing(tilt=0.5), params, False)
    assert not terminations.fell(standing(tilt=1.15), params, False)
    assert terminations.fell(standing(tilt=1.25), params, False)
    assert terminations.fell(standing(tilt=math.pi), params, False)  # upside down


def test_trunk_contact_falls_only_when_switched_on(task: TaskConfig, params: np.ndarray) -> None:
    assert terminations.fell(standing(), params, True)
    off = dataclasses.replace(task, termination=dataclasses.replace(task.termination, trunk_contact=False))
    assert not terminations.fell(standing(), pack_params(off, EPISODE_STEPS), True)


def test_the_reference_itself_does_not_drift(params: np.ndarray) -> None:
    assert not terminations.drifted(standing(), reference(), params)


def test_a_height_error_beyond_its_bound_drifts(params: np.ndarray) -> None:
    assert not terminations.drifted(standing(0.3), reference(0.44), params)
    assert terminations.drifted(standing(0.3), reference(0.46), params)
    assert terminations.drifted(standing(0.46), reference(0.3), params)  # |h - h_hat|: above the reference too


def test_a_posture_error_beyond_its_bound_drifts(params: np.ndarray) -> None:
    """||r_g - rg_hat|| = 2 sin(tilt / 2) for a tilt from upright: 0.8 is a tilt of 0.823 rad."""
    assert not terminations.drifted(standing(tilt=0.8), reference(), params)
    assert terminations.drifted(standing(tilt=0.85), reference(), params)
    assert not terminations.fell(standing(tilt=0.85), params, False)  # drift, not a fall


def test_an_rms_joint_error_beyond_its_bound_drifts(params: np.ndarray) -> None:
    m = standing()
    m[QJ] = 0.95
    assert not terminations.drifted(m, reference(), params)
    m[QJ] = 1.05
    assert terminations.drifted(m, reference(), params)
    m[QJ] = 0.0
    m[QJ.start] = 3.5  # one joint 3.5 rad off: RMS 3.5 / sqrt(12) = 1.01 rad
    assert terminations.drifted(m, reference(), params)
    m[QJ.start] = 3.4  # RMS 0.98 rad
    assert not terminations.drifted(m, reference(), params)


def test_the_horizontal_drift_limit() -> None:
    """The trunk 0.5 m from the reference (0.3, 0.4): beyond a 0.4 m limit, within 0.6 m; inf is off."""
    assert terminations.drifted_from_reference(0.3, 0.4, 0.0, 0.0, 0.4)
    assert not terminations.drifted_from_reference(0.3, 0.4, 0.0, 0.0, 0.6)
    assert not terminations.drifted_from_reference(0.3, 0.4, 0.0, 0.0, math.inf)
    assert not terminations.drifted_from_reference(1e6, 0.0, 0.0, 0.0, math.inf)
    assert not terminations.drifted_from_reference(1.3, 0.4, 1.2, 0.45, 0.4)  # where the reference went too
    assert terminations.drifted_from_reference(1.0, 0.0, 1.2, 0.0, 0.1)  # a jump landing 0.2 m short


def test_the_time_limit(params: np.ndarray) -> None:
    assert not terminations.timed_out(0, params)
    assert not terminations.timed_out(EPISODE_STEPS - 1, params)
    assert terminations.timed_out(EPISODE_STEPS, params)


def test_a_non_looping_clip_ends_at_its_last_frame() -> None:
    assert not terminations.clip_ended(48, 50, False)
    assert terminations.clip_ended(49, 50, False)
    assert not terminations.clip_ended(49, 50, True)
    assert not terminations.clip_ended(1000, 50, True)  # a looping clip wraps
