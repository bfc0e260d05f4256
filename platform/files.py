"""Files written whole: into a temp file beside the target, then renamed onto it.

A reader (a user's viewer, a second process, the next run) sees either the old file or the new one,
never half of one, and a write that fails leaves the old file as it was. The renamed file gets the
permissions a plain ``open()`` would have given it (0o666 less the umask), not the 0o600 of
``tempfile.mkstemp``, so figures, clips and reports stay readable to the group that shares a run folder.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def umask() -> int:
    """The process's umask, read without changing it where Linux tells it (/proc), else set and restored."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def written_whole(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a fresh temp file's path in ``path``'s folder (the folder made if missing) for the block to write;
    when the block ends without an error, the temp file takes a plain file's permissions and is renamed onto
    ``path``; on an error it is removed and ``path`` is left as it was.

    ``suffix`` ends the temp file's name (e.g. ".png.tmp": writers that pick a format by name see it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


class DiskFull(RuntimeError):
    """A write that found its device full (ENOSPC) or its quota spent (EDQUOT); the message names the file."""


@contextlib.contextmanager
def disk_full_named(path: str | os.PathLike) -> Iterator[None]:
    """Within the block, a write failing for lack of space raises DiskFull naming ``path``; other errors pass."""
    try:
        yield
    except OSError as err:
        if err.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        raise DiskFull(f"{path}: no space left on the device ({errno.errorcode[err.errno]})") from None
