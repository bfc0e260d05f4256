"""PPO on TorchRL: ClipPPOLoss + GAE, minibatches over whole env trajectories, recurrent mode.

Small steps, as rsl_rl's PPO: ``compute_advantages(batch)`` then ``update(batch)``; the trainer
owns the loop. A batch is a TensorDict of shape (B, T): B envs, T policy steps, holding what the
rollout recorded (observation, recurrent states at every step, is_init, action, sample_log_prob,
state_value, and under "next": reward, done, terminated, truncated, state_value).

Values: the critic's value of s_t and of s_{t+1} are recorded during the rollout (the same
parameters GAE would use), so GAE runs with ``value_network=None`` on recorded values;
("next", state_value) at a truncated step is V(final observation) (the env's true last state,
before the auto-reset), so a time-limit truncation bootstraps and only ``terminated`` cuts the
return (TorchRL's GAE: ``done`` stops the lambda-trace, ``terminated`` zeroes the bootstrap).
The loss re-evaluates actor and critic on (b, T) trajectories in recurrent mode (LSTMModule
splits rows at is_init and starts each from the recorded hidden state).
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from platform import keys
from platform.learning.config import AlgoConfig
from platform.learning.policy import ActorCritic

LOSS_KEYS = ("loss_objective", "loss_critic", "loss_entropy")
# what the loss reads once advantages are computed and inputs normalized (a minibatch copies only these)
LOSS_INPUTS = (keys.OBSERVATION_NORM, keys.PRIVILEGED_NORM, keys.IS_INIT, keys.POLICY_HIDDEN, keys.POLICY_CELL,
               keys.CRITIC_HIDDEN, keys.CRITIC_CELL, keys.ACTION, keys.SAMPLE_LOG_PROB, keys.ADVANTAGE,
               keys.VALUE_TARGET, keys.STATE_VALUE)


class PPO:
    """The algorithm: a ClipPPOLoss, a GAE estimator, an Adam optimizer and the lr schedule."""

    def __init__(self, cfg: AlgoConfig, ac: ActorCritic) -> None:
        self.cfg, self.ac = cfg, ac
        # the keys the loss and GAE share (TorchRL's set_keys), named once
        value_keys = dict(
            value=keys.STATE_VALUE,
            advantage=keys.ADVANTAGE,
            value_target=keys.VALUE_TARGET,
            reward=keys.REWARD,
            done=keys.DONE,
            terminated=keys.TERMINATED,
        )

        def clip_loss(critic: nn.Module | None) -> ClipPPOLoss:
            loss = ClipPPOLoss(
                ac.actor,
                critic,
                clip_epsilon=cfg.clip_epsilon,
                entropy_bonus=cfg.entropy_coeff > 0,
                entropy_coeff=cfg.entropy_coeff if cfg.entropy_coeff > 0 else None,
                critic_coeff=cfg.critic_coeff if critic is not None else None,
                loss_critic_type=cfg.loss_critic_type,
                normalize_advantage=cfg.normalize_advantage,
                functional=False,
            )
            loss.set_keys(action=keys.ACTION, sample_log_prob=keys.SAMPLE_LOG_PROB, **value_keys)
            return loss

        self.loss = clip_loss(ac.critic)
        # algo.parallel_critic: the actor's terms from a second loss without a critic (the same actor module;
        # given a critic, critic_coeff=None would mean 1.0 in TorchRL and count its loss twice), the critic's
        # from self.loss.loss_critic on a worker thread; the two graphs share no parameter
        self.actor_loss = clip_loss(None) if cfg.parallel_critic and cfg.critic_coeff > 0 else None
        self._critic_thread: concurrent.futures.ThreadPoolExecutor | None = None
        self.thread_init: Callable[[], None] | None = None  # run once in the critic's thread (the trainer: its priority)
        self.gae = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=None, vectorized=False)
        self.gae.set_keys(**value_keys)
        self.optimizer = torch.optim.Adam(ac.modules().parameters(), lr=cfg.lr, fused=True)
        self.input_dtype = torch.float32  # the trainer sets bfloat16 under model.precision=bf16
        self.lr = cfg.lr

    @torch.no_grad()
    def compute_advantages(self, batch: TensorDictBase) -> TensorDictBase:
        """Writes ADVANTAGE and VALUE_TARGET (B, T, 1) into batch (B, T) from recorded values."""
        return self.gae(batch)

    def set_lr(self, lr: float) -> None:
        self.lr = lr
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def _adapt_lr(self, kl: float) -> None:
        """rsl_rl's rule: lr / 1.5 if KL > 2 desired, lr * 1.5 if KL < desired / 2 (clamped)."""
        if kl > 2.0 * self.cfg.desired_kl:
            self.set_lr(max(self.cfg.lr_min, self.lr / 1.5))
        elif kl < 0.5 * self.cfg.desired_kl:
            self.set_lr(min(self.cfg.lr_max, self.lr * 1.5))

    def _minibatch_step(self, mb: TensorDictBase) -> dict[str, torch.Tensor]:
        if self.actor_loss is not None:
            return self._split_minibatch_step(mb)
        with set_recurrent_mode(self.ac.recurrent):
            out = self.loss(mb)
        total = sum(out[k] for k in LOSS_KEYS if k in out.keys())
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        return self._finish_step(out)

    def _critic_part(self, mb: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor | None]:
        """ClipPPOLoss's critic term on mb (reduced as its forward reduces it), backpropagated here."""
        with set_recurrent_mode(self.ac.recurrent):  # a context variable: each thread sets its own
            loss, _, explained = self.loss.loss_critic(mb.clone(False))
        loss = self.loss._reduce_loss(loss, mb).squeeze(-1)
        loss.backward()
        return loss.detach(), explained

    def _split_minibatch_step(self, mb: TensorDictBase) -> dict[str, torch.Tensor]:
        """:meth:`_minibatch_step` with the critic's loss and backward on a second thread beside the actor's.

        The actor's terms (objective, entropy) and the critic's depend on disjoint parameters, so the
        gradients of their sum are each term's own: this step gives the numbers of the joint loss, bit for
        bit (tests/test_train_loop.py), in about the time of the larger half when a second core is free."""
        if self._critic_thread is None:
            self._critic_thread = concurrent.futures.ThreadPoolExecutor(
                max_workers=1, thread_name_prefix="ppo-critic", initializer=self.thread_init or _one_torch_thread)
        self.optimizer.zero_grad(set_to_none=True)
        critic = self._critic_thread.submit(self._critic_part, mb)
        try:
            with set_recurrent_mode(self.ac.recurrent):
                out = self.actor_loss(mb)
            sum(out[k] for k in LOSS_KEYS if k in out.keys()).backward()
        finally:
            loss_critic, explained = critic.result()  # joined (and its error raised) whatever happened here
        out.set("loss_critic", loss_critic)
        if explained is not None:
            out.set("explained_variance", explained)
        return self._finish_step(out)

    def close(self) -> None:
        """Stop the critic's thread (a new one starts if the object is used again)."""
        if self._critic_thread is not None:
            self._critic_thread.shutdown(wait=True)
            self._critic_thread = None

    def _finish_step(self, out: TensorDictBase) -> dict[str, torch.Tensor]:
        """Clip the gradients and step, unless their norm is not finite: then the step is skipped and
        counted (``skipped_share``). Clipping an inf norm multiplies inf by 0, so stepping would write NaN
        into every parameter, and the policy, its moving average and every later checkpoint would be lost
        (measured: with a 2 x 2 update on exp/multi_skill single minibatches' objectives overflowed to 6e22, and
        a NaN gradient at 84 minutes ended the run)."""
        grad_norm = torch.nn.utils.clip_grad_norm_(self.ac.modules().parameters(), self.cfg.max_grad_norm)
        finite = bool(torch.isfinite(grad_norm))
        if finite:
            self.optimizer.step()
        else:
            self.optimizer.zero_grad(set_to_none=True)
        stats = {k: out[k].detach().mean() for k in (*LOSS_KEYS, "kl_approx", "clip_fraction", "explained_variance") if k in out.keys()}
        stats["grad_norm"] = grad_norm.detach()
        stats["skipped_share"] = torch.tensor(0.0 if finite else 1.0)
        return stats

    @torch.no_grad()
    def behaviour_log_prob(self, batch: TensorDictBase, ac: ActorCritic | None = None) -> None:
        """:meth:`_behaviour_log_prob` by ``ac`` (default: the trained one) on its own normalized inputs;
        the overlapped trainer calls it with the behaviour copy that collected the batch."""
        ac = ac or self.ac
        with ac.normalized_once(batch, self.input_dtype):
            self._behaviour_log_prob(batch, ac)

    @torch.no_grad()
    def _behaviour_log_prob(self, batch: TensorDictBase, ac: ActorCritic | None = None) -> None:
        """SAMPLE_LOG_PROB re-evaluated by the training-mode (bf16) actor on the whole batch.

        The rollout's actor runs in float32; under model.precision=bf16 the loss's actor differs from
        it by bf16 rounding (log-ratio rms 0.029 at std 0.15 before any update: platform/learning/
        README.md), which would read as policy change. Taking the behaviour log-prob from the same
        arithmetic as the loss makes the ratio 1 (up to minibatch composition) before the first step.
        """
        ac = ac or self.ac
        with set_recurrent_mode(ac.recurrent):
            dist = ac.actor.get_dist(batch)
            batch.set(keys.SAMPLE_LOG_PROB, dist.log_prob(batch.get(keys.ACTION)).reshape(batch.get(keys.SAMPLE_LOG_PROB).shape))

    @property
    def reevaluates_behaviour(self) -> bool:
        """True when the update takes SAMPLE_LOG_PROB from the training-mode (bf16) actor, not the rollout's."""
        return self.input_dtype != torch.float32

    def update(self, batch: TensorDictBase, generator: torch.Generator | None = None,
               behaviour_done: bool = False) -> dict[str, float]:
        """cfg.epochs passes over batch (B, T), each in cfg.minibatches random groups of envs.

        ``behaviour_done``: the batch's SAMPLE_LOG_PROB was already re-evaluated (:meth:`behaviour_log_prob`
        by the policy that collected it: the overlapped trainer), so it is not re-evaluated here.

        Returns the mean of each loss statistic, the final lr and the number of gradient steps.
        """
        num_envs = batch.shape[0]
        mb_envs = max(1, num_envs // self.cfg.minibatches)
        sums: dict[str, torch.Tensor] = {}
        steps = 0
        # behaviour_done: the behaviour copy normalized the batch under the statistics self.ac holds now
        with self.ac.normalized_once(batch, self.input_dtype, reuse=behaviour_done):
            if self.reevaluates_behaviour and not behaviour_done:
                self._behaviour_log_prob(batch)
            inputs = batch.select(*LOSS_INPUTS, strict=False)
            for _ in range(self.cfg.epochs):
                # one gather of the batch in this epoch's env order; its minibatches are then slices (views)
                shuffled = inputs[torch.randperm(num_envs, generator=generator)]
                for start in range(0, num_envs - mb_envs + 1, mb_envs):
                    stats = self._minibatch_step(shuffled[start : start + mb_envs])
                    if self.cfg.lr_schedule == "adaptive":
                        self._adapt_lr(float(stats["kl_approx"]))
                    for k, v in stats.items():
                        sums[k] = sums.get(k, 0.0) + v
                    steps += 1
        result = {k: float(v) / steps for k, v in sums.items()}
        result.update(lr=self.lr, gradient_steps=steps)
        return result

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "lr": self.lr}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.set_lr(state["lr"])


def _one_torch_thread() -> None:
    """The critic thread's torch setting: one intra-op thread (OpenMP's setting is per thread)."""
    torch.set_num_threads(1)
