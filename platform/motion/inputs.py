"""Reading the motion inputs a user names (keypoint files, clips, graph.json, config YAML) with one
error kind per format: a file that is missing, a folder, unreadable or not text raises that format's
error (a ValueError) naming the file, what is wrong and what is expected, never a bare OSError.

The standard library only at import (YAML and omegaconf load inside :func:`read_yaml_mapping`), so that
the controller runtime's library reader (folder.py) can use it.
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


def read_yaml_mapping(path: str | os.PathLike, what: str, error: type[ValueError]) -> dict:
    """A YAML file whose top level is a mapping, as a plain dict (interpolations resolved); ``error``
    naming the file where it cannot be read, is not YAML or holds no mapping."""
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    expected = "a YAML file of key: value sections"
    text = read_text(path, what, error, expected)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f"line {where.line + 1}: " if where is not None else ""
        raise error(f"{what} {path}: {at}not valid YAML ({getattr(exc, 'problem', None) or exc}); expected {expected}") from None
    if not isinstance(data, dict):
        raise error(f"{what} {path}: holds {type(data).__name__}, not a mapping; expected {expected}")
    try:
        return OmegaConf.to_container(OmegaConf.create(data), resolve=True)  # type: ignore[return-value]
    except OmegaConfBaseException as exc:
        raise error(f"{what} {path}: {exc}".splitlines()[0]) from None
