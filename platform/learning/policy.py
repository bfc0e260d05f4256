"""The LSTM policy and value network (paper section 5.1), as TorchRL modules.

actor:  OBSERVATION -> running normalizer [-> Linear(model.encoder)] -> LSTMModule(2 x 64) -> Linear -> loc (B, 12)
        + a state-independent trainable std (B, 12) -> IndependentNormal -> ACTION, SAMPLE_LOG_PROB
critic: OBSERVATION (+ PRIVILEGED) -> the same normalizer [-> Linear(model.encoder)] -> LSTMModule(2 x 64) -> Linear -> STATE_VALUE

``model.encoder = E > 0`` puts a linear projection of the input to E numbers before each LSTM (its own
for actor and critic, no activation): the LSTM's input-to-gate matrix, 4H x D, becomes the product of
an E x D and a 4H x E matrix, a rank-E input matrix. With D = 638 and E = 64 the training pass of one
network costs about 0.55 of the plain LSTM's (platform/learning/README.md, "Decisions").

The std: ``std = clamp(exp(log_std), std_final, ceiling(progress))`` where ``log_std`` is a
trainable parameter starting at log(std_init) and ``ceiling`` falls from std_init (progress 0)
to std_final (progress 1) over the run (exponentially by default). So the std starts at 1.0, may
shrink faster if the gradient says so, and is exactly 0.1 at the end (paper 5.1: "trainable,
initialized at 1.0 but ended at 0.1").

Recurrent states live under ("recurrent_state", ...) keys; ``is_init`` from TorchRL's
InitTracker zeroes them for exactly the envs whose episode began (LSTMModule, sequential mode),
and training runs the LSTMs in recurrent mode over whole env trajectories.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictSequential,
)
from torch import nn
from torchrl.envs import Compose, Transform
from torchrl.modules import MLP, IndependentNormal, LSTMModule

from platform import keys
from platform.learning.config import ModelConfig
from platform.learning.segments import SegmentLSTMModule


class RunningNorm(nn.Module):
    """Running mean/variance normalizer (Chan et al. parallel update), saved in the state dict.

    Before any update it is the identity up to eps (mean 0, var 1), clamped to +-clip.

    forward: x (..., D) -> clamp((x - mean) / sqrt(var + eps), -clip, clip). Constant inputs
    (e.g. zero-padded reference frames) have var 0 and map to (x - mean) / sqrt(eps) = 0.
    """

    def __init__(self, dim: int, eps: float = 1e-4, clip: float = 10.0) -> None:
        super().__init__()
        self.eps, self.clip = eps, clip
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(0.0, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold a batch x (N, D) into the statistics."""
        x = x.reshape(-1, self.mean.shape[0]).to(self.mean.dtype)
        n = float(x.shape[0])
        # two passes of column sums: torch's one-pass var over dim 0 of a tall (N, D) batch ran at ~0.1 G
        # numbers/s (34 ms for a 6144 x 638 rollout, one thread), the sums at ~0.4 G/s (9 ms)
        batch_mean = x.sum(0) / n
        batch_var = (x - batch_mean).square_().sum(0) / n
        total = self.count + n
        delta = batch_mean - self.mean
        w = (n / total).to(self.mean.dtype)
        new_mean = self.mean + delta * w
        m2 = self.var * (1.0 - w) + batch_var * w + delta.square() * w * (1.0 - w)
        self.mean.copy_(new_mean)
        self.var.copy_(m2)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.requires_grad:
            return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)
        # the same three passes, the last two in place: one fresh (B, T, D) tensor, not three (first touches of
        # fresh memory are slow; the 2 x 2 update went 312 -> 305 ms CPU: platform/learning/README.md)
        return (x - self.mean).div_(torch.sqrt(self.var + self.eps)).clamp_(-self.clip, self.clip)


