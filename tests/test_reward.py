"""The reward of eq. (1)-(6), checked with hand-worked numbers (pure functions, no simulator)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.config import RewardConfig, RewardWeights, TaskConfig, compose_config, parse
from envs.tasks.rewards import TERMS, ReferenceTarget, RobotMeasurement, compute_reward
from platform import go1

B = 3


def _paper_reward() -> RewardConfig:
    """The reward's constants as conf/task/imitation.yaml gives them (the paper's eq. 1-6)."""
    return parse(compose_config().task, TaskConfig, "task").reward


def _reference() -> ReferenceTarget:
    """A trotting-like reference: v_hat = (0.4, 0, 0), upright, h_hat = 0.29, the nominal joints moving."""
    x_ref = np.zeros((B, 19))
    x_ref[:, 0] = 0.4
    x_ref[:, 5] = -1.0
    x_ref[:, 6] = 0.29
    x_ref[:, 7:] = go1.STAND_JOINTS
    dq_hat = np.tile(np.linspace(-1.0, 1.0, 12), (B, 1))
    return ReferenceTarget(x_ref, dq_hat)


def _perfect(ref: ReferenceTarget) -> RobotMeasurement:
    """A robot exactly on the reference, with zero torque and torque change."""
    x = ref.x_ref
    zeros3, zeros12 = np.zeros((B, 3)), np.zeros((B, 12))
    return RobotMeasurement(
        q_j=x[:, 7:].copy(),
        dq_j=ref.dq_j_hat.copy(),
        omega=zeros3,
        r_g=x[:, 3:6].copy(),
        height=x[:, 6].copy(),
        v=x[:, 0:3].copy(),
        lin_vel_trunk=zeros3,
        tau=zeros12,
        dtau=zeros12,
        foot_contact=np.ones((B, 4), dtype=bool),
        trunk_contact=np.zeros(B, dtype=bool),
    )


def test_perfect_tracking_gives_one_for_every_term_and_the_total() -> None:
    ref = _reference()
    total, terms = compute_reward(_perfect(ref), ref, _paper_reward())
    assert set(terms) == {"r_v", "r_h", "r_b", "r_tau", "r_j"} == set(TERMS)
    for name, value in terms.items():
        np.testing.assert_allclose(value, 1.0, rtol=0, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(total, 1.0, atol=1e-12)  # the weights of eq. (1) sum to 1


def _with_errors(ref: ReferenceTarget) -> RobotMeasurement:
    m = _perfect(ref)
    v = m.v.copy()
    v[:, 0] += 0.1  # forward velocity 0.1 m/s too fast
    r_g = np.tile([np.sin(0.1), 0.0, -np.cos(0.1)], (B, 1))  # pitched by 0.1 rad
    tau = np.zeros((B, 12))
    tau[:, 2] = 10.0  # 10 N m on one calf
    dtau = np.zeros((B, 12))
    dtau[:, 5] = 2.0  # 2 N m change in one step on another joint
    dq = m.dq_j.copy()
    dq[:, 0] += 0.5  # one joint 0.5 rad/s off
    return dataclasses.replace(
        m, v=v, height=m.height + 0.05, r_g=r_g, tau=tau, dtau=dtau, q_j=m.q_j + 0.1, dq_j=dq
    )


def test_known_errors_give_the_values_of_eq_2_to_6() -> None:
    ref = _reference()
    total, terms = compute_reward(_with_errors(ref), ref, _paper_reward())
    # eq. (2): exp(-8 * 0.1^2) = exp(-0.08) = 0.923116
    np.testing.assert_allclose(terms["r_v"], 0.9231163, atol=1e-6)
    # eq. (3): exp(-80 * 0.05^2) = exp(-0.2) = 0.818731
    np.testing.assert_allclose(terms["r_h"], 0.8187308, atol=1e-6)
    # eq. (4): ||r_g - rg_hat||^2 = sin^2(0.1) + (1 - cos 0.1)^2 = 2 - 2 cos 0.1 = 0.0099917;
    # exp(-80 * 0.0099917) = exp(-0.799334) = 0.449629
    np.testing.assert_allclose(terms["r_b"], 0.4496285, atol=1e-6)
    # eq. (5): 0.5 exp(-(0.05 * 10)^2) + 0.5 exp(-(0.5 * 2)^2) = 0.5 * 0.778801 + 0.5 * 0.367879 = 0.573340
    np.testing.assert_allclose(terms["r_tau"], 0.5733401, atol=1e-6)
    # eq. (6): 0.25 exp(-2 * 12 * 0.1^2) + 0.75 exp(-2 * 0.5^2) = 0.25 * 0.786628 + 0.75 * 0.606531 = 0.651555
    np.testing.assert_allclose(terms["r_j"], 0.6515550, atol=1e-6)
    # eq. (1): 0.2 * 0.923116 + 0.1 * 0.818731 + 0.1 * 0.449629 + 0.2 * 0.573340 + 0.4 * 0.651555 = 0.686749
    np.testing.assert_allclose(total, 0.6867492, atol=1e-6)


def test_weights_and_scales_come_from_the_config() -> None:
    ref = _reference()
    cfg = dataclasses.replace(_paper_reward(), weights=RewardWeights(r_v=1.0, r_h=0.0, r_b=0.0, r_tau=0.0, r_j=0.0),
                              velocity_scale=2.0)
    total, terms = compute_reward(_with_errors(ref), ref, cfg)
    # only r_v counts, with scale 2: exp(-2 * 0.01) = 0.980199
    np.testing.assert_allclose(total, 0.9801987, atol=1e-6)
    np.testing.assert_allclose(terms["r_v"], total)


@pytest.mark.parametrize("name", sorted(TERMS))
def test_every_term_is_in_zero_one_and_falls_with_a_larger_error(name: str) -> None:
    ref = _reference()
    small, big = _with_errors(ref), _with_errors(ref)
    big = dataclasses.replace(
        big,
        v=big.v * 3,
        height=big.height + 0.1,
        r_g=np.tile([np.sin(0.3), 0.0, -np.cos(0.3)], (B, 1)),
        tau=big.tau * 3,
        dtau=big.dtau * 3,
        q_j=big.q_j + 0.3,
        dq_j=big.dq_j + 1.0,
    )
    cfg = _paper_reward()
    lo, hi = TERMS[name](big, ref, cfg), TERMS[name](small, ref, cfg)
    assert np.all((0 <= lo) & (lo < hi) & (hi <= 1))
