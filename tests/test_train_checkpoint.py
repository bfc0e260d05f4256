"""Checkpoints are read as data: what the trainer writes loads with weights_only=True and exactly the numpy
types of its RNG state; a checkpoint carrying a pickled call is refused by name, is not skipped over for an
older one, and the call never runs."""

from __future__ import annotations

import pickle
import random
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from platform import tensor_files
from platform.learning.checkpoint import (CHECKPOINT_TYPES, RefusedCheckpoint, list_checkpoints, load_checkpoint,
                                          load_run, set_rng_state)
from platform.learning.config import ADDED_KEYS, complete_stored_config
from platform.learning.trainer import train
from tests.conftest import CallOnLoad
from tests.test_train_loop import TINY

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny run of today's trainer: checkpoints of iterations 1 and 2."""
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=[*TINY, "+exp=locomotion", "logger=none", "trainer.ema_decay=0.9",
                                           "trainer.swa_start=0.25"])
    return train(cfg, run_dir=tmp_path_factory.mktemp("run"))


def test_a_checkpoint_loads_as_data_with_exactly_the_numpy_rng_types(run_dir: Path) -> None:
    path = list_checkpoints(run_dir)[-1]
    # the globals torch would refuse (the uint32 dtype's class shows only when it is built) are allowed ...
    assert set(torch.serialization.get_unsafe_globals_in_checkpoint(path)) <= {
        f"{t.__module__}.{t.__qualname__}" for t in CHECKPOINT_TYPES}
    for left_out in CHECKPOINT_TYPES:  # ... and every allowed type is needed
        with pytest.raises(tensor_files.RefusedFile, match="numpy"):
            tensor_files.load(path, allowed=[t for t in CHECKPOINT_TYPES if t is not left_out])
    state, loaded = load_checkpoint(run_dir)
    assert loaded == path and state["iteration"] == 2 and {"model_ema", "model_swa"} <= set(state)
    np.random.seed(1), random.seed(1), torch.manual_seed(1)
    set_rng_state(state["rng"])  # a resume's RNGs: numpy's key array back as uint32, bit for bit
    saved = state["rng"]["numpy"]
    now = np.random.get_state()
    assert now[0] == saved[0] and now[1].dtype == np.uint32 and np.array_equal(now[1], saved[1]) and now[2:] == saved[2:]
    assert random.getstate() == state["rng"]["python"]
    assert load_run(run_dir).iteration == 2


@pytest.mark.parametrize("write", ["torch.save", "pickle protocol 2", "pickle protocol 4"])
def test_a_checkpoint_carrying_a_pickled_call_is_refused_and_the_call_never_runs(run_dir: Path, tmp_path: Path,
                                                                                 write: str) -> None:
    marker = tmp_path / "ran"
    shared = tmp_path / "shared_run"  # a run folder someone shares: two good checkpoints, the newest tampered with
    (shared / "checkpoints").mkdir(parents=True)
    for path in list_checkpoints(run_dir):
        (shared / "checkpoints" / path.name).write_bytes(path.read_bytes())
    bad = shared / "checkpoints" / "ckpt_000003.pt"
    if write == "torch.save":  # a whole checkpoint, its numpy RNG state replaced by the call
        state, _ = load_checkpoint(run_dir)
        state["rng"]["numpy"] = CallOnLoad(marker)
        torch.save(state, bad)
    else:  # a plain pickle (torch's legacy format): protocol 4 frames it, an opcode the reader refuses first
        bad.write_bytes(pickle.dumps({"model": {}, "rng": CallOnLoad(marker)}, protocol=int(write[-1])))
    refused = "pickle opcode FRAME" if write == "pickle protocol 4" else "exec"
    for load in (lambda: load_checkpoint(shared), lambda: load_run(shared), lambda: load_checkpoint(shared, "3")):
        with pytest.raises(RefusedCheckpoint, match=f"^checkpoint {bad} carries {refused}, which this file may not hold"
                                                    ) as err:
            load()
        assert "\n" not in str(err.value)
    assert not marker.exists()
    # the file does carry a call: unpickled in full, it runs
    torch.load(bad, weights_only=False) if write == "torch.save" else pickle.loads(bad.read_bytes())
    assert marker.exists()


def test_an_earlier_run_whose_config_lacks_the_keys_added_since_loads_and_resumes(run_dir: Path, tmp_path: Path) -> None:
    old = tmp_path / "earlier_run"  # the run as a version before these keys would have stored it
    (old / "checkpoints").mkdir(parents=True)
    OLD_REWARD = {"weights": {"r_v": 0.3, "r_h": 0.1, "r_b": 0.1, "r_tau": 0.2, "r_j": 0.3}, "velocity_scale": 6.0,
                  "height_scale": 80.0, "posture_scale": 80.0, "torque_coef": 0.05, "torque_rate_coef": 0.4,
                  "torque_mix": 0.5, "joint_pos_scale": 2.0, "joint_vel_scale": 2.0, "joint_pos_weight": 0.25,
                  "joint_vel_weight": 0.75}  # fmt: skip
    dropped = {"logger": ("video_every", "skill_videos"), "trainer": ("max_skipped_iterations", "base_drift_from"),
               "randomization": ("joint_damping",), "model": ("precision",)}
    for path in list_checkpoints(run_dir)[:1]:  # iteration 1 of 2: the resume has one to do
        state = tensor_files.load(path, allowed=CHECKPOINT_TYPES)
        for group, keys in dropped.items():
            for key in keys:
                del state["cfg"][group][key]
        state["cfg"]["task"]["reward"] = OLD_REWARD  # the reward's shape before each term held its own keys
        torch.save(state, old / "checkpoints" / path.name)
    cfg = load_run(old).cfg
    assert cfg.task.reward.r_v == {"weight": 0.3, "scale": 6.0} and cfg.task.reward.r_tau.rate_coef == 0.4
    assert cfg.model.precision == "fp32"  # what a run before the key meant (ADDED_KEYS), not the YAML's bf16
    assert cfg.trainer.max_skipped_iterations == 5 and cfg.randomization.joint_damping is None  # the YAML's
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        resumed = train(compose("config", overrides=[f"resume={old}"]))
    assert [p.name for p in list_checkpoints(resumed)] == ["ckpt_000001.pt", "ckpt_000002.pt"]
    # a key the run did store is never changed; a model key added later takes the value the run had before it
    earlier = {"model": {"name": "lstm", "hidden_size": 32}, "trainer": {"skill_weights": {"kick": 1.0}}}
    completed = complete_stored_config(earlier)
    assert completed["model"]["hidden_size"] == 32 and completed["model"]["encoder"] == ADDED_KEYS["model.encoder"] == 0
    assert completed["trainer"]["skill_weights"] == {"kick": 1.0} and earlier == {"model": {"name": "lstm", "hidden_size": 32},
                                                                                   "trainer": {"skill_weights": {"kick": 1.0}}}
