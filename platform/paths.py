"""Where the project's own files lie, defined once: the repository root, the Hydra configs, the Go1 model.

Every module that reads one of them imports the name from here (no module walks ``__file__``'s parents itself).
"""

from __future__ import annotations

from pathlib import Path

#: the repository root (this file is platform/paths.py)
REPO = Path(__file__).resolve().parents[1]
#: the Hydra config tree (conf/config.yaml and its groups)
CONFIG_DIR = REPO / "conf"
#: the project's Go1 model (envs/go1/go1.xml; robot.mjcf names another)
GO1_MJCF = REPO / "envs" / "go1" / "go1.xml"
