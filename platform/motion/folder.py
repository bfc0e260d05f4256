"""The motion library's folder (graph.json + clip .npz files, platform/motion/library.py builds it): reading it.

Numpy and the clip format only (no configuration library), so that the controller runtime
(platform/deploy) loads a library with the same code as training.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from platform.motion import clip as clip_format
from platform.motion.clip import Clip
from platform.motion.inputs import read_text

GRAPH_FILE = "graph.json"
GRAPH_VERSION = 1


class LibraryError(ValueError):
    """A missing or malformed library: the message names the folder or file and the field."""


def transition_key(a: str, b: str) -> str:
    """The graph's name of the transition A -> B: 'A->B'."""
    return f"{a}->{b}"


@dataclasses.dataclass(frozen=True)
class MotionLibrary:
    """A loaded library. ``clips`` maps clip name -> Clip; the graph maps states, transitions and
    skills to clip names."""

    root: Path
    graph: dict[str, Any]
    clips: dict[str, Clip]

    @property
    def states(self) -> dict[str, str]:
        """State name -> clip name (looping clips)."""
        return dict(self.graph["states"])

    @property
    def transitions(self) -> dict[tuple[str, str], str]:
        """(from, to) -> clip name."""
        return {tuple(k.split("->")): v for k, v in self.graph["transitions"].items()}  # type: ignore[misc]

    @property
    def skills(self) -> dict[str, str]:
        """Skill name (kick, jump) -> clip name; each runs from stand back to stand."""
        return dict(self.graph["skills"])

    def clips_by_skill(self) -> dict[str, list[str]]:
        """Skill label -> clip names, e.g. {"locomotion": [81 names], "kick": ["kick"], "jump": ["jump"]}."""
        out: dict[str, list[str]] = {}
        for name, clip in self.clips.items():
            out.setdefault(clip.skill, []).append(name)
        return out

    def from_data(self, name: str) -> bool:
        """Whether clip ``name`` came from motion capture."""
        return bool(self.graph["clips"][name]["from_data"])


# --- loading ----------------------------------------------------------------------------------------


def _read_graph(root: Path) -> dict[str, Any]:
    path = root / GRAPH_FILE
    if not root.is_dir():
        what = "is a file" if root.exists() else "not found"
        raise LibraryError(f"library {root}: {what}; expected a library folder (build one with `python -m platform.motion build --out {root}`)")
    if not path.exists():
        raise LibraryError(f"library {root}: no {GRAPH_FILE} (build one with `python -m platform.motion build --out {root}`)")
    text = read_text(path, "library", LibraryError, f"the library's {GRAPH_FILE} (a JSON object)")
    try:
        graph = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LibraryError(f"library {path}: not valid JSON ({exc})") from None
    if not isinstance(graph, dict):
        raise LibraryError(f"library {path}: holds a JSON {type(graph).__name__}; expected an object with states, transitions, skills, clips")
    for field in ("states", "transitions", "skills", "clips"):
        if not isinstance(graph.get(field), dict):
            raise LibraryError(f"library {path}: field '{field}' missing or not an object")
    return graph


def load_library(path: Path) -> MotionLibrary:
    """Read graph.json and every clip it names; a missing or malformed file raises LibraryError/ClipError."""
    root = Path(path)
    graph = _read_graph(root)
    clips: dict[str, Clip] = {}
    for name, entry in graph["clips"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
            raise LibraryError(f"library {root / GRAPH_FILE}: clip '{name}' has no field 'file' (the clip's path in the folder)")
        for flag in ("from_data", "loop"):
            if flag in entry and not isinstance(entry[flag], bool):
                raise LibraryError(f"library {root / GRAPH_FILE}: clip '{name}' field '{flag}' is {entry[flag]!r}; allowed: true, false")
        clip = clip_format.load(root / entry["file"])
        clips[name] = dataclasses.replace(clip, name=name, skill=entry.get("skill", clip.skill))
    for field in ("states", "transitions", "skills"):
        for key, name in graph[field].items():
            if name not in clips:
                raise LibraryError(f"library {root / GRAPH_FILE}: {field} entry '{key}' names clip '{name}', which is not in 'clips'")
    return MotionLibrary(root=root, graph=graph, clips=clips)
