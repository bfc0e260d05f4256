"""The imitation reward, eq. (1)-(6) of the paper (section 3.5): each term one named row function, defined once.

A term maps one env's measurement ``m`` (a platform/layouts.py MEASUREMENT row) and reference target ``ref`` (a
TARGET row) to a value in [0, 1], reading its parameters ``p`` in the order its :func:`term` declaration names
them. The reward is eq. (1), the weighted sum of the terms in :data:`TERMS` order, which the config, the logs
(``reward_terms/<name>``) and the env kernel read. conf/task/imitation.yaml gives every term its weight and its
parameters under ``task.reward.<name>``. The env kernel (envs/kernels.py) calls :func:`reward_row` on each env, and
numba compiles the terms into it. A new term is therefore a function here plus its entry in the YAML (the recipe:
envs/README.md, "Add a reward term").

Notation follows the paper: v (base velocity in x_ref's representation), h (trunk height), r_g (gravity direction
in the trunk frame), tau (joint torques), q_j / dq_j (joint positions / velocities); hats are the reference.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numba import literal_unroll, njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from platform.cli import ConfigError
from platform.layouts import MEASUREMENT, TARGET

# where each quantity sits in a measurement row and a target row (numba compiles them in as constants)
_V, _H, _RG, _QJ, _DQ, _OM, _TAU, _DTAU = (
    MEASUREMENT.offset(n) for n in ("v", "height", "r_g", "q_j", "dq_j", "omega", "tau", "dtau"))
_V_HAT, _RG_HAT, _H_HAT, _QJ_HAT, _DQJ_HAT = (TARGET.offset(n) for n in ("v_hat", "rg_hat", "h_hat", "qj_hat", "dqj_hat"))
NUM_JOINTS = MEASUREMENT.field("q_j").size


@dataclasses.dataclass(frozen=True)
class Term:
    """One reward term: its row function ``fn(m, ref, p) -> float``, its parameters' names (``p``'s order) and the
    upper bound of those that have one (every parameter is >= 0)."""

    name: str
    fn: Callable[[np.ndarray, np.ndarray, np.ndarray], float]
    params: tuple[str, ...]
    at_most: Mapping[str, float]


#: the reward's terms by name, in eq. (1)'s order: the order of the logs, of the kernel's sum and of ``reward_terms``
TERMS: dict[str, Term] = {}


def term(*params: str, at_most: Mapping[str, float] | None = None) -> Callable[[Callable], Callable]:
    """Decorator: compile a row function (numba) and register it under its name with its parameters ``params``."""

    def add(fn: Callable) -> Callable:
        if fn.__name__ in TERMS:
            raise ValueError(f"reward term {fn.__name__!r} is registered twice")
        unknown = set(at_most or {}) - set(params)
        if unknown:
            raise ValueError(f"reward term {fn.__name__}: at_most names {sorted(unknown)}, which are not its parameters")
        compiled = njit(cache=True, nogil=True)(fn)
        TERMS[fn.__name__] = Term(fn.__name__, compiled, tuple(params), dict(at_most or {}))
        return compiled

    return add


@njit(cache=True, nogil=True, inline="always")
def squared_error(a: np.ndarray, a0: int, b: np.ndarray, b0: int, n: int) -> float:
    """sum_j (a[a0 + j] - b[b0 + j])^2 over j < n: the squared distance of two fields of two rows."""
    total = 0.0
    for j in range(n):
        total += (a[a0 + j] - b[b0 + j]) ** 2
    return total


@njit(cache=True, nogil=True, inline="always")
def squared_norm(a: np.ndarray, a0: int, n: int, scale: float) -> float:
    """sum_j (scale a[a0 + j])^2 over j < n."""
    total = 0.0
    for j in range(n):
        total += (scale * a[a0 + j]) ** 2
    return total


# --- the terms of eq. (2)-(6) ----------------------------------------------------------------------------------
@term("scale")
def r_v(m: np.ndarray, ref: np.ndarray, p: np.ndarray) -> float:
    """Eq. (2): exp(-scale ||v - v_hat||^2), v = (forward, lateral, yaw rate)."""
    return np.exp(-p[0] * squared_error(m, _V, ref, _V_HAT, 3))


@term("scale")
def r_h(m: np.ndarray, ref: np.ndarray, p: np.ndarray) -> float:
    """Eq. (3): exp(-scale (h - h_hat)^2)."""
    return np.exp(-p[0] * (m[_H] - ref[_H_HAT]) ** 2)


@term("scale")
def r_b(m: np.ndarray, ref: np.ndarray, p: np.ndarray) -> float:
    """Eq. (4): exp(-scale ||r_g - rg_hat||^2)."""
    return np.exp(-p[0] * squared_error(m, _RG, ref, _RG_HAT, 3))


@term("torque_coef", "rate_coef", "mix", at_most={"mix": 1.0})
def r_tau(m: np.ndarray, ref: np.ndarray, p: np.ndarray) -> float:  # noqa: ARG001 (every term takes the target)
    """Eq. (5): mix exp(-||torque_coef tau||^2) + (1 - mix) exp(-||rate_coef dtau||^2), dtau per policy step."""
    torque_coef, rate_coef, mix = p[0], p[1], p[2]
    size = np.exp(-squared_norm(m, _TAU, NUM_JOINTS, torque_coef))
    rate = np.exp(-squared_norm(m, _DTAU, NUM_JOINTS, rate_coef))
    return mix * size + (1.0 - mix) * rate


@term("pos_scale", "vel_scale", "pos_weight", "vel_weight")
def r_j(m: np.ndarray, ref: np.ndarray, p: np.ndarray) -> float:
    """Eq. (6): pos_weight exp(-pos_scale ||q_j - qj_hat||^2) + vel_weight exp(-vel_scale ||dq_j - dqj_hat||^2)."""
    pos_scale, vel_scale, pos_weight, vel_weight = p[0], p[1], p[2], p[3]
    pos = np.exp(-pos_scale * squared_error(m, _QJ, ref, _QJ_HAT, NUM_JOINTS))
    vel = np.exp(-vel_scale * squared_error(m, _DQ, ref, _DQJ_HAT, NUM_JOINTS))
    return pos_weight * pos + vel_weight * vel


# --- eq. (1): the weighted sum ---------------------------------------------------------------------------------
def functions() -> tuple:
    """The terms' row functions in :data:`TERMS` order (what :func:`reward_row` composes)."""
    return tuple(t.fn for t in TERMS.values())


