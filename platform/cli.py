"""What the command-line entry points share: bad input reported as one line, not a traceback.

``bad_input_as_one_line`` turns the project's bad-input errors (a config value, a path, a clip, a checkpoint) into
``<prog>: error: <message>`` on one line of stderr and exit status 1; ``hydra_entry`` does the same for a ``@hydra.main``
command, whose config errors (an unknown key, a value of the wrong type, an option no config group has, an
override Hydra cannot parse) Hydra itself raises before the task function runs. ``PLATFORM_TRACEBACK=1`` lets
the error through with its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any, NoReturn

HINT = "(PLATFORM_TRACEBACK=1 shows the traceback)"


class ConfigError(ValueError):
    """A config value that is unknown or impossible (any group: env, learning, evaluation); the message names
    the key and what is allowed."""


def config_errors() -> tuple[type[BaseException], ...]:
    """The exception types of a bad config: Hydra's (composition, overrides, a missing option) and OmegaConf's."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return HydraException, OmegaConfBaseException


def _omegaconf_line(err: BaseException) -> str:
    """An OmegaConf error as ``<key>: <what is wrong>[; allowed keys: ...]`` (its report has the key on a line of its own)."""
    key = getattr(err, "full_key", None)
    first = str(err).splitlines()[0] if str(err) else type(err).__name__
    if type(err).__name__ in ("ConfigAttributeError", "ConfigKeyError") and key:
        parent = getattr(err, "parent_node", None)
        allowed = [str(k) for k in parent.keys() if k != "hydra"] if parent is not None and hasattr(parent, "keys") else []
        return f"{key}: unknown key" + (f"; allowed keys: {', '.join(allowed)}" if allowed else "")
    return f"{key}: {first}" if key else first


def one_line(err: BaseException) -> str:
    """``err``'s message on one line: Hydra's and OmegaConf's reports of several lines reduced to the key (or the
    override), what is wrong and what is allowed; any other message's lines joined."""
    from hydra.errors import MissingConfigException, OverrideParseException
    from omegaconf.errors import OmegaConfBaseException

    cause = err.__cause__
    if isinstance(err, OverrideParseException):
        return f"override {err.override!r} does not parse: {str(err).splitlines()[0]} (Hydra's override grammar)"
    if isinstance(err, MissingConfigException):
        first = str(err).splitlines()[0]
        return first + (f"; available: {', '.join(err.options)}" if err.options else "")
    if isinstance(err, OmegaConfBaseException):
        return _omegaconf_line(err)
    if isinstance(cause, OmegaConfBaseException) and type(err).__name__ == "ConfigCompositionException":
        return _omegaconf_line(cause)
    lines = [line.strip() for line in str(err).splitlines() if line.strip() and not line.startswith("See https://")]
    return "; ".join(lines) or type(err).__name__


@contextlib.contextmanager
def bad_input_as_one_line(prog: str, errors: tuple[type[BaseException], ...]) -> Iterator[None]:
    """Within the block, an error of the ``errors`` kinds (the project raises them for bad input, each naming
    what is wrong) exits with status 1 and ``<prog>: error: <message>`` on one line of stderr;
    ``PLATFORM_TRACEBACK=1`` lets it through with its traceback."""
    try:
        yield
    except errors as exc:
        if os.environ.get("PLATFORM_TRACEBACK"):
            raise
        sys.exit(f"{prog}: error: {one_line(exc)} {HINT}")


def hydra_entry(prog: str, main: Callable[[], Any], errors: tuple[type[BaseException], ...]) -> Any:
    """Run a ``@hydra.main`` function ``main`` with bad input (``errors`` and :func:`config_errors`) as one line.

    Hydra reports an error with its traceback unless HYDRA_FULL_ERROR is set, when it raises it: it is set here
    (for this call only), so that a composition error reaches :func:`bad_input_as_one_line`. The task function
    catches its own (``errors``) with :func:`bad_input_as_one_line` too: the job's error would otherwise be
    announced by Hydra on a line of its own first."""
    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        with bad_input_as_one_line(prog, (*errors, *config_errors())):
            return main()
    finally:
        if before is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = before


class OneLineArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose usage errors (a missing argument, an unknown option, a bad value) are one line,
    ``<prog>: error: <message>; see --help``, exit status 2, as every other bad input of the command lines."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see --help\n")
