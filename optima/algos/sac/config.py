"""SAC's settings (CleanRL's continuous-action defaults, scaled to shared-parameter multi-agent batches)."""

from __future__ import annotations

from dataclasses import dataclass

from optima.configtools import ConfigError, In, check_types


@dataclass(frozen=True)
class SACConfig:
    """Soft actor-critic: tanh-squashed Gaussian actor, twin Q critics with Polyak targets, learned
    entropy temperature."""

    actor_lr: In[float, 0, 1, 'open'] = 3e-4
    """Adam learning rate of the actor"""
    critic_lr: In[float, 0, 1, 'open'] = 1e-3
    """Adam learning rate of the twin critics"""
    alpha_lr: In[float, 0, 1, 'open'] = 1e-3
    """Adam learning rate of log(alpha)"""
    gamma: In[float, 0, 1, 'open'] = 0.99
    """discount"""
    tau: In[float, 0, 1, 'open'] = 0.005
    """Polyak factor of the target critics: target <- tau * online + (1 - tau) * target"""
    batch_size: In[int, 1, 262_144] = 1024
    """agent-steps per gradient step"""
    updates_per_batch: In[int, 1, 1000] = 4
    """gradient steps per batch fetched from the buffer (a batch is batch_size x this agent-steps)"""
    replay_ratio: In[float, 0, 1e4, 'open'] = 1.0
    """agent-steps trained on per agent-step collected (the update-to-data ratio x batch_size); the buffer
    serves batches and paces actors to keep to it"""
    init_alpha: In[float, 0, 1000, 'open'] = 0.1
    """initial entropy temperature"""
    autotune: bool = True
    """learn alpha towards target_entropy (else alpha stays init_alpha)"""
    target_entropy: In[float, -1000, 1000] = -2.0
    """entropy target of the squashed 2-D action (CleanRL: -action size)"""
    policy_delay: In[int, 1, 1000] = 1
    """critic steps per actor (and alpha) step"""
    max_grad_norm: In[float, 0, 1e6] = 10.0
    """gradient-norm clip of each network (0 disables)"""

    def __post_init__(self) -> None:
        check_types(self)
        for name in ("actor_lr", "critic_lr", "alpha_lr", "tau", "replay_ratio", "init_alpha"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"sac.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ConfigError("sac: gamma in (0, 1], tau in (0, 1]")
        if self.batch_size < 1 or self.updates_per_batch < 1 or self.policy_delay < 1:
            raise ConfigError("sac: batch_size, updates_per_batch and policy_delay must be >= 1")
        if self.max_grad_norm < 0:
            raise ConfigError("sac.max_grad_norm must be >= 0")
