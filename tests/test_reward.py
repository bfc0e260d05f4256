"""The reward of eq. (1)-(6): the row functions of envs/rewards.py checked with hand-worked numbers and against the
numpy oracle (tests/oracle/rewards.py) on random batches (no simulator)."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from envs import rewards
from envs.config import ConfigError, TaskConfig, compose_config, parse
from tests.oracle.imitation import ReferenceTarget, RobotMeasurement
from platform import go1
from tests.oracle import rewards as oracle

B = 3
REPO = Path(__file__).resolve().parents[1]


def _paper_reward() -> dict[str, dict[str, float]]:
    """task.reward as conf/task/imitation.yaml gives it (the paper's eq. 1-6)."""
    return parse(compose_config().task, TaskConfig, "task").reward


def compute_reward(m: RobotMeasurement, ref: ReferenceTarget, reward: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """envs/rewards.py's eq. (1) over the batch: the total (B,) and each term (B,)."""
    return rewards.compute_reward(m.rows(), ref.rows(), *rewards.pack(reward))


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
    assert list(terms) == ["r_v", "r_h", "r_b", "r_tau", "r_j"] == list(rewards.TERMS)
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
    cfg = copy.deepcopy(_paper_reward())
    for name in cfg:
        cfg[name]["weight"] = 1.0 if name == "r_v" else 0.0
    cfg["r_v"]["scale"] = 2.0
    total, terms = compute_reward(_with_errors(ref), ref, cfg)
    # only r_v counts, with scale 2: exp(-2 * 0.01) = 0.980199
    np.testing.assert_allclose(total, 0.9801987, atol=1e-6)
    np.testing.assert_allclose(terms["r_v"], total)


@pytest.mark.parametrize("name", sorted(rewards.TERMS))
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
    lo, hi = compute_reward(big, ref, cfg)[1][name], compute_reward(small, ref, cfg)[1][name]
    assert np.all((0 <= lo) & (lo < hi) & (hi <= 1))


def _random_batch(rng: np.random.Generator, b: int) -> tuple[RobotMeasurement, ReferenceTarget]:
    ref = ReferenceTarget(rng.normal(0.0, 0.5, (b, 19)), rng.normal(0.0, 2.0, (b, 12)))
    m = RobotMeasurement(
        q_j=ref.x_ref[:, 7:] + rng.normal(0.0, 0.2, (b, 12)), dq_j=ref.dq_j_hat + rng.normal(0.0, 1.0, (b, 12)),
        omega=rng.normal(0.0, 1.0, (b, 3)), r_g=ref.x_ref[:, 3:6] + rng.normal(0.0, 0.1, (b, 3)),
        height=ref.x_ref[:, 6] + rng.normal(0.0, 0.05, b), v=ref.x_ref[:, :3] + rng.normal(0.0, 0.3, (b, 3)),
        lin_vel_trunk=rng.normal(0.0, 1.0, (b, 3)), tau=rng.normal(0.0, 10.0, (b, 12)), dtau=rng.normal(0.0, 2.0, (b, 12)),
        foot_contact=rng.random((b, 4)) < 0.5, trunk_contact=np.zeros(b, dtype=bool),
    )  # fmt: skip
    return m, ref


def test_the_row_functions_equal_the_numpy_oracle_on_random_batches() -> None:
    rng = np.random.default_rng(0)
    cfg = copy.deepcopy(_paper_reward())
    for trial in range(5):
        m, ref = _random_batch(rng, 64)
        if trial:  # other weights and parameters: each read from its own place
            for entry in cfg.values():
                for key in entry:
                    entry[key] = float(rng.uniform(0.0, 1.0 if key in ("mix", "weight") else 20.0))
        total, terms = compute_reward(m, ref, cfg)
        want_total, want_terms = oracle.compute_reward(m, ref, cfg)
        assert list(terms) == list(want_terms)
        for name in terms:
            np.testing.assert_allclose(terms[name], want_terms[name], rtol=1e-12, atol=1e-15, err_msg=name)
        np.testing.assert_allclose(total, want_total, rtol=1e-12, atol=1e-15)


def test_an_env_that_is_not_kept_gets_zero() -> None:
    m, ref = _random_batch(np.random.default_rng(1), 4)
    keep = np.array([True, False, True, False])
    total, terms = rewards.compute_reward(m.rows(), ref.rows(), *rewards.pack(_paper_reward()), keep)
    assert np.all(total[~keep] == 0) and np.all(total[keep] > 0)
    assert all(np.all(v[~keep] == 0) for v in terms.values())


@pytest.mark.parametrize("change, message", [
    (lambda r: r.pop("r_h"), "task.reward.r_h has no value"),
    (lambda r: r.__setitem__("r_x", {"weight": 1.0}), "task.reward.r_x: unknown reward term; terms: r_v, r_h, r_b, r_tau, r_j"),
    (lambda r: r["r_v"].pop("scale"), "task.reward.r_v.scale has no value; keys of r_v: weight, scale"),
    (lambda r: r["r_v"].__setitem__("gain", 1.0), "task.reward.r_v.gain: unknown key; allowed keys: weight, scale"),
    (lambda r: r["r_tau"].__setitem__("mix", 1.5), r"task.reward.r_tau.mix must be in \[0, 1.0\], got 1.5"),
    (lambda r: r["r_j"].__setitem__("weight", -1.0), "task.reward.r_j.weight must be >= 0 and finite, got -1.0"),
])  # fmt: skip
def test_a_wrong_reward_config_is_named(change, message: str) -> None:  # noqa: ANN001
    cfg = copy.deepcopy(_paper_reward())
    change(cfg)
    with pytest.raises(ConfigError, match=message):
        rewards.pack(cfg)


# the recipe of envs/README.md ("A reward term"), applied as written: one function in envs/rewards.py, one line in
# conf/task/imitation.yaml
RECIPE_TERM = '''
@term("scale")
def r_w(m, ref, p):
    """exp(-scale (omega_x^2 + omega_y^2)): the trunk's roll and pitch rate (rad/s)."""
    return np.exp(-p[0] * squared_norm(m, _OM, 2, 1.0))

'''
RECIPE_YAML = "  r_w: {weight: 0.1, scale: 0.5}\n"

_RECIPE_CHILD = r"""
import json
import numpy as np
import torch
from envs import demo_clips, rewards
from envs.config import compose_config
from envs.factory import make_env
from platform import keys
from platform.layouts import ROBOT_STATE

cfg = compose_config(["env.threads=1", "randomization=none"])
env = make_env(cfg, demo_clips.demo_clips(), num_envs=4, seed=0)
td = env.reset()
gen = torch.Generator().manual_seed(0)
out = []
for _ in range(5):
    td.set(keys.ACTION, 0.5 * torch.randn((4, 12), generator=gen))
    step_td, td = env.step_and_maybe_reset(td)
    nxt = step_td["next"]
    obs = nxt[keys.OBSERVATION]
    out.append({"omega": obs[:, ROBOT_STATE["omega"]].tolist(), "reward": nxt[keys.REWARD][:, 0].tolist(),
                "terms": {name: nxt[keys.REWARD_TERMS, name][:, 0].tolist() for name in rewards.TERMS}})
print(json.dumps({"terms": list(rewards.TERMS), "reward_cfg": {k: dict(v) for k, v in cfg.task.reward.items()}, "steps": out}))
"""


def test_the_recipe_adds_a_term_in_two_files(tmp_path: Path) -> None:
    copy_root = tmp_path / "project"
    for part in ("envs", "platform", "conf"):
        shutil.copytree(REPO / part, copy_root / part, ignore=shutil.ignore_patterns("__pycache__"))
    module = copy_root / "envs" / "rewards.py"
    text = module.read_text()
    marker = "# --- eq. (1): the weighted sum"
    assert marker in text
    module.write_text(text.replace(marker, RECIPE_TERM.lstrip("\n") + "\n" + marker))
    task = copy_root / "conf" / "task" / "imitation.yaml"
    lines = task.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith("  r_j:")) + 1
    task.write_text("".join([*lines[:at], RECIPE_YAML, *lines[at:]]))
    # the kernels run as Python here (NUMBA_DISABLE_JIT: no compile of the copy); the compiled composition is the
    # one the other tests of this module run
    env = {**os.environ, "PYTHONPATH": str(copy_root), "NUMBA_DISABLE_JIT": "1"}
    proc = subprocess.run([sys.executable, "-c", _RECIPE_CHILD], cwd=copy_root, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["terms"] == ["r_v", "r_h", "r_b", "r_tau", "r_j", "r_w"]
    weights = {name: got["reward_cfg"][name]["weight"] for name in got["terms"]}
    for step in got["steps"]:
        omega = np.asarray(step["omega"])
        want = np.exp(-0.5 * (omega[:, 0] ** 2 + omega[:, 1] ** 2))
        np.testing.assert_allclose(step["terms"]["r_w"], want, rtol=0, atol=2e-6)
        assert np.ptp(step["terms"]["r_w"]) > 0  # the envs rock differently: the term reads each env's own rate
        total = sum(weights[name] * np.asarray(step["terms"][name]) for name in got["terms"])
        np.testing.assert_allclose(step["reward"], total, rtol=0, atol=2e-6)
