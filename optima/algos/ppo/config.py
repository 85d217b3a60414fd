"""PPO's settings: the training default's, each key's one default (the authors' single-host value where it
differs is named beside it; facts.md lists theirs)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from optima.configtools import ConfigError, In, check_types


@dataclass(frozen=True)
class PPOConfig:
    """PPO with parameter sharing: clipped surrogate, clipped value loss, entropy bonus."""

    lr: In[float, 0, 1, 'open'] = 3.0e-4
    """Adam learning rate (the authors': 2.5e-4)"""
    epochs: In[int, 1, 1000] = 4
    """passes over each batch (the authors': 8)"""
    minibatches: In[int, 1, 65_536] = 4
    """minibatches per epoch"""
    clip: In[float, 0, 10, 'open'] = 0.2
    """ratio clip of the surrogate objective"""
    value_clip: In[float, 0, 1e6, 'open'] = 10.0
    """value-function clip around the value the buffer's critic gave the step (its anchor)"""
    vf_coef: In[float, 0, 1000] = 0.5
    """value-loss coefficient (the authors': 0.1)"""
    ent_coef: In[float, 0, 100] = 2e-3
    """entropy bonus coefficient"""
    entropy_scale: Literal["fixed", "advantage"] = "fixed"
    """under the constraint: fixed, ent_coef as given; advantage, ent_coef / (1 + lambda), divided as the
    advantage is, so the bonus keeps its weight against the policy's objective. Fixed, that weight grows with
    1 + lambda, since Adam's step does not shrink with the loss's scale: 53x at lambda 52. Divided, the
    40-vehicle default's noise fell further and its contacts rose fourfold (docs/safe-policies-2026-12-24.md,
    fourteenth round)"""
    max_grad_norm: In[float, 0, 1e6, 'open'] = 0.5
    """gradient-norm clip"""
    clip_per_network: bool = False
    """clip the actor's (with the log-std) and the critic's gradient norms each to max_grad_norm, instead of their
    joint norm: with unnormalized returns the critic's gradient is hundreds of times the actor's, so a joint clip
    shrinks the actor's step to where Adam's epsilon swallows it. Off: on the 40-vehicle default it learned to
    stand still sooner (training success peaked at 3.8 % and ended at 0.2 % in 20 minutes, against a 12.2 % peak
    jointly; docs/training.md, Learners)"""
    target_kl: In[float, 0, 100] = 0.02
    """stop a batch's epochs early once an epoch's mean approximate KL exceeds this (0 disables)"""
    anneal_lr: bool = True
    """decay the learning rate linearly to 10% over the run's schedule (its budget, wall-clock or samples, or
    run.schedule)"""
    lr_kl_target: In[float, 0, 100] = 0.0
    """adapt the step to the policy's change (rl_games' adaptive schedule): after an update whose mean
    approximate KL is over twice this, the learning rate's factor is divided by 1.5, under half of it
    multiplied by 1.5, kept in [0.1, 10]; the rate is the schedule's (anneal_lr) times the factor, which
    travels with the optimizer in a checkpoint (0: off, the schedule alone)"""
    gamma: In[float, 0, 1, 'open'] = 0.99
    """discount (the buffer computes GAE with it)"""
    gae_lambda: In[float, 0, 1] = 0.95
    """GAE lambda"""
    log_std_init: In[float, -20, 2] = -0.5
    """initial log standard deviation of the Gaussian policy"""
    cost_critic: Literal["shared", "separate"] = "shared"
    """the cost's value: shared, a second head on the reward critic's trunk (nearly free); separate, a critic
    network of its own (about a quarter more update work), whose features do not have to serve the reward's
    value too: as contacts grow rare the shared head's explained variance fell from 0.75 to 0.27 while the
    reward head's rose to 0.96 (docs/safe-policies-2026-12-22.md, twelfth round)"""
    constraint: Literal["off", "lagrangian", "pid"] = "off"
    """safety as a constraint: the policy maximizes reward subject to episode cost <= cost_limit, with the
    advantage (A_reward - lambda A_cost) / (1 + lambda) and a learned multiplier lambda. lagrangian: lambda
    follows the constraint's violation by gradient ascent; pid: the PID Lagrangian of Stooke et al. 2020, which
    damps the plain multiplier's oscillation (OmniSafe's PPOLag / CPPOPID). off: reward only (the cost critic
    still learns, so its telemetry is there)"""
    cost_limit: In[float, 0, 1e9, 'open'] = 25.0
    """the bound on the episode cost: crash vehicle-steps per scene-episode (the paper's crash_vehicle, counted
    on training episodes) plus scenario.cost_out_of_road per out-of-road step"""
    cost_limit_anneal: In[float, 0, 1] = 0.0
    """a curriculum on the limit: it starts at cost_limit_start and moves linearly to cost_limit over this
    fraction of the run's schedule (run.schedule; 0: cost_limit from the start). A policy that cannot drive
    yet leaves the road and touches; held to the final limit then, it learns to stand still"""
    cost_limit_start: In[float, 0, 1e9, 'open'] = 200.0
    """the limit at the start of the curriculum (cost_limit_anneal > 0)"""
    travel_limit: In[float, 0, 1e5] = 0.0
    """a second constraint, on lateness: the mean travel time of a training vehicle-episode, in policy steps to
    its arrival (the horizon for a vehicle that does not arrive), is bounded by this, with a multiplier mu of
    its own (learned as the cost's is, with the same kind, gains and start) and a third critic head; the policy's
    advantage is then (A_reward - lambda A_cost - mu A_travel) / (1 + lambda + mu). Without it, holding the
    contacts down weighs the reward's arrival terms at 1 / (1 + lambda), 2-3 % at the 40-vehicle default's
    multipliers, and every lever that cut contacts made the last vehicles late (docs/safe-policies.md). 0: off.
    Needs a constraint"""
    constraint_delay: In[float, 0, 1] = 0.0
    """the constraint waits this fraction of the run's schedule (its budget or run.schedule) before it acts:
    until then the multiplier stays at multiplier_init (the reward alone trains when that is 0) and the limit's
    curriculum has not begun, so a policy learns to drive first and is held to the limit once it does (0: from
    the start)"""
    constraint_start_success: In[float, 0, 1] = 0.0
    """past constraint_delay, the constraint also waits until the training success (the fraction of the buffer's
    recent training vehicle-episodes that arrived) reaches this: it starts at the first update that sees it, and
    the limit's curriculum runs from there (0: at constraint_delay). At 40 vehicles the reward alone stops
    near 0.7, so a value above that waits until constraint_start_by; at 0.65 the constraint started at 8-13 %
    and held longer: fewer contacts on two seeds of three, fewer arrivals on all (docs/safe-policies-2026-12-24.md,
    seventeenth round)"""
    constraint_start_by: In[float, 0, 1] = 1.0
    """with constraint_start_success, the latest start: a policy that never reaches that success is held to the
    constraint from this fraction of the schedule all the same"""
    constraint_success_floor: In[float, 0, 1] = 0.0
    """once the constraint acts, while the training success is below this fraction of its best since the start
    the cost's multiplier yields instead of growing: its integral (lagrangian: lambda) shrinks by the shortfall
    at the pace of constraint_floor_updates, so a policy the constraint slows into a jam gets its arrivals back
    before the contacts are pressed further (0: off). Relative, because the constraint itself raises the success (at 40
    vehicles the reward alone stops near 0.7). Without it the baseline arm's lambda rose to 72-81 while its
    training success fell from 0.95 to 0 and it stood still (docs/safe-policies.md, thirtieth round)"""
    constraint_floor_updates: In[int, 1, 1_000_000] = 1
    """the pace of the floor's yield: below it each update takes shortfall / this off the integral's share
    (shortfall = 1 - success / (floor x best)), so a slide yields in proportion to how deep and how long it is
    (a shortfall s held this many updates keeps about exp(-s)). 1, all of it each update, is how the
    thirty-first round ran: there a dip to 0.864 against 0.877 for 1.5M samples took lambda from 46 to 0.65
    and the training cost from 48 to 261 (docs/safe-policies.md, thirty-second round). 122 updates of 8,192
    agent-steps are 1M samples"""
    travel_gain: In[float, 0, 1e4, 'open'] = 10.0
    """the travel multiplier's gains (pid_kp, pid_ki, pid_kd; multiplier_lr) are the cost's times this. A travel
    time cannot exceed its limit by more than horizon / limit, where the episode cost runs at 10x its limit and
    more when the constraint starts: with the cost's own gains mu stayed at 0.2-0.4 while lambda reached 5-8 on
    the eight-vehicle proxy (docs/safe-policies-2026-12-24.md, eighteenth round)"""
    multiplier_init: In[float, 0, 1e6] = 0.0
    """lambda at the start"""
    multiplier_max: In[float, 0, 1e6] = 100.0
    """lambda is kept in [0, this]"""
    multiplier_lr: In[float, 0, 1000] = 0.01
    """lagrangian: lambda += this x (episode cost / cost_limit - 1) per update; the violation relative to the
    limit, so one step size fits every limit"""
    pid_kp: In[float, 0, 1000] = 0.5
    """pid: proportional gain on the (smoothed) relative violation"""
    pid_ki: In[float, 0, 1000] = 0.005
    """pid: integral gain; the integral is kept >= 0 (no wind-down below zero)"""
    pid_kd: In[float, 0, 1000] = 1.0
    """pid: derivative gain on the rise of the smoothed relative episode cost (falls are not rewarded)"""
    pid_ema: In[float, 0, 0.9999] = 0.9
    """pid: smoothing of the episode cost per update for the P and D terms (0: none)"""

    def __post_init__(self) -> None:
        check_types(self)  # every number within its In[...] bounds; what is left relates two of them
        if self.multiplier_init > self.multiplier_max:
            raise ConfigError(f"ppo.multiplier_init must be <= ppo.multiplier_max ({self.multiplier_max}), got "
                              f"{self.multiplier_init}")
        if self.constraint_start_by < self.constraint_delay:
            raise ConfigError(f"ppo.constraint_start_by must be >= ppo.constraint_delay ({self.constraint_delay}), "
                              f"got {self.constraint_start_by}")
        if self.travel_limit > 0 and self.constraint == "off":
            raise ConfigError(f"ppo.travel_limit {self.travel_limit} needs a constraint to learn its multiplier "
                              "(ppo.constraint lagrangian or pid)")
        if self.constraint_delay + self.cost_limit_anneal > 1:
            raise ConfigError(f"ppo.constraint_delay + ppo.cost_limit_anneal must be <= 1 (fractions of one "
                              f"schedule), got {self.constraint_delay} + {self.cost_limit_anneal}")
