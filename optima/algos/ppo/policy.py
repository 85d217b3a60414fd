"""PPO's policy: a Gaussian actor with learned log-std and a centralized critic with two heads on one trunk:
the value of the reward and the value of the safety cost (ppo.cost_critic separate: a second critic network
for the cost's value); with the lateness constraint (ppo.travel_limit) a third head, the travel time's value,
beside the cost's.

Inference runs the actor alone (`act`); the buffer runs the critic (`values`) over each segment it serves, for
GAE and the clipped value losses' anchors (critic.py): on the acting path the values were 55-60 % of a
replica's forward (docs/performance.md). The cost head is what a constrained update (ppo.constraint) needs;
one trunk keeps it nearly free.
"""

from __future__ import annotations

import torch
from torch import nn

from optima.rl.nets import ActorBody, Critic, PolicySpec, Rows


class PPOPolicy(nn.Module):
    def __init__(self, spec: PolicySpec, log_std_init: float = -0.5, cost_critic: str = "shared",
                 travel: bool = False):
        super().__init__()
        self.spec, self.travel = spec, travel
        self.actor = ActorBody(spec, spec.action_size, last_gain=0.01)
        separate = cost_critic == "separate"
        heads = 1 + int(travel)  # the cost's value, and the travel time's
        self.critic = Critic(spec, outputs=1 if separate else 1 + heads)
        self.cost_critic = Critic(spec, outputs=heads) if separate else None
        self.log_std = nn.Parameter(torch.full((spec.action_size,), float(log_std_init)))

    def distribution(self, rows: Rows) -> torch.distributions.Normal:
        mean = self.actor(rows)
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def values(self, rows: Rows) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(reward value, cost value, travel value) per row; the travel value is 0 without its head."""
        if self.cost_critic is not None:
            value, costs = self.critic(rows), self.cost_critic(rows)
        else:
            both = self.critic(rows)
            value, costs = both[:, 0], both[:, 1:].squeeze(-1)
        if not self.travel:
            return value, costs, torch.zeros_like(value)
        return value, costs[:, 0], costs[:, 1]

    def critic_parameters(self) -> list[nn.Parameter]:
        """The value networks' parameters (what ppo.clip_per_network clips apart from the actor's)."""
        nets = [self.critic] + ([self.cost_critic] if self.cost_critic is not None else [])
        return [p for net in nets for p in net.parameters()]

    def evaluate(self, rows: Rows, action: torch.Tensor):
        """(log_prob, entropy, value, cost value, travel value) of given actions, for the PPO loss."""
        dist = self.distribution(rows)
        return dist.log_prob(action).sum(-1), dist.entropy().sum(-1), *self.values(rows)

    @torch.no_grad()
    def act(self, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
        """The raw Gaussian sample (the environment clips it) and its log-probability."""
        dist = self.distribution(rows)
        action = dist.mean if deterministic else dist.sample()
        return {"action": action, "log_prob": dist.log_prob(action).sum(-1)}


def make_policy(config, spec: PolicySpec) -> PPOPolicy:
    return PPOPolicy(spec, config.ppo.log_std_init, config.ppo.cost_critic, config.ppo.travel_limit > 0)
