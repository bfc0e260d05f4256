"""Every config group composes, every exp/ preset validates, and bad overrides name the key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from envs.config import ConfigError as EnvConfigError
from platform.learning.config import ConfigError
from platform.learning.trainer import validate_config

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
EXPS = sorted(p.stem for p in (CONF / "exp").glob("*.yaml"))


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose("config", overrides=overrides)


def test_the_presets_the_issue_names_exist() -> None:
    assert {"multi_skill", "locomotion", "kick", "jump", "horizon_sweep"} <= set(EXPS)


@pytest.mark.parametrize("exp", EXPS)
def test_every_exp_composes_and_validates(exp: str) -> None:
    cfg = _compose([f"+exp={exp}"])
    typed = validate_config(cfg)
    assert typed["model"].hidden_size == 64 and typed["model"].num_layers == 2  # paper 5.1
    assert sum(typed["trainer"].skill_weights.values()) > 0


@pytest.mark.parametrize("group,choice", [("model", "mlp"), ("logger", "csv"), ("logger", "none"), ("randomization", "none")])
def test_every_group_choice_composes(group: str, choice: str) -> None:
    validate_config(_compose([f"{group}={choice}"]))


def test_horizon_sweep_runs_six_horizons_on_joblib() -> None:
    text = (CONF / "exp" / "horizon_sweep.yaml").read_text()
    assert "reference.horizon: 1,2,4,8,16,32" in text and "override /hydra/launcher: joblib" in text


def test_an_unknown_key_is_refused_by_name() -> None:
    with pytest.raises(ConfigCompositionException, match="totl_frames"):
        _compose(["trainer.totl_frames=5"])
    with pytest.raises(ConfigError, match="totl_frames"):
        validate_config(_compose(["+trainer.totl_frames=5"]))
    with pytest.raises(ConfigError, match="hiden_size"):
        validate_config(_compose(["+model.hiden_size=5"]))


@pytest.mark.parametrize(
    "override,key",
    [
        ("reference.horizon=0", "horizon"),
        ("env.num_envs=-1", "num_envs"),
        ("trainer.rollout_steps=0", "trainer.rollout_steps"),
        ("algo.lr_schedule=cosine", "algo.lr_schedule"),
        ("model.std_final=2.0", "model.std_final"),
        ("model.encoder=-1", "model.encoder"),
        ("trainer.failure_sampling=-1", "trainer.failure_sampling"),
        ("trainer.failure_sampling_decay=1.0", "trainer.failure_sampling_decay"),
        ("trainer.skill_lead_in_s=-1", "trainer.skill_lead_in_s"),
    ],
)
def test_an_impossible_value_names_the_key(override: str, key: str) -> None:
    with pytest.raises((ConfigError, EnvConfigError), match=key.replace(".", r"\.")):
        validate_config(_compose([override]))


def test_the_command_line_reports_the_bad_key() -> None:
    out = subprocess.run([sys.executable, "-m", "platform.train", "env.num_envs=-1", "logger=none"],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert "num_envs" in out.stderr
