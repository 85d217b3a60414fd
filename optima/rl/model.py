"""Shared-parameter Gaussian policy with a centralized critic (CTDE).

The actor sees its own observation and its neighbours' relative states; the critic also sees the global
state of its environment. Weights travel as safetensors (never pickle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from safetensors.torch import load as load_safetensors
from safetensors.torch import save as save_safetensors
from torch import nn


@dataclass(frozen=True)
class PolicySpec:
    """Input sizes and architecture; stored with every checkpoint."""

    observation_size: int
    neighbour_size: int  # k * features, flattened
    global_size: int
    hidden: tuple[int, ...] = (256, 256)
    log_std_init: float = -0.5
    action_size: int = 2

    @property
    def actor_input(self) -> int:
        return self.observation_size + self.neighbour_size

    @property
    def critic_input(self) -> int:
        return self.actor_input + self.global_size


def _mlp(inputs: int, hidden: tuple[int, ...], outputs: int, last_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    size = inputs
    for h in hidden:
        linear = nn.Linear(size, h)
        nn.init.orthogonal_(linear.weight, math.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers += [linear, nn.Tanh()]
        size = h
    head = nn.Linear(size, outputs)
    nn.init.orthogonal_(head.weight, last_gain)
    nn.init.zeros_(head.bias)
    return nn.Sequential(*layers, head)


class ActorCritic(nn.Module):
    def __init__(self, spec: PolicySpec):
        super().__init__()
        self.spec = spec
        self.actor = _mlp(spec.actor_input, spec.hidden, spec.action_size, 0.01)
        self.critic = _mlp(spec.critic_input, spec.hidden, 1, 1.0)
        self.log_std = nn.Parameter(torch.full((spec.action_size,), spec.log_std_init))

    def distribution(self, observation: torch.Tensor, neighbours: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor(torch.cat([observation, neighbours.flatten(-2)], dim=-1))
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def value(self, observation: torch.Tensor, neighbours: torch.Tensor, global_state: torch.Tensor) -> torch.Tensor:
        x = torch.cat([observation, neighbours.flatten(-2), global_state], dim=-1)
        return self.critic(x).squeeze(-1)

    def evaluate(self, observation, neighbours, global_state, action):
        """(log_prob, entropy, value) of given actions, for the PPO loss."""
        dist = self.distribution(observation, neighbours)
        return (dist.log_prob(action).sum(-1), dist.entropy().sum(-1),
                self.value(observation, neighbours, global_state))

    @torch.no_grad()
    def act(self, observation, neighbours, global_state, deterministic: bool = False):
        """(action, log_prob, value); the action is the raw Gaussian sample (the env clips it)."""
        dist = self.distribution(observation, neighbours)
        action = dist.mean if deterministic else dist.sample()
        return action, dist.log_prob(action).sum(-1), self.value(observation, neighbours, global_state)


def act_on_arrays(model: ActorCritic, observation: np.ndarray, neighbours: np.ndarray, global_state: np.ndarray,
                  deterministic: bool = False):
    """Act for E environments x N agents given as arrays ([E, N, O], [E, N, K, F], [E, G]); each agent's critic
    input gets its environment's global state. Returns numpy (action [E, N, 2], log_prob [E, N], value [E, N])."""
    e, n = observation.shape[:2]
    action, log_prob, value = model.act(torch.as_tensor(observation.reshape(e * n, -1)),
                                        torch.as_tensor(neighbours.reshape(e * n, *neighbours.shape[2:])),
                                        torch.as_tensor(np.repeat(global_state, n, axis=0)), deterministic)
    return action.numpy().reshape(e, n, -1), log_prob.numpy().reshape(e, n), value.numpy().reshape(e, n)


def weights_to_bytes(model: nn.Module) -> bytes:
    return save_safetensors({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()})


def load_weights(model: nn.Module, blob: bytes) -> None:
    """Load safetensors bytes; a missing, extra or mis-shaped tensor is an error naming it."""
    tensors = load_safetensors(blob)
    own = model.state_dict()
    missing, extra = sorted(set(own) - set(tensors)), sorted(set(tensors) - set(own))
    if missing or extra:
        raise ValueError(f"weights do not fit the model: missing {missing}, unexpected {extra}")
    for name, t in tensors.items():
        if t.shape != own[name].shape:
            raise ValueError(f"weights: {name} has shape {tuple(t.shape)}, the model expects {tuple(own[name].shape)}")
    model.load_state_dict(tensors)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} requested but CUDA is not available")
    return device


def as_tensor(a: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(np.ascontiguousarray(a), device=device)
