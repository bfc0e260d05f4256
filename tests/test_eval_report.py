"""The report end to end on tiny (one-iteration) policies, and the predictability command.

Plumbing, not performance: two runs of platform.train's real trainer (horizons 1 and 4, one
iteration on the env's demo clips), a small real motion library folder, the real batched env.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from envs.demo_clips import demo_clips
from platform.motion import clip as clip_format

REPO = Path(__file__).resolve().parents[1]
HORIZONS = (1, 4)
BINS = ("highly", "moderately", "hardly")


def write_library(root: Path) -> Path:
    """A motion library folder (graph.json + clips) holding the demo clips, in M2's format."""
    clips = {c.name: c for c in demo_clips()}
    entries = {n: {"file": f"clips/{n}.npz", "skill": c.skill, "source": c.source, "from_data": False} for n, c in clips.items()}
    for name, c in clips.items():
        clip_format.save(c, root / entries[name]["file"])
    states = {n: n for n, c in clips.items() if c.loop}
    graph = {"version": 1, "fps": 100.0, "states": states, "transitions": {}, "skills": {}, "clips": entries}
    (root / "graph.json").write_text(json.dumps(graph))
    return root


def train_tiny(run_dir: Path, horizon: int) -> Path:
    from platform.learning.trainer import train

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                "env.num_envs=2", "env.threads=1", "trainer.total_frames=16", "trainer.rollout_steps=8",
                "trainer.checkpoint_every=1", "trainer.progress_bar=false", f"reference.horizon={horizon}",
                "logger=none",
            ],
        )
    return train(cfg, run_dir=run_dir, clips=list(demo_clips()))


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("eval_report")
    lib = write_library(root / "library")
    scen = root / "scenarios"
    scen.mkdir()
    for name in ("trot", "crouch"):
        (scen / f"{name}.yaml").write_text(f"clip: {lib / 'clips' / (name + '.npz')}\nstudy: true\n")
    runs = [train_tiny(root / f"run_h{h}", h) for h in HORIZONS]
    return {"root": root, "lib": lib, "scen": scen, "runs": runs}


def test_report_end_to_end(setup: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    from platform.evaluate import main

    monkeypatch.setenv("WANDB_MODE", "offline")
    out = setup["root"] / "report"
    runs = ",".join(str(r) for r in setup["runs"])
    main([
        f"runs=[{runs}]", f"out={out}", f"library={setup['lib']}", f"scenario_dir={setup['scen']}",
        "scenarios=[trot,crouch]", "num_envs=2", "seeds=[0,1]", "randomization_preset=paper",
        f"cache_dir={setup['root'] / 'cache'}", "predictability.max_epochs=3", "predictability.hidden=32",
        "fig7_scenario=trot", "fig5_scenario=trot", "fig9_scenario=crouch", "progress=false", "wandb=true",
    ])
    report = json.loads((out / "report.json").read_text())
    assert report["bins"]["names"] == list(BINS) and report["bins"]["edges"] == [0.0, 0.05, 0.3, 0.6]
    assert report["horizons"] == list(HORIZONS)
    for metric in ("velocity", "joint", "posture"):
        for h in HORIZONS:
            assert set(report["rmse"][metric][str(h)]) == set(BINS)
    for h in HORIZONS:
        counts = report["counts"][str(h)]
        assert set(counts) == set(BINS)
        # every counted step falls in a bin or beyond; 2 scenarios x 2 seeds x 2 episodes
        assert report["episodes_per_horizon"][str(h)] == 8 and report["seeds_per_horizon"][str(h)] == 2
        for b in BINS:  # a bin with steps has a finite RMSE, an empty one has none
            assert (report["rmse"]["joint"][str(h)][b] is not None) == (counts[b] > 0)
    assert set(report["fraction_per_bin"]) == set(BINS) | {"beyond"}
    assert sum(report["fraction_per_bin"].values()) == pytest.approx(1.0)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert {"fig7_predictability.png", "fig8_horizon.png", "fig5_gait.png", "fig9_kick.png", "fig6_learning.png"} <= set(pngs)
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(pngs) and "<table>" in page
    assert "fig8_horizon.png" in (out / "report.md").read_text()
    assert list(out.glob("wandb/offline-run-*")), "W&B offline run missing"


def test_predictability_command(setup: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    from platform.evaluate import main

    ref = setup["lib"] / "clips" / "crouch.npz"
    out = setup["root"] / "pred"
    main(["predictability", str(ref), "--library", str(setup["lib"]), "--out", str(out),
          f"cache_dir={setup['root'] / 'cache'}", "predictability.max_epochs=3", "predictability.hidden=32", "progress=false"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    frames = clip_format.load(ref).num_frames
    assert result["steps"] == frames
    assert set(result["fraction_per_bin"]) == set(BINS) | {"beyond"}
    rows = Path(result["error_path"]).read_text().splitlines()
    assert rows[0] == "step,time_s,error,bin" and len(rows) == frames + 1
    errors = np.array([float(r.split(",")[2]) for r in rows[1:]])
    assert result["mean_error"] == pytest.approx(np.nanmean(errors), rel=1e-4)
    assert np.all(np.isnan(errors[-30:])) and result["scored_steps"] == frames - 30  # no full future: unscored


def test_scenario_episodes_outlast_the_training_time_limit(setup: dict[str, Path]) -> None:
    import dataclasses

    from platform.learning.closed_loop import PolicyRun, _long_enough

    run = PolicyRun.load(setup["runs"][0])
    stand = next(c for c in demo_clips() if c.name == "stand")
    frames = 1500  # a 15 s reference, longer than the 10 s training episodes
    long_ref = dataclasses.replace(
        stand, loop=False, base_pos=np.resize(stand.base_pos, (frames, 3)),
        base_quat=np.resize(stand.base_quat, (frames, 4)), joint_pos=np.resize(stand.joint_pos, (frames, 12)),
    )
    assert float(run.loaded.cfg.task.episode_seconds) == 10.0
    assert float(_long_enough(run.loaded, long_ref).cfg.task.episode_seconds) == pytest.approx(16.0)
    assert float(run.loaded.cfg.task.episode_seconds) == 10.0  # the run's own config is not mutated
