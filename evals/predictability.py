"""The predictability model of the paper's section 5.5 (Fig. 7, 8).

An MLP predicts the next M reference frames x_ref[t+1 .. t+M] from the N_in given frames
x_ref[t-N_in+1 .. t] (defaults M = 30, N_in = 2, conf/predictability/default.yaml). Every one of the
19 x_ref features is standardized with the dataset's mean and standard deviation (floored at
``std_floor`` so that a feature that hardly varies does not blow up). The model is fitted to the
reference dataset (the motion library's clips, or any set of clips) with a random validation
split of the windows and early stopping on the validation loss; as the paper says, the dataset
is the set of motions the controller learned, so the split guards the fit, not generalization.

The per-step prediction error, e_t, is the RMSE of the standardized predicted window:
``e_t = sqrt(mean over the M frames and 19 features of (x_pred - x_true)^2 / std^2)``.
Before the start of a non-looping reference the given frames hold its first frame; the last M
steps, whose future runs past the reference's end, are not scored (NaN). A looping clip wraps.

Fitted models are cached under ``cache_dir`` keyed by a hash of the dataset, the config and
``MODEL_VERSION``, so the same inputs never train twice.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from platform.motion.clip import X_REF_DIM, Clip, derive
from evals.schema import checked_node
from platform import tensor_files
from platform.files import written_whole

MODEL_VERSION = "predictability-mlp-1"


@dataclasses.dataclass(frozen=True)
class PredictabilityConfig:
    """Hyper-parameters of the predictability MLP and its fit (conf/predictability/default.yaml)."""

    n_in: int = 2  # N_in given frames
    m_out: int = 30  # M predicted frames
    hidden: int = 256  # width of each hidden layer
    depth: int = 3  # hidden layers
    lr: float = 1e-3
    weight_decay: float = 0.0
    batch_size: int = 512
    max_epochs: int = 150
    patience: int = 20  # epochs without validation improvement before stopping
    val_fraction: float = 0.15
    std_floor: float = 0.02  # floor of each feature's standard deviation
    max_seconds: float = 240.0  # safety cap of one fit's wall time (the fit is otherwise deterministic)
    min_steps_per_epoch: int = 10  # small datasets: repeat windows so an epoch has this many batches
    loop_weight: float = 30.0  # sampling weight of a looping clip's windows relative to a one-shot clip's
    seed: int = 0
    threads: int = 1  # torch threads of the fit (1 is fastest on a shared 2-core machine)
    edges: tuple[float, ...] = (0.0, 0.05, 0.30, 0.60)  # Fig. 8 bin edges
    bin_names: tuple[str, ...] = ("highly", "moderately", "hardly")

    def __post_init__(self) -> None:
        checks = {
            "n_in": self.n_in >= 1,
            "m_out": self.m_out >= 1,
            "hidden": self.hidden >= 1,
            "depth": self.depth >= 1,
            "lr": self.lr > 0,
            "loop_weight": self.loop_weight > 0,
            "val_fraction": 0.0 < self.val_fraction < 1.0,
            "edges": len(self.edges) >= 2 and all(b > a for a, b in zip(self.edges, self.edges[1:])),
            "bin_names": len(self.bin_names) == len(self.edges) - 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(
                    f"predictability.{name} = {getattr(self, name)!r} is not allowed "
                    "(n_in, m_out, hidden, depth >= 1; lr > 0; 0 < val_fraction < 1; edges strictly "
                    "increasing; one bin name per pair of edges)"
                )

    @classmethod
    def from_mapping(cls, node: Mapping[str, Any] | None) -> "PredictabilityConfig":
        """Build from a config node; an unknown key is an error naming it and the allowed ones."""
        node = checked_node(cls, node, "predictability")
        for name in ("edges", "bin_names"):
            if name in node:
                node[name] = tuple(node[name])
        return cls(**node)

    def fit_key(self) -> dict[str, Any]:
        """The fields that change the fitted model (not the bins, which are applied afterwards)."""
        d = dataclasses.asdict(self)
        for name in ("edges", "bin_names", "threads", "max_seconds"):
            d.pop(name)
        return d


@dataclasses.dataclass(frozen=True)
class ReferenceSequence:
    """A reference as the model sees it: x_ref (T, 19) and whether it loops."""

    name: str
    x_ref: np.ndarray
    loop: bool

    @classmethod
    def from_clip(cls, clip: Clip) -> "ReferenceSequence":
        return cls(clip.name, derive(clip).x_ref.astype(np.float64), bool(clip.loop))


def window_indices(num_frames: int, n_in: int, m_out: int, loop: bool) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices of every step's given and future frames, (T, n_in) and (T, m_out).

    Step t gives frames t-n_in+1 .. t and predicts t+1 .. t+m_out; a looping clip wraps (period T),
    a non-looping one holds its first frame before the start and its last frame past the end.
    """
    t = np.arange(num_frames)[:, None]
    given = t + np.arange(-n_in + 1, 1)[None, :]
    future = t + np.arange(1, m_out + 1)[None, :]
    if loop:
        return given % num_frames, future % num_frames
    return np.clip(given, 0, num_frames - 1), np.clip(future, 0, num_frames - 1)


