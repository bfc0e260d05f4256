"""What the command-line entry points share: bad input reported as one line, not a traceback."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def bad_input_as_one_line(prog: str, errors: tuple[type[BaseException], ...]) -> Iterator[None]:
    """Within the block, an error of the ``errors`` kinds (the project raises them for bad input: a config value,
    a path, a clip, a checkpoint, each naming what is wrong) exits with ``<prog>: error: <message>``;
    ``PLATFORM_TRACEBACK=1`` lets it through with its traceback."""
    try:
        yield
    except errors as exc:
        if os.environ.get("PLATFORM_TRACEBACK"):
            raise
        sys.exit(f"{prog}: error: {exc}\n(PLATFORM_TRACEBACK=1 shows where it was raised)")
