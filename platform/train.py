"""`python -m platform.train [+exp=NAME] [overrides]`: train one policy (Hydra entry point).

A few lines on purpose: everything happens in platform.learning.trainer.train(cfg), which tests
call directly. Bad input (a config key or value, a run folder in use, a resume that cannot apply an override)
and a diverged training print one line and exit 1 (platform.cli; PLATFORM_TRACEBACK=1 shows the traceback).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering of evaluation videos (before mujoco loads)

from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import hydra  # noqa: E402
from hydra.experimental.callback import Callback  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from envs.config import ConfigError as EnvConfigError  # noqa: E402
from platform.cli import bad_input_as_one_line, hydra_entry  # noqa: E402
from platform.files import DiskFull  # noqa: E402
from platform.learning.checkpoint import CheckpointError  # noqa: E402
from platform.learning.config import ConfigError  # noqa: E402
from platform.learning.logging import RunFileError  # noqa: E402
from platform.learning.run_lock import RunFolderInUse  # noqa: E402
from platform.learning.trainer import TrainingDiverged, plan_training, train  # noqa: E402
from platform.motion.folder import LibraryError  # noqa: E402
from platform.paths import CONFIG_DIR as CONF  # noqa: E402

PROG = "python -m platform.train"
ERRORS = (ConfigError, EnvConfigError, CheckpointError, RunFileError, RunFolderInUse, TrainingDiverged, LibraryError, DiskFull)


class CheckBeforeRun(Callback):
    """A Hydra callback (conf/config.yaml ``hydra.callbacks``): the training's checks (plan_training) on the job's
    config before Hydra makes the run folder and writes its own files there (.hydra/, the log), so that a refused
    training leaves no folder behind and an existing run's .hydra/ is not rewritten by a refused command. Hydra
    turns a callback's Exception into a warning: bad input exits here (SystemExit), as one line."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        task = OmegaConf.masked_copy(config, [k for k in config if k != "hydra"])
        run_dir = Path(task.resume) if task.get("resume") else Path(config.hydra.run.dir)
        with bad_input_as_one_line(PROG, ERRORS):
            plan_training(task, run_dir, list(config.hydra.overrides.task))


@hydra.main(version_base=None, config_path=str(CONF), config_name="config")
def main(cfg: DictConfig) -> None:
    with bad_input_as_one_line(PROG, ERRORS):
        train(cfg)


if __name__ == "__main__":
    hydra_entry(PROG, main, ERRORS)
