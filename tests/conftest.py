"""Shared test setup: headless rendering, offline W&B, and where the shared data lies."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")

import pytest  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from envs.config import compose_config  # noqa: E402
from platform.learning.config import typed_group  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GO1_SHARED_DIR", REPO.parent / "shared"))
MOCAP_DIR = SHARED / "mocap"


def config_group(group: str, *overrides: str, **changes: object) -> object:
    """A learning config group as the code reads it: conf/'s defaults (with Hydra ``overrides``, e.g. "model=mlp"),
    then ``changes`` to its keys, typed and checked: ``config_group("model", encoder=5)``."""
    cfg = compose_config(list(overrides))
    return typed_group(OmegaConf.merge(cfg, {group: changes}), group)


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"motion capture not found at {MOCAP_DIR} (set GO1_SHARED_DIR)")
    return MOCAP_DIR


#: a tiny multi-skill run (tests/test_train_loop.py's TINY budget: 2 iterations of 4 envs x 8 steps)
TINY_RUN = ["env.num_envs=4", "env.threads=1", "trainer.rollout_steps=8", "trainer.total_frames=64",
            "trainer.checkpoint_every=1", "trainer.progress_bar=false", "algo.epochs=1", "algo.minibatches=2",
            "+exp=multi_skill", "logger=none", "trainer.max_minutes=null"]


@pytest.fixture(scope="session")
def tiny_export(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """(policy folder, the export's summary) of a tiny multi-skill run trained here in seconds and exported
    by platform.export.export_policy (its check: 2000 steps of 2 envs)."""
    from hydra import compose, initialize_config_dir

    from platform.export import export_policy
    from platform.learning.trainer import train

    root = tmp_path_factory.mktemp("tiny_policy")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=TINY_RUN)
    run_dir = train(cfg, run_dir=root / "run")
    summary = export_policy(run_dir, root / "policy", steps=2000, num_envs=2, progress=False)
    return root / "policy", summary


@pytest.fixture(scope="session")
def tiny_policy_dir(tiny_export: tuple[Path, dict]) -> Path:
    """An exported policy folder (policy.onnx, policy.json, library/) of a tiny multi-skill run."""
    return tiny_export[0]


class CallOnLoad:
    """Pickles as a call (``exec``) that creates the file ``marker``: what a file that runs code when it is
    unpickled in full would do, harmlessly. A loader that reads files as data refuses it; the marker tells."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return exec, (f"open({str(self.marker)!r}, 'w').close()",)
