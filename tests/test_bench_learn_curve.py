"""bench learn's learning curve: its panels, the trailing mean over per-iteration figures (evals.figures), the picture."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evals.figures import CURVE_SMOOTHING, trailing_mean
from platform.evaluate import main
from platform.learning.curves import CURVE_KEYS, SPEED_PANELS, curve_panels, plot_curve, speed_figure


def test_trailing_mean_is_the_mean_of_each_value_and_the_ones_before_it() -> None:
    # window 2: 1, (1+2)/2, (2+3)/2, ...; window 3 at the start averages what there is: 1, 1.5, 2, 3, 4
    np.testing.assert_allclose(trailing_mean(np.array([1.0, 2, 3, 4, 5]), 2), [1.0, 1.5, 2.5, 3.5, 4.5])
    np.testing.assert_allclose(trailing_mean(np.array([1.0, 2, 3, 4, 5]), 3), [1.0, 1.5, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(trailing_mean(np.array([4.0]), CURVE_SMOOTHING), [4.0])


def _rows(skill_trials: bool) -> list[dict]:
    rows = []
    for it in range(120):
        row = {"iteration": it, "frames": 6144 * (it + 1), "reward": 0.3 + 0.001 * it, "reward/r_j": 0.2,
               "reward/r_v": 0.4, "episode_length": 100.0}
        for skill in ("locomotion", "kick", "jump"):
            row.update({f"{skill}/episode_return": 50.0, f"{skill}/reward/r_j": 0.2, f"{skill}/episode_length": 90.0})
        if it % 40 == 0:
            row.update({"eval/fall_rate": 0.0, "eval/joint_rmse_rad": 0.1})
            if skill_trials:
                row.update({"skills/kick_success_rate": it / 120, "skills/kick_fall_rate": 0.1,
                            "skills/jump_success_rate": 1.0, "skills/jump_fall_rate": 0.0})
        rows.append(row)
    return rows


def test_a_run_with_skill_trials_gets_their_success_and_fall_rate_panels(tmp_path: Path) -> None:
    without = curve_panels(_rows(skill_trials=False))
    assert [title for title, _ in without[: len(CURVE_KEYS)]] == list(CURVE_KEYS)
    assert len(without) == len(CURVE_KEYS) + 3  # multi-skill: return, r_j and length per skill
    with_trials = dict(curve_panels(_rows(skill_trials=True)))
    assert with_trials["from stand: success rate (skills_every)"] == [
        ("skills/jump_success_rate", "jump"), ("skills/kick_success_rate", "kick")]
    assert with_trials["from stand: fall rate (skills_every)"] == [
        ("skills/jump_fall_rate", "jump"), ("skills/kick_fall_rate", "kick")]

    heights = {}
    for trials in (False, True):
        run = tmp_path / f"run_{trials}"
        run.mkdir()
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _rows(trials)))
        with Image.open(plot_curve(run)) as image:
            heights[trials] = image.size[1]
        assert not list(run.glob("*.tmp"))  # written whole, then renamed
    assert heights[True] > 1.25 * heights[False]  # a fourth row of panels


def test_evaluate_curve_draws_a_runs_curve_at_any_time(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _rows(True)[:50]))
    main(["curve", str(tmp_path)])
    assert capsys.readouterr().out.strip() == str(tmp_path / "learning_curve.png")
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="no metrics.jsonl"):
        main(["curve", str(tmp_path / "nothing")])


def test_the_speed_figure_draws_each_recipe_in_its_colour_and_each_run_against_wall_minutes(tmp_path: Path) -> None:
    groups = {}
    for label, seeds in (("old", (0, 1)), ("new", (0,))):
        groups[label] = []
        for seed in seeds:
            run = tmp_path / f"{label}_s{seed}"
            run.mkdir()
            rows = [dict(r, wall_s=30.0 * (r["iteration"] + 1) * (2 if label == "old" else 1)) for r in _rows(True)]
            (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
            groups[label].append(run)
    fig = speed_figure(groups)
    kick = fig.axes[0]
    assert kick.get_title() == SPEED_PANELS[0][1]
    lines = [line for line in kick.get_lines() if line.get_label().startswith(("old", "new"))]
    assert [line.get_label() for line in lines] == ["old: old_s0", "old: old_s1", "new: new_s0"]
    assert lines[0].get_color() == lines[1].get_color() != lines[2].get_color()  # a colour per recipe
    assert lines[0].get_linestyle() != lines[1].get_linestyle()  # a line style per run
    np.testing.assert_allclose(lines[2].get_xdata(), [0.5, 20.5, 40.5])  # wall_s / 60 at iterations 0, 40, 80
    np.testing.assert_allclose(lines[2].get_ydata(), [0.0, 40 / 120, 80 / 120])
    assert [line.get_ydata()[0] for line in kick.get_lines() if line.get_label().startswith("required")] == [0.9]
    by_frames = [line for line in speed_figure(groups, "frames").axes[0].get_lines() if line.get_label() == "new: new_s0"]
    np.testing.assert_allclose(by_frames[0].get_xdata(), [0.006144, 0.251904, 0.497664])  # million frames
    with pytest.raises(SystemExit) as refused:
        main(["speed", "--runs", "new", str(tmp_path / "missing"), "--out", str(tmp_path / "x.png")])
    assert refused.value.code != 0 and not (tmp_path / "x.png").exists()
    assert main(["speed", "--runs", "old", *map(str, groups["old"]), "--runs", "new", str(groups["new"][0]),
                 "--out", str(tmp_path / "speed.png")]) == 0
    assert (tmp_path / "speed.png").is_file()
