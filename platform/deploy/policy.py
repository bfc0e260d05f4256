"""The exported policy on onnxruntime: observation in, action out, the LSTM state carried between calls.

``policy.onnx`` (``python -m platform.export``) maps obs (B, obs_dim), h_in and c_in (layers, B, hidden)
to action (B, 12), h_out and c_out: the training actor's Gaussian mean, with its observation normalizer
inside. :class:`OnnxPolicy` checks the file against ``policy.json`` (format, version and layout
fingerprint in the ONNX metadata; input and output names and shapes), then steps it with preallocated
inputs: one session ``run`` per call, on ``threads`` intra-op threads.

This module imports numpy, onnxruntime and platform.deploy.spec only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort

from platform.deploy.spec import FORMAT, VERSION, PolicyFileError, PolicySpec, layout_fingerprint, load_spec

INPUTS = ("obs", "h_in", "c_in")
OUTPUTS = ("action", "h_out", "c_out")
#: ONNX metadata_props keys the exporter writes
META_FORMAT, META_VERSION, META_FINGERPRINT = "format", "version", "layout_fingerprint"
ACTION_DIM = 12


class OnnxPolicy:
    """``policy(obs)`` -> action; ``reset()`` at an episode start.

    Args:
        policy: a policy folder, or its loaded :class:`PolicySpec`.
        threads: onnxruntime intra-op threads (1: the calling thread only).
    """

    def __init__(self, policy: str | Path | PolicySpec, threads: int = 1) -> None:
        self.spec = policy if isinstance(policy, PolicySpec) else load_spec(policy)
        self._session = _session(self.spec.onnx_path, threads)
        check_model(self._session, self.spec)
        self._outputs = list(OUTPUTS)
        self._batch = 0
        self._feed: dict[str, np.ndarray] = {}
        self._resize(1)

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(h, c), each (layers, B, hidden) float32: copies of the state the next call starts from."""
        return self._feed["h_in"].copy(), self._feed["c_in"].copy()

    def reset(self, envs: np.ndarray | None = None) -> None:
        """Zero the LSTM state: of every env (None: an episode start), or where the (B,) bool mask ``envs``
        is set (a batch whose episodes end apart; a mask of another batch size zeroes a state of that size)."""
        if envs is None:
            self._feed["h_in"].fill(0.0)
            self._feed["c_in"].fill(0.0)
            return
        mask = np.asarray(envs, dtype=bool).reshape(-1)
        if mask.shape[0] != self._batch:
            self._resize(mask.shape[0])
            return
        self._feed["h_in"][:, mask] = 0.0
        self._feed["c_in"][:, mask] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """obs (obs_dim,) or (B, obs_dim) -> action (12,) or (B, 12) float32, advancing the state.

        A batch size other than the last call's starts every env from a zero state."""
        single = obs.ndim == 1
        x = obs.reshape(1, -1) if single else obs
        if x.ndim != 2 or x.shape[1] != self.spec.obs_dim:
            raise ValueError(f"obs must be (obs_dim,) or (B, obs_dim) with obs_dim {self.spec.obs_dim}, got {obs.shape}")
        if x.shape[0] != self._batch:
            self._resize(x.shape[0])
        feed = self._feed
        feed["obs"] = x if x.dtype == np.float32 and x.flags.c_contiguous else np.ascontiguousarray(x, dtype=np.float32)
        action, feed["h_in"], feed["c_in"] = self._session.run(self._outputs, feed)
        return action[0] if single else action

    def _resize(self, batch: int) -> None:
        shape = (self.spec.lstm_layers, batch, self.spec.lstm_hidden)
        self._batch = batch
        self._feed = {"obs": np.zeros((batch, self.spec.obs_dim), np.float32),
                      "h_in": np.zeros(shape, np.float32), "c_in": np.zeros(shape, np.float32)}


def _session(path: Path, threads: int) -> ort.InferenceSession:
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such file (the policy folder lacks its ONNX model)")
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3  # errors only: a foreign file's complaint comes back as our one line
    try:
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own InvalidProtobuf, InvalidGraph, Fail, ...
        raise PolicyFileError(f"{path}: not a loadable ONNX model ({type(err).__name__}: {str(err).splitlines()[0]})") from err


def check_model(session: ort.InferenceSession, spec: PolicySpec) -> None:
    """Raise PolicyFileError unless the session's model is this spec's export: metadata (format, version,
    layout fingerprint) and the inputs/outputs' names, element type and shapes."""
    path = spec.onnx_path
    meta = session.get_modelmeta().custom_metadata_map
    expected = {META_FORMAT: FORMAT, META_VERSION: str(VERSION), META_FINGERPRINT: layout_fingerprint(spec)}
    for key, value in expected.items():
        if key not in meta:
            raise PolicyFileError(f"{path}: metadata '{key}' is missing: not a policy written by python -m platform.export")
        if meta[key] != value:
            raise PolicyFileError(f"{path}: metadata '{key}' is {meta[key]!r}, but {spec.root / 'policy.json'} gives {value!r}: "
                                  "the ONNX file and policy.json come from different exports")
    state = [spec.lstm_layers, "B", spec.lstm_hidden]
    _check_args(path, "input", session.get_inputs(), INPUTS, ([ "B", spec.obs_dim], state, state))
    _check_args(path, "output", session.get_outputs(), OUTPUTS, (["B", ACTION_DIM], state, state))


def _check_args(path: Path, kind: str, args: list, names: tuple[str, ...], shapes: tuple[list, ...]) -> None:  # noqa: ANN001
    got = [a.name for a in args]
    if got != list(names):
        raise PolicyFileError(f"{path}: {kind}s are {got}, expected {list(names)}")
    for arg, shape in zip(args, shapes):
        if arg.type != "tensor(float)":
            raise PolicyFileError(f"{path}: {kind} '{arg.name}' is {arg.type}, expected tensor(float)")
        fixed = [d if isinstance(d, int) else "B" for d in arg.shape]
        if fixed != shape:
            raise PolicyFileError(f"{path}: {kind} '{arg.name}' has shape {arg.shape}, expected {shape} (B: the batch axis)")
