"""platform.files.written_whole: a file appears whole, with a plain file's permissions, or not at all."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from platform.files import umask, written_whole


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_a_written_file_gets_a_plain_files_permissions_and_no_temp_file_stays(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        assert umask() == 0o022
        target = tmp_path / "new" / "folder" / "report.md"  # the folder is made
        with written_whole(target, ".md.tmp") as tmp:
            assert tmp.parent == target.parent and tmp.name.endswith(".md.tmp") and not target.exists()
            tmp.write_text("# report\n")
        assert target.read_text() == "# report\n"
        assert _mode(target) == 0o644  # as open() would give it, not mkstemp's 0o600
        os.umask(0o077)
        with written_whole(target) as tmp:
            tmp.write_text("private\n")
        assert _mode(target) == 0o600
    finally:
        os.umask(old)
    assert sorted(p.name for p in target.parent.iterdir()) == ["report.md"]


def test_a_failed_write_leaves_the_old_file_as_it_was(tmp_path: Path) -> None:
    target = tmp_path / "clip.npz"
    target.write_bytes(b"the old clip")
    with pytest.raises(RuntimeError, match="disk full"):
        with written_whole(target, ".npz.tmp") as tmp:
            tmp.write_bytes(b"half a cl")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"the old clip"
    assert [p.name for p in tmp_path.iterdir()] == ["clip.npz"]
