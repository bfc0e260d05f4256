"""platform/layouts.py: the layouts' arithmetic, and that every reader follows a changed layout.

The end-to-end test runs the env twice in fresh interpreters, once with the layouts as shipped and once with
every field order reversed (robot state, x_ref, privileged state, the measurement, the kernels' columns and
constants, the reward terms), and compares each output field by name: the numbers must be the same, only their places move.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from platform import layouts
from platform.layouts import Field, Layout

REPO = Path(__file__).resolve().parents[1]


def test_offsets_slices_and_dims_follow_the_fields() -> None:
    lay = Layout("demo", [Field("a", 2), Field("b", 3), Field("c", 1)])
    assert lay.dim == 6 and list(lay) == ["a", "b", "c"]
    assert lay["b"] == slice(2, 5) and lay.offset("c") == 5
    assert lay.spans() == {"a": (0, 2), "b": (2, 3), "c": (5, 1)}
    packed = lay.pack({"c": np.array([9.0]), "a": np.array([[1.0, 2.0]]), "b": np.array([[3.0, 4.0, 5.0]])})
    assert packed.tolist() == [[1.0, 2.0, 3.0, 4.0, 5.0, 9.0]]


def test_a_wrong_field_is_named() -> None:
    with pytest.raises(KeyError, match="no field 'x'.*'a', 'b'"):
        Layout("demo", [Field("a", 1), Field("b", 1)])["x"]
    with pytest.raises(ValueError, match="repeated"):
        Layout("demo", [Field("a", 1), Field("a", 2)])
    with pytest.raises(KeyError, match=r"no array for fields \['b'\]"):
        Layout("demo", [Field("a", 1), Field("b", 1)]).pack({"a": np.zeros(1)})


def test_the_shipped_layouts() -> None:
    assert (layouts.ROBOT_STATE.dim, layouts.X_REF.dim, layouts.PRIVILEGED.dim) == (30, 19, 10)
    assert layouts.observation(32).dim == 638  # the paper's 30 + 19 x 32
    assert layouts.MOTION_FRAME.dim == 19 and layouts.STATE_COLUMNS.dim == 54 and layouts.KERNEL_PARAMS.dim == 7
    assert layouts.MEASUREMENT.dim == 58 and layouts.TARGET.dim == 19 + 12
    assert list(layouts.TARGET)[: len(layouts.X_REF)] == list(layouts.X_REF)


# what the child interpreter does: optionally reverse every layout, then step the env and print its outputs by name
_CHILD = r"""
import json, sys
import numpy as np
import platform.layouts as L

if sys.argv[1] == "reversed":
    rev = lambda lay: L.Layout(lay.name, list(reversed(lay.fields)))
    L.ROBOT_STATE, L.X_REF, L.PRIVILEGED = rev(L.ROBOT_STATE), rev(L.X_REF), rev(L.PRIVILEGED)
    L.STATE_COLUMNS, L.KERNEL_PARAMS, L.MEASUREMENT = rev(L.STATE_COLUMNS), rev(L.KERNEL_PARAMS), rev(L.MEASUREMENT)
    L.TARGET = L.Layout("target", [*L.X_REF.fields, L.TARGET.field("dqj_hat")])  # x_ref's fields first, reversed
    L.LAYOUTS = (L.ROBOT_STATE, L.X_REF, L.PRIVILEGED, L.MOTION_FRAME, L.MEASUREMENT, L.TARGET, L.STATE_COLUMNS, L.KERNEL_PARAMS)
    import envs.rewards as R  # the reward terms in the reversed order, before the kernels read them
    R.TERMS = dict(reversed(list(R.TERMS.items())))
    R._FUNCTIONS = R.functions()

import torch
import envs.rewards as R
from envs import demo_clips
from envs.config import compose_config
from envs.factory import make_env
from platform import keys

