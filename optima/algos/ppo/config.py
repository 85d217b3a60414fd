"""PPO's settings: the training default's, each key's one default (the authors' single-host value where it
differs is named beside it; facts.md lists theirs)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from optima.configtools import ConfigError, check_types


@dataclass(frozen=True)
class PPOConfig:
    """PPO with parameter sharing: clipped surrogate, clipped value loss, entropy bonus."""

    lr: float = 3.0e-4
    """Adam learning rate (the authors': 2.5e-4)"""
    epochs: int = 4
    """passes over each batch (the authors': 8)"""
    minibatches: int = 4
    """minibatches per epoch"""
    clip: float = 0.2
    """ratio clip of the surrogate objective"""
    value_clip: float = 10.0
    """value-function clip around the behaviour value"""
    vf_coef: float = 0.5
    """value-loss coefficient (the authors': 0.1)"""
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
    constraint: Literal["off", "lagrangian", "pid"] = "off"
    """safety as a constraint: the policy maximizes reward subject to episode cost <= cost_limit, with the
    advantage (A_reward - lambda A_cost) / (1 + lambda) and a learned multiplier lambda. lagrangian: lambda
    follows the constraint's violation by gradient ascent; pid: the PID Lagrangian of Stooke et al. 2020, which
    damps the plain multiplier's oscillation (OmniSafe's PPOLag / CPPOPID). off: reward only (the cost critic
    still learns, so its telemetry is there)"""
    cost_limit: float = 25.0
    """the bound on the episode cost: crash vehicle-steps per scene-episode (the paper's crash_vehicle, counted
    on training episodes) plus scenario.cost_out_of_road per out-of-road step"""
    cost_limit_anneal: float = 0.0
    """a curriculum on the limit: it starts at cost_limit_start and moves linearly to cost_limit over this
    fraction of the run's budget (0: cost_limit from the start). A policy that cannot drive yet leaves the road
    and touches; held to the final limit then, it learns to stand still"""
    cost_limit_start: float = 200.0
    """the limit at the start of the curriculum (cost_limit_anneal > 0)"""
    multiplier_init: float = 0.0
    """lambda at the start"""
    multiplier_max: float = 100.0
    """lambda is kept in [0, this]"""
    multiplier_lr: float = 0.01
    """lagrangian: lambda += this x (episode cost / cost_limit - 1) per update; the violation relative to the
    limit, so one step size fits every limit"""
    pid_kp: float = 0.5
    """pid: proportional gain on the (smoothed) relative violation"""
    pid_ki: float = 0.005
    """pid: integral gain; the integral is kept >= 0 (no wind-down below zero)"""
    pid_kd: float = 1.0
    """pid: derivative gain on the rise of the smoothed relative episode cost (falls are not rewarded)"""
    pid_ema: float = 0.9
    """pid: smoothing of the episode cost per update for the P and D terms (0: none)"""

    def __post_init__(self) -> None:
        check_types(self)
        if self.epochs < 1 or self.minibatches < 1:
            raise ConfigError("ppo.epochs and ppo.minibatches must be >= 1")
        if not (0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1):
            raise ConfigError("ppo: gamma in (0, 1], gae_lambda in [0, 1]")
        for name in ("lr", "clip", "value_clip", "max_grad_norm"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ppo.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.cost_limit < math.inf:
            raise ConfigError(f"ppo.cost_limit must be > 0 and finite, got {self.cost_limit}")
        if not 0 < self.cost_limit_start < math.inf or not 0 <= self.cost_limit_anneal <= 1:
            raise ConfigError("ppo: cost_limit_start must be > 0 and finite and cost_limit_anneal in [0, 1], got "
                              f"{self.cost_limit_start} and {self.cost_limit_anneal}")
        if not 0 <= self.pid_ema < 1:
            raise ConfigError(f"ppo.pid_ema must be in [0, 1), got {self.pid_ema}")
        if not 0 <= self.multiplier_init <= self.multiplier_max < math.inf:
            raise ConfigError("ppo: 0 <= multiplier_init <= multiplier_max (finite) must hold, got "
                              f"{self.multiplier_init} and {self.multiplier_max}")
        for name in ("multiplier_lr", "pid_kp", "pid_ki", "pid_kd"):
            if not 0 <= getattr(self, name) < math.inf:
                raise ConfigError(f"ppo.{name} must be >= 0 and finite, got {getattr(self, name)}")
        for name in ("vf_coef", "ent_coef", "target_kl"):
            if getattr(self, name) < 0:
                raise ConfigError(f"ppo.{name} must be >= 0, got {getattr(self, name)}")