class NormModule(TensorDictModule):
    """TensorDictModule(RunningNorm) in_key -> out_key that, while ``reuse`` is set, keeps an out_key
    already in the tensordict (the PPO update normalizes a whole batch once: the normalizer is frozen
    during an iteration, so re-normalizing every minibatch for actor AND critic is wasted work)."""

    reuse: bool = False

    def forward(self, tensordict, *args, **kwargs):  # noqa: ANN001, ANN201
        if self.reuse and self.out_keys[0] in tensordict.keys():
            return tensordict
        return super().forward(tensordict, *args, **kwargs)


def std_ceiling(progress: float, std_init: float, std_final: float, schedule: str) -> float:
    """Upper bound of the action std at training progress in [0, 1].

    exponential: std_init * (std_final / std_init) ** progress (1.0, 0.316, 0.1 at 0, 0.5, 1);
    linear: std_init + (std_final - std_init) * progress (1.0, 0.55, 0.1).
    """
    p = min(max(progress, 0.0), 1.0)
    if schedule == "linear":
        return std_init + (std_final - std_init) * p
    return std_init * (std_final / std_init) ** p


class GaussianStd(nn.Module):
    """State-independent std head: loc (B, A) -> (loc, std (B, A)) with the scheduled clamp."""

    def __init__(self, action_dim: int, std_init: float, std_final: float) -> None:
        super().__init__()
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(std_init)))
        self.std_final = std_final
        self.register_buffer("ceiling", torch.tensor(float(std_init)))

    def set_ceiling(self, value: float) -> None:
        self.ceiling.fill_(max(value, self.std_final))

    def std(self) -> torch.Tensor:
        """The current std (A,)."""
        return torch.minimum(self.log_std.exp().clamp_min(self.std_final), self.ceiling)

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return loc, self.std().expand_as(loc)