def training_windows(seq: ReferenceSequence, n_in: int, m_out: int) -> tuple[np.ndarray, np.ndarray]:
    """(W, n_in, 19) given and (W, m_out, 19) future frames of a sequence for fitting.

    Only steps whose given and future frames are real frames (no hold at either end) are used
    for a non-looping sequence; a looping one gives one window per frame.
    """
    n = seq.x_ref.shape[0]
    given, future = window_indices(n, n_in, m_out, seq.loop)
    if not seq.loop:
        keep = np.arange(n_in - 1, n - m_out)
        given, future = given[keep], future[keep]
    return seq.x_ref[given], seq.x_ref[future]


class PredictabilityModel(nn.Module):
    """MLP on standardized frames: (W, n_in, 19) given frames -> (W, m_out, 19) predicted frames."""

    def __init__(self, cfg: PredictabilityConfig, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.cfg = cfg
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        layers: list[nn.Module] = []
        width = cfg.n_in * X_REF_DIM
        for _ in range(cfg.depth):
            layers += [nn.Linear(width, cfg.hidden), nn.ELU()]
            width = cfg.hidden
        layers.append(nn.Linear(width, cfg.m_out * X_REF_DIM))
        self.mlp = nn.Sequential(*layers)

    def standardize(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., 19) raw x_ref -> standardized."""
        return (frames - self.mean) / self.std

    def forward(self, given_std: torch.Tensor) -> torch.Tensor:
        """(W, n_in, 19) standardized given frames -> (W, m_out, 19) standardized prediction."""
        out = self.mlp(given_std.flatten(1))
        return out.view(-1, self.cfg.m_out, X_REF_DIM)

    @torch.no_grad()
    def predict(self, given: np.ndarray) -> np.ndarray:
        """(W, n_in, 19) raw given frames -> (W, m_out, 19) raw predicted frames."""
        pred = self(self.standardize(torch.as_tensor(given, dtype=torch.float32)))
        return (pred * self.std + self.mean).numpy()

    @torch.no_grad()
    def window_error(self, given: np.ndarray, future: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """(W,) e_t: RMSE of the standardized predicted window against the true one."""
        out = []
        for i in range(0, given.shape[0], chunk):
            g = self.standardize(torch.as_tensor(given[i : i + chunk], dtype=torch.float32))
            f = self.standardize(torch.as_tensor(future[i : i + chunk], dtype=torch.float32))
            out.append(torch.sqrt(torch.mean((self(g) - f) ** 2, dim=(1, 2))).numpy())
        return np.concatenate(out) if out else np.zeros(0)


def per_step_error(model: PredictabilityModel, x_ref: np.ndarray, loop: bool = False) -> np.ndarray:
    """(T,) prediction error e_t of every step of a reference x_ref (T, 19) (see the module doc).

    The last m_out steps of a non-looping reference have no complete future (the reference
    ends inside their window): their error is NaN, they are scored in no bin.
    """
    n = x_ref.shape[0]
    given, future = window_indices(n, model.cfg.n_in, model.cfg.m_out, loop)
    errors = model.window_error(x_ref[given], x_ref[future])
    if not loop:
        errors[max(0, n - model.cfg.m_out) :] = np.nan
    return errors


@dataclasses.dataclass
class FitResult:
    """A fitted model and how the fit went (standardized RMSE of the windows)."""

    model: PredictabilityModel
    train_rmse: float
    val_rmse: float
    epochs: int
    seconds: float
    windows: int

    def summary(self) -> dict[str, Any]:
        return {
            "train_rmse": self.train_rmse,
            "val_rmse": self.val_rmse,
            "epochs": self.epochs,
            "seconds": round(self.seconds, 2),
            "windows": self.windows,
        }


def _dataset(
    sequences: Sequence[ReferenceSequence], cfg: PredictabilityConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Given (W, n_in, 19) and future (W, m_out, 19) frames of every window, and their weights (W,)."""
    pairs = [(training_windows(s, cfg.n_in, cfg.m_out), s.loop) for s in sequences]
    pairs = [(p, loop) for p, loop in pairs if p[0].shape[0] > 0]
    if not pairs:
        raise ValueError(
            f"predictability: no training windows; every non-looping reference must be longer than "
            f"n_in + m_out = {cfg.n_in + cfg.m_out} frames"
        )
    weights = [np.full(p[0].shape[0], cfg.loop_weight if loop else 1.0) for p, loop in pairs]
    return (
        np.concatenate([p[0] for p, _ in pairs]),
        np.concatenate([p[1] for p, _ in pairs]),
        np.concatenate(weights),
    )


def _standardization(sequences: Sequence[ReferenceSequence], floor: float) -> tuple[np.ndarray, np.ndarray]:
    frames = np.concatenate([s.x_ref for s in sequences])
    return frames.mean(axis=0), np.maximum(frames.std(axis=0), floor)


def _split(n: int, cfg: PredictabilityConfig) -> tuple[np.ndarray, np.ndarray]:
    perm = np.random.default_rng(cfg.seed).permutation(n)
    n_val = max(1, int(round(cfg.val_fraction * n)))
    return perm[n_val:], perm[:n_val]


def _mse(model: PredictabilityModel, g: torch.Tensor, f: torch.Tensor, w: torch.Tensor) -> float:
    """Weighted mean of the windows' mean squared standardized error."""
    with torch.no_grad():
        per_window = torch.mean((model(g) - f) ** 2, dim=(1, 2))
        return float(torch.sum(per_window * w) / torch.sum(w))


def fit(sequences: Sequence[ReferenceSequence], cfg: PredictabilityConfig, *, progress: bool = True) -> FitResult:
    """Fit the MLP to every window of ``sequences`` with a validation split and early stopping."""
    torch.manual_seed(cfg.seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, cfg.threads))
    try:
        return _fit(sequences, cfg, progress)
    finally:
        torch.set_num_threads(threads)


