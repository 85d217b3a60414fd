"""DDPG's actor: tanh of an MLP. Inference loads only this; actors get Gaussian exploration noise on top,
evaluation the noiseless action."""

from __future__ import annotations

import torch
from torch import nn

from optima.rl.nets import ActorBody, PolicySpec, Rows


class DeterministicActor(nn.Module):
    def __init__(self, spec: PolicySpec, exploration_noise: float = 0.1):
        super().__init__()
        self.spec = spec
        self.exploration_noise = exploration_noise  # a setting, not a weight: it is not in the state dict
        self.body = ActorBody(spec, spec.action_size, last_gain=0.01)

    def forward(self, rows: Rows) -> torch.Tensor:
        return torch.tanh(self.body(rows))

    @torch.no_grad()
    def act(self, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
        action = self(rows)
        if not deterministic and self.exploration_noise > 0:
            action = (action + self.exploration_noise * torch.randn_like(action)).clamp(-1.0, 1.0)
        return {"action": action}


def make_policy(config, spec: PolicySpec) -> DeterministicActor:
    # the selected section: ddpg, or an algorithm that serves this actor (td3)
    return DeterministicActor(spec, config.algorithm.exploration_noise)
