"""Reading a user's motion config YAML (the retargeting and library settings) as a plain dict, with errors
that name the file (platform/motion/inputs.py's conventions; YAML and omegaconf, which the controller runtime
does without)."""

from __future__ import annotations

import os

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from platform.motion.inputs import read_text


def read_yaml_mapping(path: str | os.PathLike, what: str, error: type[ValueError]) -> dict:
    """A YAML file whose top level is a mapping, as a plain dict (interpolations resolved); ``error``
    naming the file where it cannot be read, is not YAML or holds no mapping."""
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