_FUNCTIONS = functions()
NUM_TERMS = len(_FUNCTIONS)
# literal_unroll over a tuple of compiled functions is numba's "first-class function" feature, which warns as
# experimental at each compile; measured: the same speed as the terms written inline, and cacheable
warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning, module=r"numba\..*|envs\.rewards")


@njit(cache=True, nogil=True)
def reward_row(m: np.ndarray, ref: np.ndarray, packed: np.ndarray, at: np.ndarray, terms: np.ndarray, i: int) -> float:
    """Eq. (1) for one env: each term's value into ``terms[k, i]`` (k in TERMS order), and the weighted sum.

    ``packed`` holds, term after term, its weight then its parameters; term k's run is ``packed[at[k]:at[k + 1]]``
    (:func:`pack`).
    """
    total = 0.0
    k = 0
    for fn in literal_unroll(_FUNCTIONS):
        value = fn(m, ref, packed[at[k] + 1 : at[k + 1]])
        terms[k, i] = value
        total += packed[at[k]] * value
        k += 1
    return total


@njit(cache=True, nogil=True)
def reward_rows(measurements: np.ndarray, targets: np.ndarray, packed: np.ndarray, at: np.ndarray,
                keep: np.ndarray, terms: np.ndarray, total: np.ndarray) -> None:  # fmt: skip
    """:func:`reward_row` over B envs (rows of (B, MEASUREMENT.dim) and (B, TARGET.dim)); envs with ``keep`` False
    (B,) get 0 for every term and the total."""
    for i in range(measurements.shape[0]):
        if keep[i]:
            total[i] = reward_row(measurements[i], targets[i], packed, at, terms, i)
        else:
            total[i] = 0.0
            for k in range(terms.shape[0]):
                terms[k, i] = 0.0


def compute_reward(measurements: np.ndarray, targets: np.ndarray, packed: np.ndarray, at: np.ndarray,
                   keep: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:  # fmt: skip
    """Eq. (1) over B envs: the total (B,) and each term {name: (B,)} (0 where ``keep`` is False)."""
    b = measurements.shape[0]
    terms, total = np.empty((NUM_TERMS, b)), np.empty(b)
    keep = np.ones(b, dtype=np.bool_) if keep is None else np.asarray(keep, dtype=np.bool_)
    reward_rows(np.ascontiguousarray(measurements, dtype=np.float64), np.ascontiguousarray(targets, dtype=np.float64),
                packed, at, keep, terms, total)
    return total, dict(zip(TERMS, terms))


# --- the config: task.reward ------------------------------------------------------------------------------------
def checked(reward: Mapping[str, Mapping[str, Any]], group: str = "task.reward") -> dict[str, dict[str, float]]:
    """``reward`` ({term: {weight, <its parameters>}}) as floats, in :data:`TERMS` order, once it gives every term
    a finite weight >= 0 and exactly its parameters, each a finite number >= 0 within its bound; else a ConfigError
    naming the key."""
    unknown = [name for name in reward if name not in TERMS]
    if unknown:
        raise ConfigError(f"{group}.{unknown[0]}: unknown reward term; terms: {', '.join(TERMS)} (envs/rewards.py)")
    out = {}
    for name, t in TERMS.items():
        allowed = ("weight", *t.params)
        if name not in reward:
            raise ConfigError(f"{group}.{name} has no value: every reward term needs its {', '.join(allowed)} "
                              "(conf/task/imitation.yaml)")
        entry = reward[name]
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{group}.{name} must be a group of keys ({', '.join(allowed)}), got {entry!r}")
        for key in entry:
            if key not in allowed:
                raise ConfigError(f"{group}.{name}.{key}: unknown key; allowed keys: {', '.join(allowed)}")
        out[name] = {}
        for key in allowed:
            if key not in entry:
                raise ConfigError(f"{group}.{name}.{key} has no value; keys of {name}: {', '.join(allowed)}")
            value = entry[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{group}.{name}.{key} must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"{group}.{name}.{key} must be >= 0 and finite, got {value}")
            if key in t.at_most and value > t.at_most[key]:
                raise ConfigError(f"{group}.{name}.{key} must be in [0, {t.at_most[key]}], got {value}")
            out[name][key] = value
    return out


def pack(reward: Mapping[str, Mapping[str, float]]) -> tuple[np.ndarray, np.ndarray]:
    """(packed, at) of :func:`reward_row`: per term in TERMS order its weight then its parameters (float64), and
    where each term's run starts (NUM_TERMS + 1,) int64."""
    reward = checked(reward)
    runs = [[reward[name]["weight"], *(reward[name][p] for p in t.params)] for name, t in TERMS.items()]
    at = np.cumsum([0, *(len(run) for run in runs)]).astype(np.int64)
    return np.array([v for run in runs for v in run], dtype=np.float64), at
