"""The floors of docs/design.md hold: import-linter's contracts (.importlinter) are kept.

Layers (a module imports from its own floor and those below), the controller runtime without the training
stack, and no circle between the modules of a package."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO


def test_the_import_contracts_are_kept() -> None:
    # `python -c` puts the repository first on sys.path, so `platform` is the project's package, not the stdlib module
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout
