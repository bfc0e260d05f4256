"""`python -m platform.train [+exp=NAME] [overrides]`: train one policy (Hydra entry point).

A few lines on purpose: everything happens in platform.learning.trainer.train(cfg), which tests
call directly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering of evaluation videos (before mujoco loads)

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from platform.learning.trainer import train  # noqa: E402


@hydra.main(version_base=None, config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    train(cfg)


if __name__ == "__main__":
    main()
