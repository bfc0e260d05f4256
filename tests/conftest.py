"""Shared test setup: headless rendering, offline W&B, and where the shared data lies."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GO1_SHARED_DIR", REPO.parent / "shared"))
MOCAP_DIR = SHARED / "mocap"


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"motion capture not found at {MOCAP_DIR} (set GO1_SHARED_DIR)")
    return MOCAP_DIR
