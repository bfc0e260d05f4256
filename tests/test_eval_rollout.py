"""Tracking rollouts and metrics against hand-worked numbers (tiny env with known values)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule

from evals.metrics import assign_bins, rmse, rmse_by_bin, tracking_metrics, velocity_drift_error
from evals.rollout import pitch_up_rad, run_tracking
from platform import keys
from platform.motion.rotations import gravity_in_body, quat_from_euler
from tests.eval_tiny_env import REF_JOINT, REF_TILT, TinyTrackingEnv


def zero_actor() -> TensorDictModule:
    return TensorDictModule(lambda obs: torch.zeros(obs.shape[0], 12), [keys.OBSERVATION], [keys.ACTION])


def test_one_episode_per_env_and_masked_after_its_end() -> None:
    env = TinyTrackingEnv(fall_at=[0, 3, 7], episode_steps=10)
    log = run_tracking(env, zero_actor(), 15, progress=False, stop_when_all_done=False)
    assert log.alive.shape == (3, 15)
    # env 0 truncates on step 10 -> alive steps 0..9; env 1 falls on step 3; env 2 on step 7.
    np.testing.assert_array_equal(log.episode_steps, [10, 3, 7])
    np.testing.assert_array_equal(log.fell, [False, True, True])
    # The env auto-resets env 1 after its fall: its clip_time restarts, but those steps are masked.
    assert log.clip_time[1, 3] == 1 and not log.alive[1, 3]
    np.testing.assert_array_equal(log.clip_time[0, :10], np.arange(1, 11))


def test_metrics_hand_worked() -> None:
    env = TinyTrackingEnv(fall_at=[0, 3, 7, 0], episode_steps=10)
    log = run_tracking(env, zero_actor(), 12, progress=False)
    m = tracking_metrics(log)
    assert m["fall_rate"] == pytest.approx(0.5)  # 2 of 4 episodes terminated
    # |(0.5, 0) - (0.8, 0.4)| = sqrt(0.09 + 0.16) = 0.5 m/s at every step.
    assert m["velocity_rmse_mps"] == pytest.approx(0.5, abs=1e-6)
    assert m["forward_velocity_bias_mps"] == pytest.approx(-0.3, abs=1e-6)  # 0.5 forward against 0.8: slower
    assert math.isnan(m["slow_forward_velocity_bias_mps"])  # no reference step at 0.1-0.5 m/s
    log.velocity_ref[0, :5, 0] = 0.4  # env 0's first 5 steps now a slow reference: 0.5 - 0.4
    assert tracking_metrics(log)["slow_forward_velocity_bias_mps"] == pytest.approx(0.1, abs=1e-6)
    assert m["joint_rmse_rad"] == pytest.approx(REF_JOINT, abs=1e-6)  # zero joints vs 0.1 rad
    assert m["posture_rmse_rad"] == pytest.approx(REF_TILT, abs=1e-4)  # gravity tilted by 0.1 rad
    assert m["mean_reward"] == pytest.approx(1.0)
    assert m["steps"] == 10 + 3 + 7 + 10


def test_velocity_drift_keeps_the_slow_error_and_drops_the_stride_oscillation() -> None:
    env = TinyTrackingEnv(fall_at=[0, 0], episode_steps=100)
    log = run_tracking(env, zero_actor(), 100, progress=False, stop_when_all_done=False)
    # robot forward velocity = reference + 0.1 (too fast) + 0.2 (-1)^t (a swing every step), lateral exact
    t = np.arange(log.num_steps)
    log.velocity[..., :2] = log.velocity_ref[..., :2]
    log.velocity[..., 0] += 0.1 + 0.2 * (-1.0) ** t
    m = tracking_metrics(log)
    assert m["velocity_rmse_mps"] == pytest.approx(math.sqrt(0.5 * 0.3**2 + 0.5 * 0.1**2), abs=1e-6)  # 0.2236
    drift = velocity_drift_error(log)  # 30-step windows: 15 swings up, 15 down cancel -> 0.1 exactly inside
    np.testing.assert_allclose(drift[:, 15:85], 0.1, atol=1e-6)  # float32 velocities
    assert m["velocity_drift_rmse_mps"] == pytest.approx(0.1, abs=0.01)  # the 29 edge steps see odd windows
    # a window never reaches past an episode's end: env 0 alive 10 steps at a constant 0.4 error
    log.alive[0, 10:] = False
    log.velocity[0, :10, 0] = log.velocity_ref[0, :10, 0] + 0.4
    log.velocity[0, 10:, 0] = log.velocity_ref[0, 10:, 0] + 5.0  # after the end: must not count
    assert rmse(velocity_drift_error(log)[0], log.alive[0]) == pytest.approx(0.4, abs=1e-6)


def test_stops_once_all_done() -> None:
    env = TinyTrackingEnv(fall_at=[2, 4], episode_steps=10)
    log = run_tracking(env, zero_actor(), 50, progress=False)
    assert log.num_steps == 50 and not log.alive[:, 4:].any()


def test_deterministic_actor_uses_the_mean() -> None:
    from tensordict.nn import ProbabilisticTensorDictModule, ProbabilisticTensorDictSequential
    from torchrl.modules import NormalParamExtractor, TanhNormal

    net = TensorDictModule(
        torch.nn.Sequential(torch.nn.Linear(4, 24), NormalParamExtractor()), [keys.OBSERVATION], [keys.LOC, keys.SCALE]
    )
    actor = ProbabilisticTensorDictSequential(
        net, ProbabilisticTensorDictModule([keys.LOC, keys.SCALE], [keys.ACTION], distribution_class=TanhNormal)
    )
    a = run_tracking(TinyTrackingEnv([0, 0]), actor, 5, progress=False).action
    b = run_tracking(TinyTrackingEnv([0, 0]), actor, 5, progress=False).action
    np.testing.assert_array_equal(a, b)


def test_pitch_sign_nose_up_positive() -> None:
    # quat_from_euler's pitch is about +y (nose down for x forward, z up): -0.3 is 0.3 nose up.
    r_g = gravity_in_body(quat_from_euler(np.array(0.0), np.array(-0.3), np.array(0.0)))
    assert pitch_up_rad(r_g) == pytest.approx(0.3)


def test_binning_hand_worked() -> None:
    edges = (0.0, 0.05, 0.30, 0.60)
    e = np.array([0.0, 0.049, 0.05, 0.2999, 0.30, 0.59, 0.60, 1.2, np.nan])
    np.testing.assert_array_equal(assign_bins(e, edges), [0, 0, 1, 1, 2, 2, 3, 3, -1])
    with pytest.raises(ValueError, match="strictly increasing"):
        assign_bins(e, (0.0, 0.3, 0.3))


def test_rmse_by_bin_hand_worked() -> None:
    edges = (0.0, 0.05, 0.30, 0.60)
    pred = np.array([0.01, 0.02, 0.1, 0.2, 0.4, 0.9])  # bins 0, 0, 1, 1, 2, beyond
    err = np.array([[3.0, 4.0, 1.0, 1.0, 2.0, 100.0], [0.0, 0.0, 3.0, 3.0, 2.0, 100.0]])
    values, counts = rmse_by_bin(err, pred, edges)
    # bin 0: sqrt((9 + 16 + 0 + 0) / 4) = 2.5; bin 1: sqrt((1 + 1 + 9 + 9) / 4) = sqrt(5); bin 2: 2.
    np.testing.assert_allclose(values, [2.5, math.sqrt(5.0), 2.0])
    np.testing.assert_array_equal(counts, [4, 4, 2])
    mask = np.array([[True] * 6, [False] * 6])
    values, counts = rmse_by_bin(err, pred, edges, mask)
    np.testing.assert_allclose(values, [math.sqrt(12.5), 1.0, 2.0])  # sqrt((9+16)/2) = sqrt(12.5)
    np.testing.assert_array_equal(counts, [2, 2, 1])
    values, counts = rmse_by_bin(err, np.full(6, 0.01), edges)
    assert counts.tolist() == [12, 0, 0] and np.isnan(values[1])
