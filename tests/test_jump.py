"""The optimized forward jump: displacement, flight, dynamics residual, limits, cache reuse."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from platform import go1
from platform.motion import gaits, jump
from platform.motion.clip import derive
from platform.motion.library import DEFAULT_CONFIG

CFG = OmegaConf.load(DEFAULT_CONFIG)
SETTINGS = gaits.gait_settings(CFG.gaits)
STAND_FEET = gaits.nominal_feet(SETTINGS)


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("jump_cache")


@pytest.fixture(scope="module")
def solved(cache: Path) -> jump.JumpResult:
    return jump.jump_clip(CFG.jump, cache, STAND_FEET, 0.28)


def test_jump_goes_045_m_with_a_flight_phase(solved: jump.JumpResult) -> None:
    r = solved.report
    assert not solved.cached and r["success"] and r["status"] == "Solve_Succeeded"
    assert r["iterations"] > 0
    assert r["dynamics_residual"] < 1e-4  # max trapezoidal defect on the solution
    # independent: RK4 at 8 substeps per frame with the optimized forces stays within 2 mm of it
    assert r["rk4_rollout_drift_m"] < 2e-3
    clip = solved.clip
    assert clip.base_pos[-1, 0] - clip.base_pos[0, 0] == pytest.approx(0.45, abs=0.01)
    contact = derive(clip).foot_contact
    airborne = ~contact.any(axis=1)
    # a flight phase: frames in which no foot touches (sphere bottom >= 1 cm up), 0.25 s = 25 frames
    assert airborne.sum() >= 20
    assert contact[0].all() and contact[-1].all()
    assert (derive(clip).foot_pos[..., 2] - go1.FOOT_RADIUS).min() > -1e-6  # never below the ground
    assert clip.skill == "jump" and clip.source == "trajopt"


def test_forces_obey_the_contact_model(solved: jump.JumpResult) -> None:
    f, c = solved.forces, solved.contact
    assert np.abs(f[~c]).max() < 1e-9  # no force in flight
    fz = f[..., 2]
    assert fz.min() >= -1e-6 and fz.max() <= 250.0 + 1e-6  # unilateral, limited
    assert np.all(np.abs(f[..., :2]) <= CFG.jump.mu * fz[..., None] + 1e-6)  # friction pyramid
    # the push-off carries more than the weight (12.74 kg * 9.81 = 125 N) at its peak
    assert fz.sum(axis=1).max() > 1.5 * 125.0


def test_push_off_holds_on_the_most_slippery_training_ground(solved: jump.JumpResult) -> None:
    """The horizontal force stays inside the friction cone of the lowest ground friction that
    randomization=paper draws (U(0.4, 1.2)): at mu 0.6 the reference needed 0.41 and the policy's
    jump fell short (0.375 m median) on every ground below 0.5 (platform/learning/README.md)."""
    paper = OmegaConf.load(Path(__file__).resolve().parents[1] / "conf/randomization/paper.yaml")
    f, c = solved.forces, solved.contact
    total = f.sum(axis=1)  # (T, 3) over the four feet
    pushing = total[:, 2] > 1.0
    ratio = np.linalg.norm(total[pushing, :2], axis=-1) / total[pushing, 2]
    assert ratio.max() < min(paper.friction)
    assert np.all(np.linalg.norm(f[..., :2], axis=-1)[c] <= min(paper.friction) * f[..., 2][c] + 1e-6)


def test_jump_starts_and_ends_in_the_stand_pose(solved: jump.JumpResult) -> None:
    stand, _ = gaits.state_clip("stand", SETTINGS)
    clip = solved.clip
    assert np.allclose(clip.joint_pos[0], stand.joint_pos[0], atol=1e-6)
    assert np.allclose(clip.joint_pos[-1], stand.joint_pos[0], atol=1e-6)
    assert clip.base_pos[-1, 2] == pytest.approx(0.28, abs=1e-6)


def test_unchanged_inputs_reuse_the_cache(solved: jump.JumpResult, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_solve(*args: object, **kwargs: object) -> None:
        raise AssertionError("solved again although the inputs did not change")

    monkeypatch.setattr(jump, "solve", no_solve)
    again = jump.jump_clip(CFG.jump, cache, STAND_FEET, 0.28)
    assert again.cached and np.array_equal(again.clip.joint_pos, solved.clip.joint_pos)
    # a changed input is another key: it would solve
    longer = OmegaConf.merge(CFG.jump, {"distance_m": 0.5})
    with pytest.raises(AssertionError, match="solved again"):
        jump.jump_clip(longer, cache, STAND_FEET, 0.28)


def test_bad_jump_config_names_the_key() -> None:
    with pytest.raises(ValueError, match="jump: unknown key.*distanc_m"):
        jump.jump_clip({"distanc_m": 0.4}, Path("/nonexistent"), STAND_FEET, 0.28)
