"""SAC's update, CleanRL style: the three losses as functions (tested against hand-computed values), then one
gradient step of each on every minibatch, then Polyak averaging of the target critics.

All gradients of a minibatch are taken at the same parameters (critic, actor and temperature together),
which makes the step a pure function of (batch, noise): two ranks on two halves equal one rank on the whole.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn

from optima.algos.common import (TensorBatch, adam, gaussian, global_count, replay_update, set_gradients,
                                 step_optimizers, sum_scalars)
from optima.algos.schema import Measured
from optima.algos.sac.config import SACConfig
from optima.algos.sac.policy import make_policy
from optima.rl.nets import TwinQ, polyak


def critic_target(reward, done, next_q1, next_q2, next_log_prob, alpha: float, gamma: float) -> torch.Tensor:
    """r + gamma (1 - done) (min(Q1', Q2') - alpha log pi(a'|s')), a' drawn from the current policy."""
    return reward + gamma * (1.0 - done.float()) * (torch.min(next_q1, next_q2) - alpha * next_log_prob)


def critic_loss(q1, q2, target, normalizer: float) -> torch.Tensor:
    return ((q1 - target) ** 2 + (q2 - target) ** 2).sum() / normalizer


def actor_loss(log_prob, q1_pi, q2_pi, alpha: float, normalizer: float) -> torch.Tensor:
    return (alpha * log_prob - torch.min(q1_pi, q2_pi)).sum() / normalizer


def temperature_loss(log_alpha: torch.Tensor, log_prob, target_entropy: float, normalizer: float) -> torch.Tensor:
    """-alpha (log pi + target entropy): alpha grows while the entropy is below the target."""
    return (-log_alpha.exp() * (log_prob.detach() + target_entropy)).sum() / normalizer


class Temperature(nn.Module):
    def __init__(self, init_alpha: float):
        super().__init__()
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_alpha)))


class SACLearner:
    def __init__(self, config, spec, device, seed: int = 0):
        self.cfg: SACConfig = config.sac
        self.grouped = config.algo.policy == "ctce"
        self.actor = make_policy(config, spec).to(device)
        self.critic = TwinQ(spec).to(device)
        self.critic_target = copy.deepcopy(self.critic)
        self.temperature = Temperature(self.cfg.init_alpha).to(device)
        self.optimizers = {"policy": adam(self.actor.parameters(), self.cfg.actor_lr),
                           "critic": adam(self.critic.parameters(), self.cfg.critic_lr),
                           "temperature": adam(self.temperature.parameters(), self.cfg.alpha_lr)}
        self.modules = {"policy": self.actor, "critic": self.critic, "critic_target": self.critic_target,
                        "temperature": self.temperature}
        self.policy = self.actor
        self.generator = torch.Generator().manual_seed(seed)
        self.steps = 0

    @property
    def alpha(self) -> float:
        return float(self.temperature.log_alpha.detach().exp())

    def compute_gradients(self, batch: TensorBatch, noise_next: torch.Tensor, noise_now: torch.Tensor,
                          with_actor: bool = True) -> dict[str, float]:
        """Gradients of the critic, actor and temperature losses at the current parameters, summed over ranks."""
        cfg, a = self.cfg, batch.agent
        normalizer = global_count(len(batch), a["reward"].device)
        rows, next_rows = batch.rows(), batch.rows("next_")
        alpha = self.alpha
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_rows, noise_next)
            tq1, tq2 = self.critic_target(next_rows, next_action)
            target = critic_target(a["reward"], a["done"], tq1, tq2, next_log_prob, alpha, cfg.gamma)
        q1, q2 = self.critic(rows, a["action"])
        losses = {"critic": critic_loss(q1, q2, target, normalizer)}
        if with_actor:
            action, log_prob = self.actor.sample(rows, noise_now)
            q1_pi, q2_pi = self.critic(rows, action)
            losses["policy"] = actor_loss(log_prob, q1_pi, q2_pi, alpha, normalizer)
            if cfg.autotune:
                losses["temperature"] = temperature_loss(self.temperature.log_alpha, log_prob, cfg.target_entropy,
                                                         normalizer)
        set_gradients(self.modules, losses)
        parts = {f"{k}_loss": v.detach().clone() for k, v in losses.items()}
        parts["q_mean"] = q1.detach().sum() / normalizer
        if with_actor:
            parts["entropy"] = -log_prob.detach().sum() / normalizer
        return sum_scalars(parts)

    def update(self, batch: TensorBatch, progress: float = 0.0, measured: Measured = Measured()) -> dict[str, float]:
        """One batch's gradient steps; `measured` is unused (only PPO has constraints)."""
        parts = replay_update(batch, self.cfg.updates_per_batch, self.generator, self.grouped, self._step)
        return {**parts, "alpha": self.alpha}

    def _step(self, sub: TensorBatch) -> dict[str, float]:
        cfg = self.cfg
        noise_next, noise_now = gaussian(sub, self.generator), gaussian(sub, self.generator)
        with_actor = self.steps % cfg.policy_delay == 0
        parts = self.compute_gradients(sub, noise_next, noise_now, with_actor)
        step_optimizers(self.optimizers, self.modules, cfg.max_grad_norm, unclipped=("temperature",))
        polyak(self.critic_target, self.critic, cfg.tau)
        self.steps += 1
        return parts

Learner = SACLearner
