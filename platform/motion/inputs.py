"""Reading the motion inputs a user names (keypoint files, clips, graph.json, config YAML) with one
error kind per format: a file that is missing, a folder, unreadable or not text raises that format's
error (a ValueError) naming the file, what is wrong and what is expected, never a bare OSError.

The standard library only, so that the controller runtime's library reader (folder.py) can use it; config
YAML files are read by platform/motion/config_files.py.
"""

from __future__ import annotations

import os
from pathlib import Path


def read_bytes(path: str | os.PathLike, what: str, error: type[ValueError], expected: str) -> bytes:
    """The bytes of file ``path``; ``error("<what> <path>: <problem>; expected <expected>")`` where it is
    missing, a folder, unreadable or otherwise not a readable file."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        problem = "not found"
    except IsADirectoryError:
        problem = "is a folder, not a file"
    except PermissionError:
        problem = "cannot be read (permission denied)"
    except OSError as exc:
        problem = f"cannot be read ({exc.strerror or exc})"
    raise error(f"{what} {path}: {problem}; expected {expected}")


def decode_text(data: bytes, path: str | os.PathLike, what: str, error: type[ValueError], expected: str) -> str:
    """``data`` decoded as UTF-8; ``error`` naming the file, line and byte where it is not text."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(
            f"{what} {path}: line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            f"expected {expected}"
        ) from None


def read_text(path: str | os.PathLike, what: str, error: type[ValueError], expected: str) -> str:
    """The UTF-8 text of file ``path``; errors as :func:`read_bytes` and :func:`decode_text`."""
    return decode_text(read_bytes(path, what, error, expected), path, what, error, expected)
