"""The Lagrange multiplier of constrained PPO: maximize reward subject to episode cost <= ppo.cost_limit.

The policy's advantage is (A_reward - lambda A_cost) / (1 + lambda); lambda is learned from the episode cost
the buffer measures on the training episodes. Two ways to learn it (OmniSafe's PPOLag and CPPOPID are the
references read for this):

- lagrangian: gradient ascent on the dual, lambda += lr x violation. It overshoots: lambda keeps growing while
  the cost is above the limit, so the policy overcorrects and the cost swings below, and back.
- pid: Stooke, Achiam and Abbeel 2020, "Responsive Safety in RL by PID Lagrangian Methods": lambda = Kp P + I
  + Kd D with I the integral of the violation (kept >= 0), P the smoothed violation and D the smoothed cost's
  rise, which damps the oscillation.

The violation is relative, episode cost / limit - 1, so one set of gains fits every limit; the limit may follow
a curriculum from a loose start to ppo.cost_limit over part of the budget. The state is a
module's buffers, so checkpoints carry it and a resumed learner continues with the same lambda.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from optima.algos.ppo.config import PPOConfig


class Multiplier(nn.Module):
    def __init__(self, cfg: PPOConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("value", torch.tensor(float(cfg.multiplier_init) if cfg.constraint != "off" else 0.0,
                                                   dtype=torch.float64))
        self.register_buffer("integral", torch.tensor(float(cfg.multiplier_init), dtype=torch.float64))
        self.register_buffer("smoothed", torch.tensor(math.nan, dtype=torch.float64))  # EMA of cost / limit

    @property
    def lam(self) -> float:
        return float(self.value)

    def limit(self, progress: float) -> float:
        """The limit at this point of the budget (progress in [0, 1]): cost_limit, or on the curriculum from
        cost_limit_start to it, which begins after constraint_delay."""
        cfg = self.cfg
        if cfg.cost_limit_anneal <= 0:
            return cfg.cost_limit
        done = min(1.0, max(0.0, progress - cfg.constraint_delay) / cfg.cost_limit_anneal)
        return cfg.cost_limit_start + (cfg.cost_limit - cfg.cost_limit_start) * done

    def update(self, episode_cost: float, progress: float = 1.0) -> float:
        """One step of lambda on a new measurement of the episode cost (NaN: none yet, lambda unchanged)."""
        cfg = self.cfg
        if cfg.constraint == "off" or not math.isfinite(episode_cost) or progress < cfg.constraint_delay:
            return self.lam
        ratio = episode_cost / self.limit(progress)
        if cfg.constraint == "lagrangian":
            lam = self.lam + cfg.multiplier_lr * (ratio - 1.0)
        else:
            first = math.isnan(float(self.smoothed))
            previous = ratio if first else float(self.smoothed)
            smoothed = ratio if first else cfg.pid_ema * previous + (1 - cfg.pid_ema) * ratio
            self.integral.fill_(max(0.0, float(self.integral) + cfg.pid_ki * (ratio - 1.0)))
            self.smoothed.fill_(smoothed)
            lam = (cfg.pid_kp * (smoothed - 1.0) + float(self.integral)
                   + cfg.pid_kd * max(0.0, smoothed - previous))
        self.value.fill_(min(cfg.multiplier_max, max(0.0, lam)))
        return self.lam

    def combine(self, advantage: torch.Tensor, cost_advantage: torch.Tensor) -> torch.Tensor:
        """The advantage the policy is trained on: (A - lambda A_cost) / (1 + lambda), whose scale stays that of
        one advantage however large lambda grows."""
        lam = self.lam
        if lam == 0.0:
            return advantage
        return (advantage - lam * cost_advantage) / (1.0 + lam)