def _fit(sequences: Sequence[ReferenceSequence], cfg: PredictabilityConfig, progress: bool) -> FitResult:
    start = time.perf_counter()
    given, future, weight = _dataset(sequences, cfg)
    model = PredictabilityModel(cfg, *_standardization(sequences, cfg.std_floor))
    g = model.standardize(torch.as_tensor(given, dtype=torch.float32))
    f = model.standardize(torch.as_tensor(future, dtype=torch.float32))
    w = torch.as_tensor(weight, dtype=torch.float32)
    train, val = (torch.as_tensor(i) for i in _split(g.shape[0], cfg))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(2, cfg.patience // 4))
    best, best_state, since, epoch = float("inf"), copy.deepcopy(model.state_dict()), 0, 0
    steps = max(cfg.min_steps_per_epoch, -(-train.numel() // cfg.batch_size))
    bar = tqdm(range(cfg.max_epochs), desc="predictability fit", disable=not progress, leave=False)
    for epoch in bar:
        _train_epoch(model, opt, g, f, train, w[train], steps, cfg.batch_size)
        val_mse = _mse(model, g[val], f[val], w[val])
        sched.step(val_mse)
        bar.set_postfix(val_rmse=f"{val_mse ** 0.5:.4f}")
        if val_mse < best * (1 - 1e-4):
            best, best_state, since = val_mse, copy.deepcopy(model.state_dict()), 0
        else:
            since += 1
        if since >= cfg.patience or time.perf_counter() - start > cfg.max_seconds:
            break
    model.load_state_dict(best_state)
    model.eval()
    train_rmse = _mse(model, g[train], f[train], w[train]) ** 0.5
    return FitResult(model, train_rmse, best**0.5, epoch + 1, time.perf_counter() - start, int(g.shape[0]))


def _train_epoch(
    model: PredictabilityModel,
    opt: torch.optim.Optimizer,
    g: torch.Tensor,
    f: torch.Tensor,
    train: torch.Tensor,
    weight: torch.Tensor,
    steps: int,
    batch_size: int,
) -> None:
    """``steps`` minibatches of windows drawn (with replacement) in proportion to their weights."""
    model.train()
    order = train[torch.multinomial(weight, steps * batch_size, replacement=True)].view(steps, batch_size)
    for idx in order:
        loss = torch.mean((model(g[idx]) - f[idx]) ** 2)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    model.eval()


# --- cache ---------------------------------------------------------------------------------------


def cache_key(sequences: Sequence[ReferenceSequence], cfg: PredictabilityConfig) -> str:
    """sha256 of the dataset (names, loop flags, x_ref bytes), the fit config and MODEL_VERSION."""
    h = hashlib.sha256(MODEL_VERSION.encode())
    h.update(json.dumps(cfg.fit_key(), sort_keys=True).encode())
    for s in sequences:
        h.update(f"{s.name}|{s.loop}|{s.x_ref.shape}".encode())
        h.update(np.ascontiguousarray(s.x_ref, dtype=np.float64).tobytes())
    return h.hexdigest()[:20]


def save_model(result: FitResult, path: Path) -> Path:
    """Write a fitted model whole (temp file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "version": MODEL_VERSION,
        "cfg": dataclasses.asdict(result.model.cfg),
        "state_dict": result.model.state_dict(),
        "fit": result.summary(),
    }
    with written_whole(path, ".pt.tmp") as tmp:
        torch.save(payload, tmp)
    return path


def load_model(path: Path) -> tuple[PredictabilityModel, dict[str, Any]]:
    """Read a model written by save_model; returns it and its fit summary.

    The file is read as data (tensors, numbers, strings, containers: platform.tensor_files); one carrying
    anything else is refused with tensor_files.RefusedFile (a ValueError) naming it and the type."""
    try:
        payload = tensor_files.load(path)
    except tensor_files.RefusedFile as exc:
        raise tensor_files.RefusedFile(f"predictability model {exc}") from None
    except Exception as exc:
        raise ValueError(f"predictability model {path}: unreadable ({exc})") from exc
    if payload.get("version") != MODEL_VERSION:
        raise ValueError(f"predictability model {path}: version {payload.get('version')!r}, expected {MODEL_VERSION}")
    cfg = PredictabilityConfig.from_mapping(payload["cfg"])
    state = payload["state_dict"]
    model = PredictabilityModel(cfg, state["mean"].numpy(), state["std"].numpy())
    model.load_state_dict(state)
    model.eval()
    return model, payload["fit"]


def load_or_fit(
    sequences: Sequence[ReferenceSequence],
    cfg: PredictabilityConfig,
    cache_dir: Path | None,
    *,
    progress: bool = True,
) -> tuple[PredictabilityModel, dict[str, Any]]:
    """The cached model for these inputs, fitting (and caching) it when absent.

    Returns the model and a summary (fit figures, ``cached`` flag, ``path``).
    """
    path = None if cache_dir is None else Path(cache_dir) / f"{cache_key(sequences, cfg)}.pt"
    if path is not None and path.is_file():
        model, fit_summary = load_model(path)
        model.cfg = cfg  # same fit fields (they are in the key); bins and limits from the caller
        return model, {**fit_summary, "cached": True, "path": str(path)}
    result = fit(sequences, cfg, progress=progress)
    if path is not None:
        save_model(result, path)
    return result.model, {**result.summary(), "cached": False, "path": None if path is None else str(path)}
