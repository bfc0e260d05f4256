"""The motion library: a folder of clips (.npz, :func:`platform.motion.clip.save`) plus graph.json.

graph.json names the animation state machine's graph and where every clip lies::

    {"version": 1, "fps": 100,
     "states": {"stand": "stand", ...},                    # state -> clip name (looping)
     "transitions": {"stand->slow": "stand->slow", ...},   # "A->B" -> clip name
     "skills": {"kick": "kick", "jump": "jump"},           # skill -> clip name (from and to stand)
     "clips": {"stand": {"file": "states/stand.npz", "skill": "locomotion", "source": "synthetic",
                         "from_data": false, "loop": true, "frames": 100}, ...},
     "report": {...}}                                      # the coverage report of the build

The default library needs no data: the nine states and 72 transitions come from the procedural
gait generator (:mod:`platform.motion.gaits`), the kick from the sketch (:mod:`platform.motion.kick`),
the jump from trajectory optimization (:mod:`platform.motion.jump`). With ``mocap_dir`` the states
and transitions the capture contains come from it (retargeting and segmentation,
:mod:`platform.motion.retarget` / :mod:`platform.motion.segmentation`) and the rest from the generator.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from platform.motion import clip as clip_format
from platform.motion import gaits
from platform.motion.clip import Clip
from platform.motion.folder import GRAPH_FILE, GRAPH_VERSION, LibraryError, MotionLibrary, load_library, transition_key  # noqa: F401 (re-exported: the library API)
from platform.files import umask
from platform.paths import REPO as REPO_ROOT

log = logging.getLogger(__name__)

DEFAULT_CONFIG = REPO_ROOT / "conf" / "motion" / "default.yaml"
SKILL_NAMES: tuple[str, ...] = ("kick", "jump")
#: source files whose change invalidates a cached library (the "code version" of the cache key)
_CODE_FILES = ("gaits.py", "kick.py", "jump.py", "library.py", "clip.py", "kinematics.py", "retarget.py", "segmentation.py")


#: motion config keys that say where a library lies or whether to use one, not what it holds
_NOT_INPUTS = ("cache_dir", "library", "built_library", "demo")


# --- configuration -------------------------------------------------------------------------------


def motion_config(cfg: Mapping[str, Any] | None) -> DictConfig:
    """The motion section: the packaged default if None, ``cfg.motion`` of a root config, or ``cfg`` itself."""
    if cfg is None:
        return OmegaConf.load(DEFAULT_CONFIG)  # type: ignore[return-value]
    if not isinstance(cfg, DictConfig):
        cfg = OmegaConf.create(dict(cfg))
    if "motion" in cfg:
        cfg = cfg.motion
    if "gaits" not in cfg:
        raise LibraryError("motion config: missing section 'gaits' (see conf/motion/default.yaml)")
    return cfg  # type: ignore[return-value]


def _resolve_dir(path: str | os.PathLike | None, default: Path) -> Path:
    """A configured folder; relative paths are taken from the repository root."""
    if path is None:
        return default
    path = Path(path)
    return path if path.is_absolute() else REPO_ROOT / path


# --- building ------------------------------------------------------------------------------------


def _clip_file(kind: str, name: str) -> str:
    return f"{kind}/{name.replace('->', '__to__')}.npz"


def _build_skills(cfg: DictConfig, progress: bool, reports: dict[str, Any]) -> dict[str, Clip]:
    """The kick sketch and the optimized jump (whichever the config has a section for); the
    solver's report lands in ``reports``."""
    skills: dict[str, Clip] = {}
    if "kick" in cfg:
        from platform.motion import kick

        skills["kick"] = kick.sketch_kick(cfg.kick, gaits.gait_settings(cfg.gaits, float(cfg.fps)))
    if "jump" in cfg:
        from platform.motion import jump

        cache = _resolve_dir(cfg.jump.get("cache_dir"), _resolve_dir(cfg.get("cache_dir"), REPO_ROOT / ".cache/motion") / "jump")
        if progress:
            print("jump: trajectory optimization (cached after the first solve) ...", flush=True)
        settings = gaits.gait_settings(cfg.gaits, float(cfg.fps))
        result = jump.jump_clip(
            cfg.jump, cache, gaits.nominal_feet(settings), settings.states["stand"].trunk_height_m, float(cfg.fps)
        )
        skills["jump"] = result.clip
        reports["jump"] = result.report
    return skills


