"""The predictability model's musts (paper section 5.5) on small synthetic references.

- a purely periodic reference: error below 0.05 at nearly every step;
- an abrupt, unforeseeable switch (stand, then a gait the dataset only ever starts from
  nowhere): error above 0.30 at the switch;
plus the windowing rule, the config errors and the cache.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from evals.predictability import (
    MODEL_VERSION,
    PredictabilityConfig,
    ReferenceSequence,
    cache_key,
    load_or_fit,
    per_step_error,
    window_indices,
)
from platform.tensor_files import RefusedFile
from tests.conftest import CallOnLoad

RNG = np.random.default_rng(7)
PHASE_SHIFT = RNG.uniform(0, 2 * np.pi, 19)
OFFSET = RNG.normal(0, 0.3, 19)


def gait(num_frames: int, period: int, amplitude: float, bias: float, start: int = 0) -> np.ndarray:
    """(T, 19) a sine-like periodic x_ref: every feature a sine of the gait phase."""
    phase = 2 * np.pi * (np.arange(start, start + num_frames) / period)
    return OFFSET + bias + amplitude * np.sin(phase[:, None] + PHASE_SHIFT[None, :])


def stand(num_frames: int) -> np.ndarray:
    return np.repeat(OFFSET[None, :], num_frames, axis=0)


DATASET = [
    ReferenceSequence("stand", stand(20), loop=True),
    ReferenceSequence("slow", gait(60, 60, 0.4, 0.2), loop=True),
    ReferenceSequence("fast", gait(40, 40, 0.8, 0.5), loop=True),
]
CFG = PredictabilityConfig(hidden=128, depth=2, lr=3e-3, max_epochs=40, patience=10, max_seconds=20)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory):
    return load_or_fit(DATASET, CFG, tmp_path_factory.mktemp("pred_cache"), progress=False)


def test_window_indices_rule() -> None:
    given, future = window_indices(5, 2, 3, loop=False)
    np.testing.assert_array_equal(given[0], [0, 0])  # before the start: the first frame held
    np.testing.assert_array_equal(future[3], [4, 4, 4])  # past the end: the last frame held
    given, future = window_indices(5, 2, 3, loop=True)
    np.testing.assert_array_equal(given[0], [4, 0])  # a loop wraps
    np.testing.assert_array_equal(future[3], [4, 0, 1])


def test_periodic_reference_is_highly_predictable(fitted) -> None:
    model, summary = fitted
    assert summary["val_rmse"] < 0.05
    errors = per_step_error(model, gait(400, 40, 0.8, 0.5, start=13), loop=True)
    assert np.mean(errors < 0.05) >= 0.95, np.quantile(errors, [0.5, 0.9, 1.0])


def test_abrupt_switch_is_hardly_predictable(fitted) -> None:
    model, _ = fitted
    x_ref = np.concatenate([stand(200), gait(200, 40, 0.8, 0.5)])
    errors = per_step_error(model, x_ref)
    # Step 199 gives two stand frames; its future 200..229 is the fast gait, never seen after stand.
    assert errors[199] > 0.30
    assert np.all(errors[20:160] < 0.05)  # steady stand, far from the switch
    assert np.median(errors[240:360]) < 0.05  # steady gait after it


def test_cache_reuses_the_fit(fitted) -> None:
    model, summary = fitted
    again, summary2 = load_or_fit(DATASET, CFG, Path(summary["path"]).parent)
    assert summary2["cached"] and summary2["val_rmse"] == summary["val_rmse"]
    x = gait(50, 40, 0.8, 0.5)
    np.testing.assert_allclose(per_step_error(again, x), per_step_error(model, x), rtol=1e-6)


def test_a_cache_file_carrying_a_pickled_call_is_refused_and_the_call_never_runs(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    cached = tmp_path / "cache" / f"{cache_key(DATASET, CFG)}.pt"  # where load_or_fit looks for this fit
    cached.parent.mkdir()
    torch.save({"version": MODEL_VERSION, "cfg": CallOnLoad(marker), "state_dict": {}, "fit": {}}, cached)
    with pytest.raises(RefusedFile, match=f"^predictability model {cached} carries exec, which this file may not hold"):
        load_or_fit(DATASET, CFG, cached.parent, progress=False)
    assert not marker.exists()


def test_config_errors_name_the_key() -> None:
    with pytest.raises(KeyError, match="hiden"):
        PredictabilityConfig.from_mapping({"hiden": 3})
    with pytest.raises(ValueError, match="edges"):
        PredictabilityConfig.from_mapping({"edges": [0.0, 0.3, 0.2], "bin_names": ["a", "b"]})
    with pytest.raises(ValueError, match="n_in"):
        PredictabilityConfig(n_in=0)
