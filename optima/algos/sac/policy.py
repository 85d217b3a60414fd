"""SAC's actor: a tanh-squashed Gaussian. Inference loads only this (SAC needs no values at acting time)."""

from __future__ import annotations

import torch
from torch import nn

from optima.rl.nets import ActorBody, PolicySpec, Rows

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class SquashedGaussianActor(nn.Module):
    def __init__(self, spec: PolicySpec):
        super().__init__()
        self.spec = spec
        self.body = ActorBody(spec, 2 * spec.action_size, last_gain=0.01)

    def mean_log_std(self, rows: Rows) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = self.body(rows).chunk(2, dim=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        return mean, log_std

    def sample(self, rows: Rows, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterized action tanh(mean + std * noise) and its log-probability (with the tanh correction)."""
        mean, log_std = self.mean_log_std(rows)
        std = log_std.exp()
        x = mean + std * noise
        action = torch.tanh(x)
        log_prob = torch.distributions.Normal(mean, std).log_prob(x) - torch.log(1 - action.pow(2) + 1e-6)
        return action, log_prob.sum(-1)

    @torch.no_grad()
    def act(self, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
        mean, log_std = self.mean_log_std(rows)
        if deterministic:
            return {"action": torch.tanh(mean)}
        return {"action": torch.tanh(mean + log_std.exp() * torch.randn_like(mean))}


def make_policy(config, spec: PolicySpec) -> SquashedGaussianActor:
    return SquashedGaussianActor(spec)
