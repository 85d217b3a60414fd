"""DDPG's settings (CleanRL's continuous-action defaults; target-policy smoothing as in TD3, 0 = off)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from optima.configtools import ConfigError, In, check_types


@dataclass(frozen=True)
class DDPGConfig:
    """Deep deterministic policy gradient: deterministic tanh actor, Gaussian exploration noise, target
    actor and critic with Polyak averaging."""

    SECTION: ClassVar[str] = "ddpg"  # its config section, for error messages (a subclass names its own)

    actor_lr: In[float, 0, 1, 'open'] = 3e-4
    """Adam learning rate of the actor"""
    critic_lr: In[float, 0, 1, 'open'] = 1e-3
    """Adam learning rate of the critic"""
    gamma: In[float, 0, 1, 'open'] = 0.99
    """discount"""
    tau: In[float, 0, 1, 'open'] = 0.005
    """Polyak factor of the targets: target <- tau * online + (1 - tau) * target"""
    batch_size: In[int, 1, 262_144] = 1024
    """agent-steps per gradient step"""
    updates_per_batch: In[int, 1, 1000] = 4
    """gradient steps per batch fetched from the buffer"""
    replay_ratio: In[float, 0, 1e4, 'open'] = 1.0
    """agent-steps trained on per agent-step collected; the buffer serves and paces actors to keep to it"""
    exploration_noise: In[float, 0, 10] = 0.1
    """std of the Gaussian noise inference adds to the actions it serves actors (evaluation adds none)"""
    target_noise: In[float, 0, 10] = 0.0
    """std of the noise on the target actor's action in the critic target (TD3 smoothing; 0: plain DDPG)"""
    target_noise_clip: In[float, 0, 10] = 0.5
    """the target noise is clipped to +-this"""
    policy_delay: In[int, 1, 1000] = 1
    """critic steps per actor step (TD3 uses 2)"""
    max_grad_norm: In[float, 0, 1e6] = 10.0
    """gradient-norm clip of each network (0 disables)"""

    def __post_init__(self) -> None:
        check_types(self)
        for name in ("actor_lr", "critic_lr", "tau", "replay_ratio"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{self.SECTION}.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ConfigError(f"{self.SECTION}: gamma in (0, 1], tau in (0, 1]")
        for name in ("exploration_noise", "target_noise", "target_noise_clip", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{self.SECTION}.{name} must be >= 0, got {getattr(self, name)}")
        if self.batch_size < 1 or self.updates_per_batch < 1 or self.policy_delay < 1:
            raise ConfigError(f"{self.SECTION}: batch_size, updates_per_batch and policy_delay must be >= 1")
