"""DDPG's settings (CleanRL's continuous-action defaults; target-policy smoothing as in TD3, 0 = off)."""

from __future__ import annotations

from dataclasses import dataclass

from optima.configtools import ConfigError, check_types


@dataclass(frozen=True)
class DDPGConfig:
    """Deep deterministic policy gradient: deterministic tanh actor, Gaussian exploration noise, target
    actor and critic with Polyak averaging."""

    actor_lr: float = 3e-4
    """Adam learning rate of the actor"""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic"""
    gamma: float = 0.99
    """discount"""
    tau: float = 0.005
    """Polyak factor of the targets: target <- tau * online + (1 - tau) * target"""
    batch_size: int = 1024
    """agent-steps per gradient step"""
    updates_per_batch: int = 4
    """gradient steps per batch fetched from the buffer"""
    replay_ratio: float = 1.0
    """agent-steps trained on per agent-step collected; the buffer serves and paces actors to keep to it"""
    exploration_noise: float = 0.1
    """std of the Gaussian noise inference adds to the actions it serves actors (evaluation adds none)"""
    target_noise: float = 0.0
    """std of the noise on the target actor's action in the critic target (TD3 smoothing; 0: plain DDPG)"""
    target_noise_clip: float = 0.5
    """the target noise is clipped to +-this"""
    policy_delay: int = 1
    """critic steps per actor step (TD3 uses 2)"""
    max_grad_norm: float = 10.0
    """gradient-norm clip of each network (0 disables)"""

    def __post_init__(self) -> None:
        check_types(self)
        for name in ("actor_lr", "critic_lr", "tau", "replay_ratio"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ddpg.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ConfigError("ddpg: gamma in (0, 1], tau in (0, 1]")
        for name in ("exploration_noise", "target_noise", "target_noise_clip", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ConfigError(f"ddpg.{name} must be >= 0, got {getattr(self, name)}")
        if self.batch_size < 1 or self.updates_per_batch < 1 or self.policy_delay < 1:
            raise ConfigError("ddpg: batch_size, updates_per_batch and policy_delay must be >= 1")
