"""DDPG's update, CleanRL style: the critic target and the deterministic policy gradient as functions (tested on
a toy batch), one step of each per minibatch (the actor every `policy_delay` steps), Polyak targets.

All gradients of a minibatch are taken at the same parameters, so two ranks on two halves equal one rank on
the whole (given the same target noise).
"""

from __future__ import annotations

import copy

import torch

from optima.algos.common import (TensorBatch, adam, gaussian, global_count, replay_update, set_gradients,
                                 step_optimizers, sum_scalars)
from optima.algos.schema import Measured
from optima.algos.ddpg.config import DDPGConfig
from optima.algos.ddpg.policy import make_policy
from optima.rl.nets import Critic, TwinQ, polyak


def smoothed_target_action(target_action: torch.Tensor, noise: torch.Tensor, std: float, clip: float):
    """TD3's target-policy smoothing: clip(mu'(s') + clip(std * noise, -c, c), -1, 1); std 0 = plain DDPG."""
    return (target_action + (std * noise).clamp(-clip, clip)).clamp(-1.0, 1.0)


def critic_target(reward, done, next_q, gamma: float) -> torch.Tensor:
    return reward + gamma * (1.0 - done.float()) * next_q


def smallest(qs: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """The elementwise minimum over the critics (one critic: its own values)."""
    out = qs[0]
    for q in qs[1:]:
        out = torch.min(out, q)
    return out


def critic_loss(q, target, normalizer: float) -> torch.Tensor:
    return ((q - target) ** 2).sum() / normalizer


def actor_loss(q_of_policy_action, normalizer: float) -> torch.Tensor:
    """-Q(s, mu(s)): its gradient through mu is the deterministic policy gradient."""
    return -q_of_policy_action.sum() / normalizer


class DDPGLearner:
    # TD3 (optima/algos/td3/) is this learner with both switches on
    twin_critics = False
    """two Q critics; the smaller target bootstraps (clipped double Q); the actor ascends the first"""
    targets_with_actor = False
    """the targets are averaged on the actor's (delayed) steps only, not on every critic step"""

    def __init__(self, config, spec, device, seed: int = 0):
        self.cfg: DDPGConfig = config.algorithm  # ddpg's section, or td3's (its subclass)
        self.grouped = config.algo.policy == "ctce"
        self.actor = make_policy(config, spec).to(device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic = (TwinQ(spec) if self.twin_critics else Critic(spec, with_action=True)).to(device)
        self.critic_target = copy.deepcopy(self.critic)
        self.optimizers = {"policy": adam(self.actor.parameters(), self.cfg.actor_lr),
                           "critic": adam(self.critic.parameters(), self.cfg.critic_lr)}
        self.modules = {"policy": self.actor, "policy_target": self.actor_target, "critic": self.critic,
                        "critic_target": self.critic_target}
        self.policy = self.actor
        self.generator = torch.Generator().manual_seed(seed)
        self.steps = 0

    def q_values(self, critic, rows, action) -> tuple[torch.Tensor, ...]:
        """Every critic's Q(s, a): one, or the twins."""
        q = critic(rows, action)
        return q if self.twin_critics else (q,)

    def compute_gradients(self, batch: TensorBatch, target_noise: torch.Tensor,
                          with_actor: bool = True) -> dict[str, float]:
        cfg, a = self.cfg, batch.agent
        normalizer = global_count(len(batch), a["reward"].device)
        rows, next_rows = batch.rows(), batch.rows("next_")
        with torch.no_grad():
            next_action = smoothed_target_action(self.actor_target(next_rows), target_noise, cfg.target_noise,
                                                 cfg.target_noise_clip)
            next_q = smallest(self.q_values(self.critic_target, next_rows, next_action))
            target = critic_target(a["reward"], a["done"], next_q, cfg.gamma)
        qs = self.q_values(self.critic, rows, a["action"])
        losses = {"critic": sum(critic_loss(q, target, normalizer) for q in qs)}
        if with_actor:
            first = self.critic.q1 if self.twin_critics else self.critic
            q_policy = first(rows, self.actor(rows))
            losses["policy"] = actor_loss(q_policy, normalizer)
        set_gradients(self.modules, losses)
        parts = {f"{k}_loss": v.detach().clone() for k, v in losses.items()}
        parts["q_mean"] = qs[0].detach().sum() / normalizer
        if with_actor:  # how much better the critic rates the actor's action than the one taken (> 0 as it learns)
            parts["policy_advantage"] = (q_policy.detach() - qs[0].detach()).sum() / normalizer
        return sum_scalars(parts)

    def update(self, batch: TensorBatch, progress: float = 0.0, measured: Measured = Measured()) -> dict[str, float]:
        """One batch's gradient steps; `measured` is unused (only PPO has constraints)."""
        return replay_update(batch, self.cfg.updates_per_batch, self.generator, self.grouped, self._step)

    def _step(self, sub: TensorBatch) -> dict[str, float]:
        cfg = self.cfg
        with_actor = self.steps % cfg.policy_delay == 0
        parts = self.compute_gradients(sub, gaussian(sub, self.generator), with_actor)
        step_optimizers(self.optimizers, self.modules, cfg.max_grad_norm)
        if with_actor:
            polyak(self.actor_target, self.actor, cfg.tau)
        if with_actor or not self.targets_with_actor:
            polyak(self.critic_target, self.critic, cfg.tau)
        self.steps += 1
        return parts

Learner = DDPGLearner
