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
a curriculum from a loose start to ppo.cost_limit over part of the schedule (the budget, or run.schedule). The
constraint starts at ppo.constraint_delay, or later, once the training success reaches
ppo.constraint_start_success (by ppo.constraint_start_by at the latest). The state is a module's buffers, so
checkpoints carry it and a resumed learner continues with the same lambda and start.

Where the training success falls below ppo.constraint_success_floor x its best since the start, the cost's
multiplier yields (its integral shrinks in proportion to the shortfall, at the pace ppo.constraint_floor_updates
sets) rather than pressing a policy that is jamming further.

A second multiplier mu, learned the same way on a fixed limit with its gains times ppo.travel_gain, bounds the
travel time (ppo.travel_limit): the advantage is then (A_reward - lambda A_cost - mu A_travel) / (1 + lambda +
mu), `combine`.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from optima.algos.ppo.config import PPOConfig


class Multiplier(nn.Module):
    added_state = ("started", "peak_success")  # absent from older checkpoints: "not yet", "none measured"

    def __init__(self, cfg: PPOConfig, limit: float | None = None, gain: float = 1.0):
        """The safety cost's multiplier, on ppo.cost_limit and its curriculum; given `limit`, one on that fixed
        limit (the travel time's), with the same kind and start and its gains times `gain`."""
        super().__init__()
        self.cfg, self.gain = cfg, gain
        self.bound, self.anneal = (cfg.cost_limit, cfg.cost_limit_anneal) if limit is None else (limit, 0.0)
        self.floor = cfg.constraint_success_floor if limit is None else 0.0  # the travel time's pushes for arrivals
        self.register_buffer("value", torch.tensor(float(cfg.multiplier_init) if cfg.constraint != "off" else 0.0,
                                                   dtype=torch.float64))
        self.register_buffer("integral", torch.tensor(float(cfg.multiplier_init), dtype=torch.float64))
        self.register_buffer("smoothed", torch.tensor(math.nan, dtype=torch.float64))  # EMA of cost / limit
        self.register_buffer("started", torch.tensor(math.nan, dtype=torch.float64))  # schedule fraction; NaN: not yet
        self.register_buffer("peak_success", torch.tensor(math.nan, dtype=torch.float64))  # best since the start

    @property
    def lam(self) -> float:
        return float(self.value)

    @property
    def start(self) -> float:
        """The schedule's fraction the constraint starts at: constraint_delay, or where the training success
        first reached constraint_start_success (NaN: not yet)."""
        cfg = self.cfg
        return cfg.constraint_delay if cfg.constraint_start_success <= 0 else float(self.started)

    def limit(self, progress: float) -> float:
        """The limit at this point of the budget (progress in [0, 1]): its bound, or (the cost's) on the
        curriculum from cost_limit_start to it, which begins where the constraint starts."""
        if self.anneal <= 0:
            return self.bound
        since = progress - self.start if math.isfinite(self.start) else 0.0
        done = min(1.0, max(0.0, since) / self.anneal)
        return self.cfg.cost_limit_start + (self.bound - self.cfg.cost_limit_start) * done

    def begins(self, progress: float, episode_success: float) -> bool:
        """Whether the constraint acts at this update; a start that waits for the training success is fixed at
        the first update past constraint_delay that sees it (or reaches constraint_start_by)."""
        cfg = self.cfg
        if not math.isfinite(self.start) and progress >= cfg.constraint_delay and (
                progress >= cfg.constraint_start_by
                or (math.isfinite(episode_success) and episode_success >= cfg.constraint_start_success)):
            self.started.fill_(progress)
        return math.isfinite(self.start) and progress >= self.start

    def yielding(self, episode_success: float) -> float:
        """The share of the cost multiplier's integral kept this update: below floor x the best training success
        since the constraint started, 1 - shortfall / ppo.constraint_floor_updates with shortfall 1 - success /
        (floor x best), else 1 (it grows or shrinks with the violation)."""
        peak = float(self.peak_success)
        if self.floor <= 0 or not math.isfinite(episode_success) or not peak > 0:
            return 1.0
        shortfall = max(0.0, 1.0 - episode_success / (self.floor * peak))
        return 1.0 - shortfall / self.cfg.constraint_floor_updates

    def update(self, episode_cost: float, progress: float = 1.0, episode_success: float = math.nan) -> float:
        """One step of lambda on a new measurement of the episode cost (the travel time's multiplier: of the
        travel time; NaN: none yet, lambda unchanged) and the training success (what a start on
        ppo.constraint_start_success waits for)."""
        cfg = self.cfg
        if cfg.constraint == "off" or not math.isfinite(episode_cost) or not self.begins(progress, episode_success):
            return self.lam
        ratio = episode_cost / self.limit(progress)
        if math.isfinite(episode_success) and not float(self.peak_success) >= episode_success:  # NaN: the first
            self.peak_success.fill_(episode_success)
        gain, kept = self.gain, self.yielding(episode_success)
        if cfg.constraint == "lagrangian":
            lam = self.lam * kept if kept < 1.0 else self.lam + gain * cfg.multiplier_lr * (ratio - 1.0)
        else:
            first = math.isnan(float(self.smoothed))
            previous = ratio if first else float(self.smoothed)
            smoothed = ratio if first else cfg.pid_ema * previous + (1 - cfg.pid_ema) * ratio
            integral = float(self.integral) * kept if kept < 1.0 else float(self.integral) + gain * cfg.pid_ki * (
                ratio - 1.0)
            self.integral.fill_(max(0.0, integral))
            self.smoothed.fill_(smoothed)
            lam = (gain * cfg.pid_kp * (smoothed - 1.0) + float(self.integral)
                   + gain * cfg.pid_kd * max(0.0, smoothed - previous))
        self.value.fill_(min(cfg.multiplier_max, max(0.0, lam)))
        return self.lam


def combine(advantage: torch.Tensor, constraints) -> torch.Tensor:
    """The advantage the policy is trained on: (A - sum of lambda_i A_i) / (1 + sum of lambda_i) over the
    (multiplier, advantage) pairs of the constraints, whose scale stays that of one advantage however large the
    multipliers grow."""
    total = sum(lam for lam, _ in constraints)
    if total == 0.0:
        return advantage
    combined = advantage
    for lam, constrained in constraints:
        if lam != 0.0:
            combined = combined - lam * constrained
    return combined / (1.0 + total)
