"""torch files read as data: ``torch.load(weights_only=True)`` with a named allowlist, never code.

A checkpoint or cache file is a pickle, and a pickle unpickled in full may call any function it names: a
run folder someone shares, or write access to a cache folder, would be enough to run code on the reader's
machine. Read with ``weights_only=True`` a file may hold only tensors, containers, strings and numbers, plus
the types its reader names in ``allowed``; anything else is refused before it is built (``RefusedFile``).
"""

from __future__ import annotations

import os
import pickle
import pickletools
import re
from collections.abc import Sequence
from typing import Any

import torch

# how torch's weights-only unpickler names what it refused: a global (a function or class), a class it
# would build, or a pickle opcode it does not run
_REFUSED = re.compile(r"GLOBAL (\S+)|got <class '([^']+)'>|Unsupported operand (\d+)")


class RefusedFile(ValueError):
    """A file carrying a type outside its reader's allowlist; the message names the file and the type."""


def refused_type(err: pickle.UnpicklingError) -> str | None:
    """What torch's weights-only unpickler refused ("posix.system", "pickle opcode FRAME"), or None where
    the error is no refusal (bytes that are no pickle at all: a corrupt file)."""
    match = _REFUSED.search(str(err))
    if match is None:
        return None
    if match.group(3) is None:
        return match.group(1) or match.group(2)
    op = pickletools.code2op.get(chr(int(match.group(3))))
    return None if op is None else f"pickle opcode {op.name}"


def load(path: str | os.PathLike, *, allowed: Sequence[Any] = ()) -> Any:
    """The object saved in ``path`` (tensors on the CPU), read with ``weights_only=True`` and ``allowed`` (the
    classes and functions beyond torch's defaults that the file's format needs). A file carrying anything
    else raises RefusedFile naming it and the type; other errors (a truncated or corrupt file) pass through."""
    with torch.serialization.safe_globals(list(allowed)):
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as err:
            name = refused_type(err)
            if name is None:
                raise
            raise RefusedFile(f"{path} carries {name}, which this file may not hold: refused unloaded "
                              f"(a file is read as data; loading it in full could run code)") from None
