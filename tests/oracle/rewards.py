"""The numpy oracle of the reward: eq. (1)-(6) of the paper written over batches, the formulas the row functions of
envs/rewards.py must reproduce (tests/test_reward.py compares them on random inputs and on hand-worked numbers).

Every term maps a batch of measurements (tests/oracle/imitation.py RobotMeasurement) and reference targets
(ReferenceTarget) to (B,) values in [0, 1]; ``c`` is one term's entry of ``task.reward`` ({weight, parameters}).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from platform.layouts import X_REF

if TYPE_CHECKING:
    from tests.oracle.imitation import ReferenceTarget, RobotMeasurement


def _sq(err: np.ndarray) -> np.ndarray:
    """Squared Euclidean norm over the last axis: (B, D) -> (B,)."""
    return np.einsum("bi,bi->b", err, err)


def r_v(m: RobotMeasurement, ref: ReferenceTarget, c: Mapping[str, float]) -> np.ndarray:
    """Eq. (2): exp(-8 ||v - v_hat||^2), v = (forward, lateral, yaw rate)."""
    return np.exp(-c["scale"] * _sq(m.v - ref.x_ref[:, X_REF["v_hat"]]))


def r_h(m: RobotMeasurement, ref: ReferenceTarget, c: Mapping[str, float]) -> np.ndarray:
    """Eq. (3): exp(-80 (h - h_hat)^2)."""
    return np.exp(-c["scale"] * (m.height - ref.x_ref[:, X_REF.offset("h_hat")]) ** 2)


def r_b(m: RobotMeasurement, ref: ReferenceTarget, c: Mapping[str, float]) -> np.ndarray:
    """Eq. (4): exp(-80 ||r_g - rg_hat||^2)."""
    return np.exp(-c["scale"] * _sq(m.r_g - ref.x_ref[:, X_REF["rg_hat"]]))


def r_tau(m: RobotMeasurement, ref: ReferenceTarget, c: Mapping[str, float]) -> np.ndarray:  # noqa: ARG001
    """Eq. (5): 0.5 exp(-||0.05 tau||^2) + 0.5 exp(-||0.5 dtau||^2), dtau in N m per policy step."""
    size = np.exp(-_sq(c["torque_coef"] * m.tau))
    rate = np.exp(-_sq(c["rate_coef"] * m.dtau))
    return c["mix"] * size + (1.0 - c["mix"]) * rate


def r_j(m: RobotMeasurement, ref: ReferenceTarget, c: Mapping[str, float]) -> np.ndarray:
    """Eq. (6): 0.25 exp(-2 ||dq_j||^2) + 0.75 exp(-2 ||d dq_j||^2) (position / velocity errors)."""
    pos = np.exp(-c["pos_scale"] * _sq(m.q_j - ref.x_ref[:, X_REF["qj_hat"]]))
    vel = np.exp(-c["vel_scale"] * _sq(m.dq_j - ref.dq_j_hat))
    return c["pos_weight"] * pos + c["vel_weight"] * vel


#: the paper's terms, by name
TERMS = {"r_v": r_v, "r_h": r_h, "r_b": r_b, "r_tau": r_tau, "r_j": r_j}


def compute_reward(m: RobotMeasurement, ref: ReferenceTarget, reward: Mapping[str, Mapping[str, float]]
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:  # fmt: skip
    """Eq. (1): the weighted sum (B,) and each term (B,), summed in ``reward``'s order."""
    terms = {name: TERMS[name](m, ref, reward[name]) for name in reward}
    total = sum(reward[name]["weight"] * value for name, value in terms.items())
    return total, terms
