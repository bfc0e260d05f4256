"""The motion library: build with no data, graph file, load, cache reuse, the build command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from platform.motion import library
from platform.motion.clip import load
from platform.motion.gaits import STATE_NAMES

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("lib") / "default"
    return out, library.build_library(out, None, progress=False)


def test_default_build_has_every_state_and_transition(built) -> None:
    out, report = built
    assert report["states"] == 9 and report["transitions"] == 72  # 9 * 8 ordered pairs
    assert report["transitions_from_data"] == 0 and report["states_from_data"] == 0
    assert report["skills"] == ["jump", "kick"]
    jump = report["solver"]["jump"]
    assert jump["status"] == "Solve_Succeeded" and jump["dynamics_residual"] < 1e-4
    for name, file in report["clips"].items():
        assert (out / file).is_file(), name
    graph = json.loads((out / "graph.json").read_text())
    assert set(graph["states"]) == set(STATE_NAMES)
    assert graph["clips"][graph["transitions"]["stand->fast-left"]]["source"] == "synthetic"


def test_load_library_groups_clips_by_skill(built) -> None:
    out, report = built
    lib = library.load_library(out)
    by_skill = lib.clips_by_skill()
    assert len(by_skill["locomotion"]) == 81  # 9 states + 72 transitions
    assert lib.transitions[("slow", "fast")] == "slow->fast"
    assert lib.clips[lib.states["fast"]].loop and not lib.clips["slow->fast"].loop
    for skill, name in lib.skills.items():
        assert lib.clips[name].skill == skill
    assert not lib.from_data("stand")


def test_malformed_library_names_file_and_field(tmp_path: Path, built) -> None:
    with pytest.raises(library.LibraryError, match="graph.json"):
        library.load_library(tmp_path)
    (tmp_path / "graph.json").write_text(json.dumps({"states": {"stand": "stand"}, "transitions": {}, "skills": {}, "clips": {}}))
    with pytest.raises(library.LibraryError, match="states entry 'stand'"):
        library.load_library(tmp_path)
    keep = tmp_path / "not_a_library"
    keep.mkdir()
    (keep / "thesis.txt").write_text("precious")
    with pytest.raises(library.LibraryError, match="not a motion library"):
        library.build_library(keep, None, progress=False)
    assert (keep / "thesis.txt").read_text() == "precious"


def test_ensure_default_library_builds_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = library.ensure_default_library(tmp_path, None, progress=False)
    stamp = (first / "graph.json").stat().st_mtime_ns
    calls = []
    monkeypatch.setattr(library, "build_library", lambda *a, **k: calls.append(a))
    assert library.ensure_default_library(tmp_path, None, progress=False) == first
    assert calls == [] and (first / "graph.json").stat().st_mtime_ns == stamp
    # a changed input (trunk height) is a different library
    cfg = library.motion_config(None)
    cfg.gaits.trunk_height_m = 0.27
    assert library.library_key(cfg) != library.library_key(None)


def test_build_command_prints_the_report_last(tmp_path: Path) -> None:
    out = tmp_path / "lib"
    run = subprocess.run(
        [sys.executable, "-m", "platform.motion", "build", "--out", str(out), "--quiet"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["states"] == 9 and report["transitions"] == 72
    assert load(out / report["clips"]["fast-right"]).loop


def test_build_with_capture_reports_what_came_from_data(tmp_path: Path, mocap_dir: Path) -> None:
    report = library.build_library(tmp_path / "mocap", None, mocap_dir=mocap_dir, progress=False)
    assert report["states"] == 9 and report["transitions"] == 72  # the generator fills the rest
    assert report["states_from_data"] >= 5 and report["transitions_from_data"] >= 5
    assert report["states_from_data"] + len(report["filled_from_generator"]["states"]) == 9
    lib = library.load_library(tmp_path / "mocap")
    for name in report["from_data"]["states"]:
        assert lib.from_data(name) and lib.clips[name].source == "mocap" and lib.clips[name].loop
    for name in report["filled_from_generator"]["states"]:
        assert lib.clips[name].source == "synthetic"


@pytest.mark.parametrize("option", ["default", "mocap"])
def test_motion_config_group_composes(option: str) -> None:
    from hydra import compose, initialize_config_dir

    overrides = [f"motion={option}"] + (["motion.mocap_dir=../shared/mocap"] if option == "mocap" else [])
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    motion = library.motion_config(cfg)
    assert motion.name == option and motion.jump.distance_m == 0.45 and motion.kick.pitch_deg == 40.0
    if option == "mocap":
        assert "segmentation" in motion and "retarget" in motion
    assert len(library.library_key(cfg)) == 16


def test_cache_build_keeps_a_library_that_appeared_meanwhile(tmp_path: Path) -> None:
    # two training processes (a Hydra multirun) may build the same cached library at once
    out = tmp_path / "lib"
    library.build_library(out, None, progress=False)
    stamp = (out / "graph.json").stat().st_mtime_ns
    library.build_library(out, None, progress=False, replace=False)
    assert (out / "graph.json").stat().st_mtime_ns == stamp
    assert [p.name for p in tmp_path.iterdir()] == ["lib"]  # no temp folder left behind


def test_where_the_library_lies_is_not_part_of_its_key() -> None:
    cfg = library.motion_config(None)
    cfg.cache_dir = "/elsewhere"
    cfg.library = None
    assert library.library_key(cfg) == library.library_key(None)
