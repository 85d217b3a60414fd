"""PPO's policy: a Gaussian actor with learned log-std and a centralized value function.

Inference loads both: the value of every step at acting time is what GAE in the buffer and the clipped value
loss need, and computing it where the observation already is saves a second pass over the data.
"""

from __future__ import annotations

import torch
from torch import nn

from optima.rl.nets import ActorBody, Critic, PolicySpec, Rows


class PPOPolicy(nn.Module):
    def __init__(self, spec: PolicySpec, log_std_init: float = -0.5):
        super().__init__()
        self.spec = spec
        self.actor = ActorBody(spec, spec.action_size, last_gain=0.01)
        self.critic = Critic(spec)
        self.log_std = nn.Parameter(torch.full((spec.action_size,), float(log_std_init)))

    def distribution(self, rows: Rows) -> torch.distributions.Normal:
        mean = self.actor(rows)
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def evaluate(self, rows: Rows, action: torch.Tensor):
        """(log_prob, entropy, value) of given actions, for the PPO loss."""
        dist = self.distribution(rows)
        return dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.critic(rows)

    @torch.no_grad()
    def act(self, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
        """The raw Gaussian sample (the environment clips it), its log-probability and the value."""
        dist = self.distribution(rows)
        action = dist.mean if deterministic else dist.sample()
        return {"action": action, "log_prob": dist.log_prob(action).sum(-1), "value": self.critic(rows)}


def make_policy(config, spec: PolicySpec) -> PPOPolicy:
    return PPOPolicy(spec, config.ppo.log_std_init)