@dataclass
class ActorCritic:
    """What the trainer and checkpoint need: the two TorchRL modules and their parts."""

    actor: ProbabilisticTensorDictSequential
    critic: TensorDictSequential
    obs_norm: RunningNorm
    priv_norm: RunningNorm | None
    std_head: GaussianStd
    recurrent: bool
    normalize: bool = True  # model.normalize_observations: False keeps the normalizer at identity
    lean: bool = True  # the rollout's sequential steps as plain tensor ops (:meth:`rollout_step`)

    @torch.no_grad()
    def rollout_step(self, td: TensorDictBase) -> TensorDictBase:
        """``actor(td)`` then ``critic(td)`` on the env's (B,) TensorDict under InteractionType.RANDOM,
        as the rollout runs them: ACTION, SAMPLE_LOG_PROB, STATE_VALUE and the next recurrent states,
        the same numbers from the same random draws, in plain tensor ops on the same modules.

        The modules' path also writes the intermediates (normalized input, LSTM features, loc, scale),
        which nothing after the step reads; it cost about 4.5 ms of TensorDict plumbing per step of 256
        envs against about 4 ms of arithmetic (platform/learning/README.md, "How it works").
        Where the networks are not ones :class:`_LeanParts` knows, or the input lacks the recurrent
        state, the modules run."""
        parts = _LeanParts.of(self) if self.lean else None
        if parts is None or td.ndim != 1 or not parts.has_state(td):
            self.actor(td)
            self.critic(td)
            return td
        x = self.obs_norm(td.get(keys.OBSERVATION))
        keep = (~td.get(keys.IS_INIT).reshape(-1)).to(x.dtype).reshape(1, -1, 1)
        loc, scale = self.std_head(parts.actor_head(parts.actor_trunk(td, x, keep)))
        dist = IndependentNormal(loc, scale)
        action = dist.rsample()
        td.set(keys.ACTION, action)
        td.set(keys.SAMPLE_LOG_PROB, dist.log_prob(action))
        td.set(keys.STATE_VALUE, parts.critic_head(parts.critic_trunk(td, self._critic_input(td, x), keep)))
        return td

    @torch.no_grad()
    def critic_values(self, td: TensorDictBase) -> torch.Tensor:
        """V (k, 1) of OBSERVATION (+ PRIVILEGED) with the carried critic state (no episode start) of a
        (k,) TensorDict: ``critic(td)``'s value, in plain tensor ops where :meth:`rollout_step` has them."""
        parts = _LeanParts.of(self) if self.lean else None
        if parts is None or td.ndim != 1 or not parts.has_state(td):
            td.set(keys.IS_INIT, torch.zeros(td.shape[0], 1, dtype=torch.bool))
            return self.critic(td).get(keys.STATE_VALUE)
        x = self.obs_norm(td.get(keys.OBSERVATION))
        keep = torch.ones((1, td.shape[0], 1), dtype=x.dtype)
        return parts.critic_head(parts.critic_trunk(td, self._critic_input(td, x), keep))

    def _critic_input(self, td: TensorDictBase, x: torch.Tensor) -> torch.Tensor:
        if self.priv_norm is None:
            return x
        return _critic_input(x, self.priv_norm(td.get(keys.PRIVILEGED)))

    def modules(self) -> nn.ModuleDict:
        """Everything with parameters or buffers, for state dicts and optimizers."""
        return nn.ModuleDict({"actor": self.actor, "critic": self.critic})

    def primer(self) -> Transform | None:
        """TensorDictPrimer(s) adding zero recurrent states to the env (None for an MLP)."""
        primers = [m.make_tensordict_primer() for m in _lstms(self.actor) + _lstms(self.critic)]
        return Compose(*primers) if primers else None

    @contextlib.contextmanager
    def normalized_once(self, batch, dtype: torch.dtype = torch.float32, reuse: bool = False):  # noqa: ANN001
        """Within the block, actor and critic read batch's normalized inputs, computed here once
        (as ``dtype``: bfloat16 halves the gathers of a bf16 update) instead of in every call.

        ``reuse``: keep the normalized inputs the batch already holds (as ``dtype``) from an earlier block
        under the same normalizer statistics (the overlapped trainer's behaviour copy normalizes the batch
        for its log-probabilities; the update then loads those statistics): a pass over B x T x obs_dim
        numbers saved, the same numbers."""
        held = reuse and _holds(batch, keys.OBSERVATION_NORM, dtype) and (
            self.priv_norm is None or _holds(batch, keys.PRIVILEGED_NORM, torch.float32))
        if not held:
            with torch.no_grad():
                batch.set(keys.OBSERVATION_NORM, self.obs_norm(batch.get(keys.OBSERVATION)).to(dtype))
                if self.priv_norm is not None:
                    batch.set(keys.PRIVILEGED_NORM, self.priv_norm(batch.get(keys.PRIVILEGED)))
        mods = [m for m in self.modules().modules() if isinstance(m, NormModule)]
        for m in mods:
            m.reuse = True
        try:
            yield batch
        finally:
            for m in mods:
                m.reuse = False

    @torch.no_grad()
    def update_normalizers(self, td) -> None:
        """Fold observations (N, obs_dim) (and privileged state) into the statistics (N: a batch's frames)."""
        if not self.normalize:
            return
        self.obs_norm.update(td.get(keys.OBSERVATION))
        if self.priv_norm is not None:
            self.priv_norm.update(td.get(keys.PRIVILEGED))


def _holds(batch, key: str, dtype: torch.dtype) -> bool:  # noqa: ANN001
    value = batch.get(key, None)
    return value is not None and value.dtype == dtype


