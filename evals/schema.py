"""Checking a config node against the dataclass that reads it (the evaluation's config groups)."""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping


def checked_node(schema: type, node: Mapping[str, Any] | None, group: str) -> dict[str, Any]:
    """node as a dict; a key that is no field of the dataclass ``schema`` is a KeyError naming the
    group, the key(s) and the allowed ones."""
    node = dict(node or {})
    allowed = {f.name for f in dataclasses.fields(schema)}
    unknown = sorted(set(node) - allowed)
    if unknown:
        raise KeyError(f"{group}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return node
