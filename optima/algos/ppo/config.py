"""PPO's settings (the authors' single-host values where facts.md lists them)."""

from __future__ import annotations

from dataclasses import dataclass

from optima.configtools import ConfigError, check_types


@dataclass(frozen=True)
class PPOConfig:
    """PPO with parameter sharing: clipped surrogate, clipped value loss, entropy bonus."""

    lr: float = 2.5e-4
    """Adam learning rate"""
    epochs: int = 8
    """passes over each batch"""
    minibatches: int = 4
    """minibatches per epoch"""
    clip: float = 0.2
    """ratio clip of the surrogate objective"""
    value_clip: float = 10.0
    """value-function clip around the behaviour value"""
    vf_coef: float = 0.1
    """value-loss coefficient"""
    ent_coef: float = 2e-3
    """entropy bonus coefficient"""
    max_grad_norm: float = 0.5
    """gradient-norm clip"""
    clip_per_network: bool = False
    """clip the actor's (with the log-std) and the critic's gradient norms each to max_grad_norm, instead of their
    joint norm: with unnormalized returns the critic's gradient is hundreds of times the actor's, so a joint clip
    shrinks the actor's step to where Adam's epsilon swallows it. Off: on the 40-vehicle default it learned to
    stand still sooner (training success peaked at 3.8 % and ended at 0.2 % in 20 minutes, against a 12.2 % peak
    jointly; docs/training.md, Learners)"""
    target_kl: float = 0.02
    """stop a batch's epochs early once an epoch's mean approximate KL exceeds this (0 disables)"""
    anneal_lr: bool = True
    """decay the learning rate linearly to 10% over the run's wall-clock budget"""
    gamma: float = 0.99
    """discount (the buffer computes GAE with it)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    log_std_init: float = -0.5
    """initial log standard deviation of the Gaussian policy"""

    def __post_init__(self) -> None:
        check_types(self)
        if self.epochs < 1 or self.minibatches < 1:
            raise ConfigError("ppo.epochs and ppo.minibatches must be >= 1")
        if not (0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1):
            raise ConfigError("ppo: gamma in (0, 1], gae_lambda in [0, 1]")
        for name in ("lr", "clip", "value_clip", "max_grad_norm"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ppo.{name} must be > 0, got {getattr(self, name)}")
        for name in ("vf_coef", "ent_coef", "target_kl"):
            if getattr(self, name) < 0:
                raise ConfigError(f"ppo.{name} must be >= 0, got {getattr(self, name)}")
