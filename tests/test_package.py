"""The `platform` package shadows the standard module; it must re-export it faithfully."""

import subprocess
import sys

from tests.conftest import REPO


def test_stdlib_platform_names_still_work():
    import platform

    assert platform.system() in {"Linux", "Darwin", "Windows"}
    assert platform.machine()
    assert platform.python_version().startswith("3.")


def test_torch_and_wandb_import_beside_the_package():
    code = "import platform, torch, wandb; print(platform.system(), torch.__version__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert "Linux" in out.stdout or "Darwin" in out.stdout
    assert "2." in out.stdout
