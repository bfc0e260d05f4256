"""The `platform` package shadows the standard module; it must re-export it faithfully."""

import subprocess
import sys

import pytest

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


@pytest.mark.parametrize("argv", [["platform.export"], ["platform.motion", "synth"], ["platform.play", "--no-such-option"]])
def test_a_usage_error_is_one_line(argv: list[str]) -> None:
    """argparse's usage errors (a missing argument, an unknown option) print one line naming them, exit 2."""
    done = subprocess.run([sys.executable, "-m", *argv], cwd=REPO, capture_output=True, text=True, timeout=120)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"python -m {' '.join(argv[:2]) if argv[0] == 'platform.motion' else argv[0]}: error: ")