def _locomotion(
    cfg: DictConfig, mocap_dir: Path | None, progress: bool
) -> tuple[dict[str, Clip], dict[tuple[str, str], Clip], set[str]]:
    """States and transitions: from the capture where it has them, the rest from the gait generator.
    Returns the states, the transitions and the names of the clips that came from data."""
    states, transitions = gaits.generate(cfg.gaits, fps=float(cfg.fps), progress=progress)
    from_data: set[str] = set()
    if mocap_dir is not None:
        data_states, data_transitions = segment_capture(Path(mocap_dir), cfg, progress)
        for name, clip in data_states.items():
            states[name] = dataclasses.replace(clip, name=name, skill="locomotion")
            from_data.add(name)
        for (a, b), clip in data_transitions.items():
            transitions[(a, b)] = dataclasses.replace(clip, name=transition_key(a, b), skill="locomotion", loop=False)
            from_data.add(transition_key(a, b))
    return states, transitions, from_data


def capture_files(mocap_dir: Path) -> list[Path]:
    """The ``*_joint_pos.txt`` captures in folder ``mocap_dir``, sorted; LibraryError naming the folder where
    it is missing, a file, or holds none."""
    mocap_dir = Path(mocap_dir)
    if not mocap_dir.is_dir():
        what = "is a file" if mocap_dir.exists() else "not found"
        raise LibraryError(f"mocap_dir {mocap_dir}: {what}; expected a folder of *_joint_pos.txt dog captures")
    files = sorted(mocap_dir.glob("*_joint_pos.txt"))
    if not files:
        raise LibraryError(f"mocap_dir {mocap_dir}: no *_joint_pos.txt capture files; expected a folder of dog captures (../shared/mocap/README.md)")
    return files


def segment_capture(mocap_dir: Path, cfg: DictConfig, progress: bool) -> tuple[dict[str, Clip], dict[tuple[str, str], Clip]]:
    """Retarget every ``*_joint_pos.txt`` capture in ``mocap_dir`` and cut it into states and transitions
    (M1's retarget + segment_library; their settings from ``cfg.retarget`` / ``cfg.segmentation``
    or conf/motion/retarget.yaml)."""
    from platform.motion import retarget, segmentation

    files = capture_files(mocap_dir)
    section = lambda name: cfg[name] if name in cfg else retarget.load_section(name)  # noqa: E731
    rcfg = retarget.config_from_mapping(retarget.RetargetConfig, OmegaConf.to_container(OmegaConf.create(section("retarget"))), "retarget")
    if progress:
        from tqdm import tqdm

        files = tqdm(files, desc="retargeting captures", leave=False)
    clips = [retarget.retarget_file(f, rcfg).clip for f in files]
    result = segmentation.segment_library(clips, section("segmentation"))
    return dict(result.states), dict(result.transitions)


def _graph(states: dict[str, Clip], transitions: dict[tuple[str, str], Clip], skills: dict[str, Clip], from_data: set[str], fps: float) -> dict[str, Any]:
    entries: dict[str, Any] = {}

    def add(kind: str, clip: Clip) -> str:
        entries[clip.name] = {
            "file": _clip_file(kind, clip.name),
            "skill": clip.skill,
            "source": clip.source,
            "from_data": clip.name in from_data,
            "loop": clip.loop,
            "frames": clip.num_frames,
        }
        return clip.name

    return {
        "version": GRAPH_VERSION,
        "fps": fps,
        "states": {n: add("states", c) for n, c in states.items()},
        "transitions": {transition_key(a, b): add("transitions", c) for (a, b), c in transitions.items()},
        "skills": {n: add("skills", c) for n, c in skills.items()},
        "clips": entries,
    }


def coverage_report(graph: dict[str, Any]) -> dict[str, Any]:
    """What the library holds and where it came from (the `build` command's last line)."""
    clips = graph["clips"]
    data_states = sorted(n for n in graph["states"].values() if clips[n]["from_data"])
    data_transitions = sorted(k for k, n in graph["transitions"].items() if clips[n]["from_data"])
    return {
        "states": len(graph["states"]),
        "transitions": len(graph["transitions"]),
        "states_from_data": len(data_states),
        "transitions_from_data": len(data_transitions),
        "from_data": {"states": data_states, "transitions": data_transitions},
        "filled_from_generator": {
            "states": sorted(n for n in graph["states"] if n not in data_states),
            "transitions": len(graph["transitions"]) - len(data_transitions),
        },
        "skills": sorted(graph["skills"]),
        "solver": graph.get("solver", {}),
        "clips": {name: entry["file"] for name, entry in clips.items()},
    }