# Table 2's randomization without its sensor noise: the noise draw's columns follow the layout, so a reversed
# layout would give each field other random numbers
noise_off = [f"randomization.noise.{k}=0" for k in ("joint_pos", "joint_vel", "posture", "angular_velocity")]
env = make_env(compose_config(["env.threads=1", "randomization=paper", *noise_off]), demo_clips.demo_clips(), num_envs=3, seed=0)
td = env.reset()
gen = torch.Generator().manual_seed(0)
out = {}
for step in range(6):
    td.set(keys.ACTION, 0.3 * torch.randn((3, 12), generator=gen))
    step_td, td = env.step_and_maybe_reset(td)
    nxt = step_td["next"]
    obs = nxt[keys.OBSERVATION].numpy()
    obs_layout = L.observation((obs.shape[1] - L.ROBOT_STATE.dim) // L.X_REF.dim)
    rec = {f"obs.{name}": obs[:, obs_layout[name]].tolist() for name in L.ROBOT_STATE}
    window = obs[:, obs_layout[L.WINDOW]].reshape(3, -1, L.X_REF.dim)
    for name, s in L.X_REF.slices().items():
        rec[f"obs.window.{name}"] = window[:, :, s].tolist()
        rec[f"reference.{name}"] = nxt[keys.REFERENCE][:, s].tolist()
    for name, s in L.PRIVILEGED.slices().items():
        rec[f"privileged.{name}"] = nxt[keys.PRIVILEGED][:, s].tolist()
    rec["reward"] = nxt[keys.REWARD].tolist()
    for name in R.TERMS:
        rec[f"term.{name}"] = nxt[keys.REWARD_TERMS, name].tolist()
    rec["done"] = nxt[keys.DONE].tolist()
    out[step] = rec
print(json.dumps({"terms": list(R.TERMS), "robot_state": list(L.ROBOT_STATE), "out": out}))
"""


def _run_child(order: str, extra_env: dict[str, str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(REPO), **extra_env}
    proc = subprocess.run([sys.executable, "-c", _CHILD, order], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_every_reader_follows_a_reversed_layout() -> None:
    """The kernels of the reversed run execute as Python (NUMBA_DISABLE_JIT: no compile, the same code and
    constants); the compiled cache's own layout check is the next test."""
    shipped, reversed_ = _run_child("shipped", {}), _run_child("reversed", {"NUMBA_DISABLE_JIT": "1"})
    assert reversed_["robot_state"] == list(reversed(shipped["robot_state"]))
    assert reversed_["terms"] == list(reversed(shipped["terms"]))
    for step, rec in shipped["out"].items():
        other = reversed_["out"][step]
        assert set(rec) == set(other)
        for name, value in rec.items():
            np.testing.assert_allclose(np.asarray(other[name]), np.asarray(value), rtol=0, atol=1e-6, err_msg=f"step {step} {name}")


def test_the_compiled_cache_is_dropped_when_the_layouts_change(monkeypatch: pytest.MonkeyPatch) -> None:
    from envs import kernels

    kernels.sorted_in_range(np.arange(3), 3)  # compiled (or loaded) and saved in the cache
    cache = kernels.sorted_in_range._cache
    stamp = Path(cache.cache_path) / "kernels.layouts"
    assert stamp.read_text() == kernels.compiled_in() and kernels.compiled_in().startswith(layouts.fingerprint() + ":")
    index = Path(cache._cache_file._index_path)
    assert index.stat().st_size > 0
    monkeypatch.setattr(kernels, "layouts_fingerprint", lambda: "another layout")
    before = index.read_bytes()
    kernels._check_cache()
    assert stamp.read_text().startswith("another layout:") and index.read_bytes() != before  # the index was emptied
    monkeypatch.undo()
    kernels._check_cache()  # back to the shipped layouts (emptied again: the next run recompiles once)
    assert stamp.read_text() == kernels.compiled_in()


def test_the_design_document_carries_the_generated_tables() -> None:
    """docs/design.md's layout tables are platform.layouts' own (`python -m platform.layouts --update docs/design.md`)."""
    text = (REPO / "docs" / "design.md").read_text()
    assert layouts.with_tables(text) == text, "run: python -m platform.layouts --update docs/design.md"
