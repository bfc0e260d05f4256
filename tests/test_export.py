"""python -m platform.export: the ONNX policy acts as the torch policy did, policy.json says what the
controller needs and refuses a corrupted field, and OnnxPolicy refuses a foreign file, carries the LSTM
state and loads without the training stack. The policy is conftest's tiny_export (a tiny multi-skill run)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import onnx
import pytest

from platform.deploy import spec as policy_format
from platform.deploy.policy import OnnxPolicy
from platform.deploy.spec import PolicyFileError, load_spec, write_spec

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def policy_copy(tiny_policy_dir: Path, tmp_path: Path) -> Path:
    """A copy of the exported folder (without its library) that a test may damage."""
    out = tmp_path / "policy"
    shutil.copytree(tiny_policy_dir, out, ignore=shutil.ignore_patterns(policy_format.LIBRARY_DIR))
    return out


def test_the_onnx_policy_acts_as_the_torch_policy_over_a_rollout_with_resets(tiny_export: tuple[Path, dict]) -> None:
    policy_dir, summary = tiny_export
    assert set(summary) == {"onnx", "bytes", "params", "max_abs_diff", "steps", "resets"}
    assert summary["steps"] >= 2000 and summary["resets"] >= 1
    assert summary["max_abs_diff"] <= 1e-5
    assert summary["onnx"] == str(policy_dir / "policy.onnx")
    assert summary["bytes"] == (policy_dir / "policy.onnx").stat().st_size
    # 638 x 64 projection, two 4 x 64 x (64 + 64) LSTM layers with both biases, 64 x 12 head
    assert summary["params"] == (638 * 64 + 64) + 2 * (4 * 64 * 128 + 2 * 4 * 64) + (64 * 12 + 12)


def test_policy_json_states_the_training_layout(tiny_policy_dir: Path) -> None:
    from platform import go1
    from platform.motion.library import load_library

    spec = load_spec(tiny_policy_dir)
    assert spec.obs_dim == 638 and spec.horizon == spec.pad_to == 32
    assert spec.layout == {"q_j": (0, 12), "dq_j": (12, 12), "omega": (24, 3), "r_g": (27, 3), "reference_window": (30, 608)}
    assert spec.frame_layout == {"v_hat": (0, 3), "rg_hat": (3, 3), "h_hat": (6, 1), "qj_hat": (7, 12)}
    assert spec.field("reference_window") == slice(30, 638)
    assert spec.joint_names == go1.JOINT_NAMES
    np.testing.assert_array_equal(spec.default_pose, go1.STAND_JOINTS)
    np.testing.assert_array_equal(spec.kp, np.full(12, 150.0))  # conf/robot/go1.yaml
    assert (spec.action_mode, spec.action_scale) == ("residual", 0.05)  # conf/exp/multi_skill.yaml
    assert (spec.control_hz, spec.physics_hz, spec.lstm_layers, spec.lstm_hidden) == (100.0, 400.0, 2, 64)
    assert spec.skills == ("locomotion", "kick", "jump") and "stand" in spec.states and "fast-left" in spec.states
    assert spec.training["weights"] in ("swa", "ema", "live") and spec.training["iteration"] == 2
    assert spec.training["config"]["task"]["action_mode"] == "residual"
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert spec.training["commit"] == head  # the run's run_info.json: the commit it was started from
    lib = load_library(spec.library_dir)  # the library the run trained on, clips deflated
    assert set(spec.states) <= set(lib.states) and set(lib.skills) == {"kick", "jump"}
    with zipfile.ZipFile(spec.library_dir / lib.graph["clips"]["stand"]["file"]) as npz:
        assert {info.compress_type for info in npz.infolist()} == {zipfile.ZIP_DEFLATED}


def test_policy_json_round_trips(tiny_policy_dir: Path, tmp_path: Path) -> None:
    spec = load_spec(tiny_policy_dir)
    write_spec(tmp_path, spec)
    again = load_spec(tmp_path)
    assert again.to_json() == spec.to_json() and again.root == tmp_path
    assert json.loads((tmp_path / "policy.json").read_text())["layout_fingerprint"] == policy_format.layout_fingerprint(spec)


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d["layout"].update(q_j=[0, 13]), "'layout'"),  # q_j overlaps dq_j
    (lambda d: d["kp"].pop(), "'kp' must be a list of 12 numbers"),
    (lambda d: d.update(joint_names=d["joint_names"][:11]), "'joint_names' must name 12 joints"),
    (lambda d: d.update(format="something-else"), "'format'"),
    (lambda d: d.update(version=2), "'version'"),
    (lambda d: d["layout"].pop("omega"), "'layout' must hold exactly"),
    (lambda d: d.update(obs_dim=640), "'layout'"),
    (lambda d: d.update(action_mode="delta"), "'action_mode'"),
    (lambda d: d["kd"].__setitem__(3, float("nan")), "'kd' has a non-finite value"),
    (lambda d: d.update(action_scale=0.2), "'layout_fingerprint'"),  # edited after export
])
def test_load_spec_refuses_a_corrupted_field(policy_copy: Path, change, message: str) -> None:  # noqa: ANN001
    path = policy_copy / "policy.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))
    with pytest.raises(PolicyFileError, match=message) as err:
        load_spec(policy_copy)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_load_spec_names_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PolicyFileError, match=r"policy\.json: no such file"):
        load_spec(tmp_path)


def _rewrite_onnx(path: Path, metadata: dict[str, str] | None) -> None:
    model = onnx.load(str(path))
    del model.metadata_props[:]
    if metadata:
        onnx.helper.set_model_props(model, metadata)
    onnx.save(model, str(path))


def test_onnx_policy_refuses_a_file_without_metadata(policy_copy: Path) -> None:
    _rewrite_onnx(policy_copy / "policy.onnx", None)
    with pytest.raises(PolicyFileError, match="metadata 'format' is missing"):
        OnnxPolicy(policy_copy)


def test_onnx_policy_refuses_another_exports_fingerprint(policy_copy: Path) -> None:
    spec = load_spec(policy_copy)
    write_spec(policy_copy, dataclasses.replace(spec, action_scale=2 * spec.action_scale))  # a policy.json of another layout
    with pytest.raises(PolicyFileError, match="metadata 'layout_fingerprint'.*different exports"):
        OnnxPolicy(policy_copy)


def test_onnx_policy_refuses_a_missing_or_foreign_onnx_file(policy_copy: Path) -> None:
    (policy_copy / "policy.onnx").write_bytes(b"not an onnx model")
    with pytest.raises(PolicyFileError, match="not a loadable ONNX model"):
        OnnxPolicy(policy_copy)
    (policy_copy / "policy.onnx").unlink()
    with pytest.raises(PolicyFileError, match=r"policy\.onnx: no such file"):
        OnnxPolicy(policy_copy)


def test_onnx_policy_carries_the_lstm_state_and_reset_zeroes_it(tiny_policy_dir: Path) -> None:
    policy = OnnxPolicy(tiny_policy_dir)
    obs = np.random.default_rng(0).normal(size=policy.spec.obs_dim).astype(np.float32)
    first = policy(obs)
    assert first.shape == (12,) and first.dtype == np.float32
    h, c = policy.state
    assert h.shape == c.shape == (2, 1, 64) and np.abs(h).max() > 0
    second = policy(obs)  # same observation, the state moved on: only the state differs
    assert np.abs(second - first).max() > 1e-6
    policy.reset()
    assert all(not s.any() for s in policy.state)
    np.testing.assert_array_equal(policy(obs), first)
    batch = policy(np.stack([obs] * 3))  # a new batch size starts from zero state
    assert batch.shape == (3, 12) and policy.state[0].shape == (2, 3, 64)
    np.testing.assert_allclose(batch, np.stack([first] * 3), atol=1e-6)
    policy.reset(np.array([False, True, False]))  # per-env episode starts
    nxt = policy(np.stack([obs] * 3))
    np.testing.assert_allclose(nxt[1], first, atol=1e-6)
    np.testing.assert_allclose(nxt[0], second, atol=1e-6)


def test_the_policy_loader_imports_no_training_stack() -> None:
    code = ("import sys, platform.deploy.policy, platform.deploy.spec; "
            "print([m for m in ('torch', 'torchrl', 'tensordict', 'hydra', 'omegaconf') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_export_refuses_bad_input_in_one_line(tiny_policy_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from platform.export import ExportError, export_policy, main

    for run_dir in (tmp_path / "nothing", tmp_path):  # no folder; a folder without checkpoints
        with pytest.raises(SystemExit) as exit_:
            main([str(run_dir), "--out", str(tmp_path / "out")])
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("python -m platform.export: error:") and "\n" not in err and str(run_dir) in err
    corrupt = tmp_path / "corrupt"
    (corrupt / "checkpoints").mkdir(parents=True)
    (corrupt / "checkpoints" / "ckpt_000001.pt").write_bytes(b"truncated")
    with pytest.raises(SystemExit) as exit_:
        main([str(corrupt), "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and "ckpt_000001.pt" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ExportError, match="not a policy folder"):
        export_policy(load_spec(tiny_policy_dir).training["run_dir"], foreign)
    assert (foreign / "notes.txt").read_text() == "mine"


def test_a_policy_folder_carrying_a_pickled_call_is_refused_and_the_call_never_runs(policy_copy: Path, tiny_policy_dir: Path,
                                                                                    tmp_path: Path) -> None:
    """policy.onnx (protobuf), policy.json (JSON) and the library's clips (npz read without pickles) cannot run code:
    a pickled call put in their place is refused by name, and the harmless marker it would create never appears."""
    import pickle  # noqa: PLC0415

    from platform.motion.folder import load_library  # noqa: PLC0415
    from tests.conftest import CallOnLoad  # noqa: PLC0415

    marker = tmp_path / "ran"
    payload = pickle.dumps(CallOnLoad(marker))
    shutil.copytree(tiny_policy_dir / policy_format.LIBRARY_DIR, policy_copy / policy_format.LIBRARY_DIR)
    clip = sorted((policy_copy / policy_format.LIBRARY_DIR).rglob("*.npz"))[0]
    onnx_file, json_file = policy_copy / "policy.onnx", policy_copy / "policy.json"
    saved = {p: p.read_bytes() for p in (onnx_file, json_file, clip)}
    onnx_file.write_bytes(payload)
    with pytest.raises(PolicyFileError, match="not a loadable ONNX model"):
        OnnxPolicy(policy_copy)
    onnx_file.write_bytes(saved[onnx_file])
    json_file.write_bytes(payload)
    with pytest.raises(PolicyFileError, match="policy.json"):
        load_spec(policy_copy)
    json_file.write_bytes(saved[json_file])
    np.savez(clip.with_suffix(".tmp.npz"), loop=np.array([CallOnLoad(marker)], dtype=object))
    clip.with_suffix(".tmp.npz").replace(clip)
    with pytest.raises(ValueError, match=clip.name) as refused:
        load_library(policy_copy / "library")  # what the controller reads its clips with
    assert "pickle" in str(refused.value).lower() or "object" in str(refused.value).lower(), refused.value
    assert not marker.exists()