def _write_folder(out: Path, clips: dict[str, Clip], graph: dict[str, Any], replace: bool = True) -> None:
    """Write the library whole: into a sibling temp folder, then swap it in place of ``out``.

    replace=False (a cache): if another process has put a library at ``out`` meanwhile, keep
    that one and drop ours (renaming onto an existing folder fails atomically)."""
    if out.exists() and not out.is_dir():
        raise LibraryError(f"library {out}: is a file; expected a folder to write the library into")
    if out.exists() and any(out.iterdir()) and not (out / GRAPH_FILE).is_file():
        raise LibraryError(f"library {out}: the folder exists and is not a motion library (no {GRAPH_FILE}); refusing to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp"))
    try:
        for name, clip in clips.items():
            clip_format.save(clip, tmp / graph["clips"][name]["file"])
        (tmp / GRAPH_FILE).write_text(json.dumps(graph, indent=1) + "\n")
        os.chmod(tmp, 0o777 & ~umask())  # a plain folder's permissions, not mkdtemp's 0o700
        if out.exists() and replace:
            shutil.rmtree(out)
        try:
            os.replace(tmp, out)
        except OSError:
            if replace or not (out / GRAPH_FILE).is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)  # a concurrent build won: use it
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def build_library(
    out: Path, cfg: Mapping[str, Any] | None = None, mocap_dir: Path | None = None, progress: bool = True, replace: bool = True
) -> dict[str, Any]:
    """Build the library into folder ``out`` and return its coverage report (see :func:`coverage_report`).

    cfg: the motion config (or a root config with a ``motion`` section); None = conf/motion/default.yaml.
    mocap_dir: a folder of dog captures (../shared/mocap format); None = cfg.mocap_dir, or no data.
    replace: replace an existing library at ``out`` (False: keep it if one appears meanwhile).
    """
    cfg = motion_config(cfg)
    if mocap_dir is None and cfg.get("mocap_dir"):
        mocap_dir = _resolve_dir(cfg.mocap_dir, REPO_ROOT)
    if mocap_dir is not None:
        capture_files(mocap_dir)  # a wrong folder is named before the generators run
    states, transitions, from_data = _locomotion(cfg, mocap_dir, progress)
    solver_reports: dict[str, Any] = {}
    skills = _build_skills(cfg, progress, solver_reports)
    graph = _graph(states, transitions, skills, from_data, float(cfg.fps))
    graph["solver"] = solver_reports
    graph["report"] = {k: v for k, v in coverage_report(graph).items() if k != "clips"}
    clips = {c.name: c for group in (states, transitions, skills) for c in group.values()}
    _write_folder(Path(out), clips, graph, replace)
    return coverage_report(graph)


# --- loading and caching -------------------------------------------------------------------------


def _mocap_fingerprint(mocap_dir: Path | None) -> list[list[Any]]:
    if mocap_dir is None:
        return []
    return [[p.name, p.stat().st_size, int(p.stat().st_mtime)] for p in sorted(Path(mocap_dir).glob("*.txt"))]


def library_key(cfg: Mapping[str, Any] | None) -> str:
    """Hash of the inputs of a build: the motion config, the code of the motion generators and the
    capture files (names, sizes, times) when the config names a mocap_dir."""
    cfg = motion_config(cfg)
    plain = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k not in _NOT_INPUTS}  # type: ignore[union-attr]
    mocap = _resolve_dir(cfg.mocap_dir, REPO_ROOT) if cfg.get("mocap_dir") else None
    digest = hashlib.sha256(json.dumps([plain, _mocap_fingerprint(mocap)], sort_keys=True, default=str).encode())
    here = Path(__file__).parent
    for name in _CODE_FILES:
        if (here / name).is_file():
            digest.update((here / name).read_bytes())
    return digest.hexdigest()[:16]


def ensure_default_library(cache_dir: Path, cfg: Mapping[str, Any] | None = None, progress: bool = True) -> Path:
    """Path of a built library for ``cfg`` under ``cache_dir``: built once, reused while its inputs
    (config, generator code, capture files) are unchanged. cfg as in :func:`build_library`."""
    cfg = motion_config(cfg)
    root = Path(cache_dir) / f"library-{library_key(cfg)}"
    if not (root / GRAPH_FILE).is_file():
        build_library(root, cfg, progress=progress, replace=False)
    return root


def run_library(cfg: Mapping[str, Any] | None, progress: bool = True) -> Path:
    """The library a run trains on and is evaluated on: ``motion.library`` when given; else
    ``motion.built_library``, the cached library the run was started on (the trainer pins it in the
    run's config.yaml, so a resume or an evaluation after the generator code changed reads the same
    clips), while it still exists; else the default library for the config, built once.
    """
    motion = motion_config(cfg)
    if motion.get("library", None):
        return Path(str(motion.library))
    pinned = motion.get("built_library", None)
    if pinned:
        if (Path(str(pinned)) / GRAPH_FILE).is_file():
            return Path(str(pinned))
        log.warning("motion.built_library %s no longer exists: building the library from the run's motion config", pinned)
    cache = _resolve_dir(motion.get("cache_dir", None), REPO_ROOT / ".cache" / "motion")
    return ensure_default_library(cache, motion, progress=progress)