class _LeanTrunk:
    """A trunk (optional input projection, then a SegmentLSTMModule or an MLP) as plain calls."""

    def __init__(self, module: nn.Module) -> None:
        self.projection, self.lstm, self.mlp = None, None, None
        if isinstance(module, TensorDictSequential) and not isinstance(module, LSTMModule):
            inner = list(module.module)
            if len(inner) != 2 or not isinstance(inner[0].module, InputProjection):
                raise _NotLean
            self.projection, module = inner[0].module, inner[1]
        if type(module) is SegmentLSTMModule:
            self.lstm = module
        elif type(module) is TensorDictModule and isinstance(module.module, MLP):
            self.mlp = module.module
        else:
            raise _NotLean

    def state_keys(self) -> tuple:
        return tuple(self.lstm.in_keys[1:3]) if self.lstm is not None else ()

    def __call__(self, td: TensorDictBase, x: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """Features (B, H) of input x (B, D); an LSTM reads its state from td (zeroed where keep is 0)
        and writes the next one there, as SegmentLSTMModule's sequential step."""
        if self.mlp is not None:
            return self.mlp(x)
        if self.projection is not None:
            x = self.projection(x)
        return self.lstm.step_state(td, x, keep)


class _NotLean(Exception):
    """The networks are not the shapes _LeanParts knows."""


class _LeanParts:
    """The layers of build_actor_critic's actor and critic, found once per ActorCritic (cached on it)."""

    def __init__(self, ac: ActorCritic) -> None:
        actor, critic = list(ac.actor.module), list(ac.critic.module)
        if len(actor) != 5 or not isinstance(actor[3].module, GaussianStd):
            raise _NotLean
        self.actor_trunk, self.actor_head = _LeanTrunk(actor[1]), actor[2].module
        critic = critic[3:] if ac.priv_norm is not None else critic[1:]
        if len(critic) != 2:
            raise _NotLean
        self.critic_trunk, self.critic_head = _LeanTrunk(critic[0]), critic[1].module
        if not isinstance(self.actor_head, nn.Linear) or not isinstance(self.critic_head, nn.Linear):
            raise _NotLean
        self.keys = self.actor_trunk.state_keys() + self.critic_trunk.state_keys()

    def has_state(self, td: TensorDictBase) -> bool:
        return all(key in td.keys(include_nested=True) for key in self.keys)

    @staticmethod
    def of(ac: ActorCritic) -> _LeanParts | None:
        cached = ac.__dict__.get("_lean_parts")
        if cached is None or cached[0] is not ac.actor or cached[1] is not ac.critic:
            try:
                parts = _LeanParts(ac)
            except _NotLean:
                parts = None
            cached = (ac.actor, ac.critic, parts)
            ac.__dict__["_lean_parts"] = cached
        return cached[2]


def _lstms(module: nn.Module) -> list[LSTMModule]:
    seen: list[LSTMModule] = []
    for m in module.modules():
        if isinstance(m, LSTMModule) and all(m is not s for s in seen):
            seen.append(m)
    return seen


class InputProjection(nn.Module):
    """Linear (D -> E) in front of an LSTM; a bfloat16 input (the bf16 update's normalized observation,
    trainer: PPO.input_dtype) runs under CPU bf16 autocast and gives bf16, as the LSTM after it expects."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.linear = _linear(in_dim, out_dim, 1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dtype == torch.bfloat16:
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return self.linear(x)
        return self.linear(x)


def _trunk(kind: str, cfg: ModelConfig, in_key: str, out_key: str, hidden: tuple, in_dim: int,
           encoded_key: str | None = None) -> TensorDictModule:
    """LSTMModule (num_layers x hidden_size) or an MLP of the same widths, in_key -> out_key; with
    ``model.encoder`` > 0 the LSTM reads ``encoded_key``, an InputProjection of in_key."""
    if kind == "lstm":
        projection = None
        if cfg.encoder > 0 and encoded_key is not None:
            projection = TensorDictModule(InputProjection(in_dim, cfg.encoder), in_keys=[in_key], out_keys=[encoded_key])
            in_key, in_dim = encoded_key, cfg.encoder
        common = dict(
            input_size=in_dim,
            hidden_size=cfg.hidden_size,
            num_layers=cfg.num_layers,
            in_keys=[in_key, hidden[0], hidden[1], keys.IS_INIT],
            out_keys=[out_key, (keys.NEXT, *hidden[0]), (keys.NEXT, *hidden[1])],
        )
        if cfg.recurrent_backend == "segments":
            lstm = SegmentLSTMModule(**common, autocast_dtype=torch.bfloat16 if use_bf16(cfg) else None)
        else:
            lstm = LSTMModule(**common, recurrent_backend=cfg.recurrent_backend)
        return lstm if projection is None else TensorDictSequential(projection, lstm)
    mlp = MLP(
        in_features=in_dim,
        out_features=cfg.hidden_size,
        num_cells=[cfg.hidden_size] * (cfg.num_layers - 1),
        activation_class=nn.ELU,
        activate_last_layer=True,
    )
    return TensorDictModule(mlp, in_keys=[in_key], out_keys=[out_key])


def use_bf16(cfg: ModelConfig) -> bool:
    """model.precision=bf16 where the CPU has native bf16 (AVX-512-BF16 / AMX); else float32, said once."""
    if cfg.precision != "bf16":
        return False
    if torch.ops.mkldnn._is_mkldnn_bf16_supported():
        return True
    global _BF16_WARNED
    if not _BF16_WARNED:
        warnings.warn("model.precision=bf16: this CPU has no native bf16 (AVX-512-BF16/AMX); training in float32")
        _BF16_WARNED = True
    return False


_BF16_WARNED = False


def _linear(in_dim: int, out_dim: int, gain: float) -> nn.Linear:
    layer = nn.Linear(in_dim, out_dim)
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


def _critic_input(obs_norm_td: torch.Tensor, priv_norm_td: torch.Tensor) -> torch.Tensor:
    return torch.cat([obs_norm_td, priv_norm_td], dim=-1)


def build_actor_critic(cfg: ModelConfig, obs_dim: int, action_dim: int, privileged_dim: int = 0) -> ActorCritic:
    """The policy and value network for observations (B, obs_dim) and actions (B, action_dim)."""
    obs_norm = RunningNorm(obs_dim)
    norm = NormModule(obs_norm, in_keys=[keys.OBSERVATION], out_keys=[keys.OBSERVATION_NORM])
    std_head = GaussianStd(action_dim, cfg.std_init, cfg.std_final)
    actor = ProbabilisticTensorDictSequential(
        norm,
        _trunk(cfg.name, cfg, keys.OBSERVATION_NORM, keys.POLICY_FEATURES, (keys.POLICY_HIDDEN, keys.POLICY_CELL), obs_dim,
               keys.POLICY_ENCODED),
        TensorDictModule(_linear(cfg.hidden_size, action_dim, 0.01), in_keys=[keys.POLICY_FEATURES], out_keys=[keys.LOC]),
        TensorDictModule(std_head, in_keys=[keys.LOC], out_keys=[keys.LOC, keys.SCALE]),
        ProbabilisticTensorDictModule(
            in_keys=[keys.LOC, keys.SCALE],
            out_keys=[keys.ACTION],
            distribution_class=IndependentNormal,
            return_log_prob=True,
            log_prob_key=keys.SAMPLE_LOG_PROB,
            default_interaction_type=InteractionType.RANDOM,
        ),
    )
    priv_norm = RunningNorm(privileged_dim) if cfg.privileged_critic else None
    critic_parts: list[TensorDictModule] = [norm]
    critic_in, critic_dim = keys.OBSERVATION_NORM, obs_dim
    if priv_norm is not None:
        critic_parts += [
            NormModule(priv_norm, in_keys=[keys.PRIVILEGED], out_keys=[keys.PRIVILEGED_NORM]),
            TensorDictModule(_critic_input, in_keys=[keys.OBSERVATION_NORM, keys.PRIVILEGED_NORM], out_keys=[keys.CRITIC_INPUT]),
        ]
        critic_in, critic_dim = keys.CRITIC_INPUT, obs_dim + privileged_dim
    critic_parts += [
        _trunk(cfg.critic if cfg.name == "lstm" else "mlp", cfg, critic_in, keys.CRITIC_FEATURES,
               (keys.CRITIC_HIDDEN, keys.CRITIC_CELL), critic_dim, keys.CRITIC_ENCODED),
        TensorDictModule(_linear(cfg.hidden_size, 1, 1.0), in_keys=[keys.CRITIC_FEATURES], out_keys=[keys.STATE_VALUE]),
    ]
    critic = TensorDictSequential(*critic_parts)
    recurrent = bool(_lstms(actor) or _lstms(critic))
    return ActorCritic(actor, critic, obs_norm, priv_norm, std_head, recurrent, cfg.normalize_observations)
