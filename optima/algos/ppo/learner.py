"""PPO's update, CleanRL style: `ppo_loss` is the math (tested against hand-computed values), `PPOLearner.update`
runs epochs of minibatches over one batch with per-epoch KL early stopping and LR annealing, after one step of
the constraints' multipliers (constraint.py) on the episode cost and travel time the buffer measured."""

from __future__ import annotations

import math

import torch

from optima.algos.common import TensorBatch, adam, clip_and_step, global_count, minibatches, sum_gradients, sum_scalars
from optima.algos.ppo.config import PPOConfig
from optima.algos.ppo.constraint import Multiplier, combine
from optima.algos.ppo.policy import make_policy
from optima.algos.schema import Measured
from optima.rl.nets import matmul_precision, resolve_precision


def clipped_value_loss(new_value, old_value, returns, value_clip: float):
    """Per-sample 0.5 max((V - R)^2, (V_clipped - R)^2), V clipped to old_value +- value_clip."""
    clipped = old_value + (new_value - old_value).clamp(-value_clip, value_clip)
    return 0.5 * torch.max((new_value - returns) ** 2, (clipped - returns) ** 2)


def ppo_loss(new_log_prob, entropy, new_value, old_log_prob, old_value, advantage, returns, cfg: PPOConfig,
             normalizer: float, cost_value=None, old_cost_value=None, cost_returns=None, ent_coef=None,
             travel_value=None, old_travel_value=None, travel_returns=None):
    """Total loss and its parts; each part is a sum over samples divided by `normalizer`. `advantage` is the
    one the policy follows (the constraints' combination, when on); the cost head's and the travel head's
    clipped value losses are added with vf_coef when given; `ent_coef` (default cfg.ent_coef) weighs the
    entropy bonus."""
    ratio = (new_log_prob - old_log_prob).exp()
    surrogate = torch.max(-advantage * ratio, -advantage * ratio.clamp(1 - cfg.clip, 1 + cfg.clip))
    value_loss = clipped_value_loss(new_value, old_value, returns, cfg.value_clip)
    policy = surrogate.sum() / normalizer
    value = value_loss.sum() / normalizer
    ent = entropy.sum() / normalizer
    total = policy - (cfg.ent_coef if ent_coef is None else ent_coef) * ent + cfg.vf_coef * value
    parts = {"policy_loss": policy.detach(), "value_loss": value.detach(), "entropy": ent.detach()}
    if cost_value is not None:
        cost = clipped_value_loss(cost_value, old_cost_value, cost_returns, cfg.value_clip).sum() / normalizer
        total = total + cfg.vf_coef * cost
        parts["cost_value_loss"] = cost.detach()
    if travel_value is not None:
        travel = clipped_value_loss(travel_value, old_travel_value, travel_returns, cfg.value_clip).sum() / normalizer
        total = total + cfg.vf_coef * travel
        parts["travel_value_loss"] = travel.detach()
    with torch.no_grad():
        parts["approx_kl"] = ((ratio - 1) - (new_log_prob - old_log_prob)).sum() / normalizer
        parts["clip_fraction"] = ((ratio - 1).abs() > cfg.clip).float().sum() / normalizer
    return total, parts


LR_FACTOR_STEP, LR_FACTOR_RANGE = 1.5, (0.1, 10.0)


def adapted_lr_factor(factor: float, kl: float, target: float) -> float:
    """ppo.lr_kl_target's rule: a smaller step after an update that moved the policy over twice the target KL,
    a larger one after an update under half of it, within LR_FACTOR_RANGE; a non-finite KL changes nothing."""
    if not math.isfinite(kl):
        return factor
    if kl > 2.0 * target:
        factor /= LR_FACTOR_STEP
    elif kl < 0.5 * target:
        factor *= LR_FACTOR_STEP
    return min(LR_FACTOR_RANGE[1], max(LR_FACTOR_RANGE[0], factor))


def explained_variance(returns: torch.Tensor, value: torch.Tensor) -> float:
    """1 - Var(returns - value) / Var(returns): how much of the returns' spread the critic's values predicted
    when the batch was acted (NaN where the returns do not vary)."""
    var_returns = returns.var()
    return float(1 - (returns - value).var() / var_returns) if var_returns > 0 else float("nan")


class PPOLearner:
    """The policy, its optimizer and the update; `modules`/`optimizers` are what a checkpoint holds."""

    def __init__(self, config, spec, device, seed: int = 0):
        self.cfg: PPOConfig = config.ppo
        self.grouped = config.algo.policy == "ctce"
        self.precision = resolve_precision(config.learner.precision, torch.device(device))
        self.policy = make_policy(config, spec).to(device)
        self.optimizer = adam(self.policy.parameters(), self.cfg.lr, eps=1e-5)
        self.multiplier = Multiplier(self.cfg)
        self.travel = (Multiplier(self.cfg, self.cfg.travel_limit, self.cfg.travel_gain) if self.cfg.travel_limit > 0
                       else None)
        """the lateness constraint's multiplier (ppo.travel_limit), None while it is off"""
        self.modules = {"policy": self.policy, "constraint": self.multiplier,
                        **({"travel_constraint": self.travel} if self.travel is not None else {})}
        self.constraints = [(self.multiplier, "cost_advantage")] + (
            [(self.travel, "travel_advantage")] if self.travel is not None else [])
        """each multiplier with the batch's advantage it weighs"""
        self.optimizers = {"policy": self.optimizer}
        self.generator = torch.Generator().manual_seed(seed)
        critic = self.policy.critic_parameters()
        actor = [p for p in self.policy.parameters() if all(p is not c for c in critic)]
        self.clip_groups = [actor, critic] if self.cfg.clip_per_network else [list(self.policy.parameters())]
        """the parameter groups whose gradient norms are clipped, each to max_grad_norm"""
        self.uncompile()

    def minibatch_loss(self, rows, action, old_log_prob, old_value, advantage, returns, old_cost_value,
                       cost_returns, old_travel_value, travel_returns, normalizer: torch.Tensor,
                       ent_coef: torch.Tensor):
        """The forward pass and ppo_loss of one minibatch: what `compile` compiles (tensors in, no Python
        number that changes between calls, so one compiled graph serves every minibatch)."""
        with matmul_precision(self.precision, action.device):
            new_log_prob, entropy, new_value, new_cost_value, new_travel_value = self.policy.evaluate(rows, action)
        travel = (new_travel_value, old_travel_value, travel_returns) if self.travel is not None else (None,) * 3
        return ppo_loss(new_log_prob, entropy, new_value, old_log_prob, old_value, advantage, returns, self.cfg,
                        normalizer, new_cost_value, old_cost_value, cost_returns, ent_coef, *travel)

    def compile(self, batch: TensorBatch) -> None:
        """learner.compile: torch.compile `minibatch_loss` (sizes dynamic) and run one minibatch of `batch`
        through it forward and backward, so the compile happens now rather than in the first update; the
        gradients of that pass are dropped, nothing is stepped."""
        self._minibatch_loss = torch.compile(self.minibatch_loss, dynamic=True)
        index = next(iter(minibatches(batch, self.cfg.minibatches, torch.Generator().manual_seed(0), self.grouped)))
        self.compute_gradients(batch.take(index))
        self.policy.zero_grad(set_to_none=False)

    def uncompile(self) -> None:
        self._minibatch_loss = self.minibatch_loss

    def entropy_coefficient(self) -> float:
        """The entropy bonus's weight now: ppo.ent_coef, divided by 1 + the multipliers as the advantage is
        where ppo.entropy_scale says so."""
        if self.cfg.entropy_scale != "advantage":
            return self.cfg.ent_coef
        return self.cfg.ent_coef / (1.0 + sum(m.lam for m, _ in self.constraints))

    def compute_gradients(self, batch: TensorBatch) -> dict[str, float]:
        """Backward pass of one minibatch, gradients summed over ranks (no optimizer step)."""
        a = batch.agent
        normalizer = torch.tensor(global_count(len(batch), a["log_prob"].device), device=a["log_prob"].device)
        advantage = combine(a["advantage"], [(m.lam, a[name]) for m, name in self.constraints])
        ent_coef = torch.tensor(self.entropy_coefficient(), device=normalizer.device)
        loss, parts = self._minibatch_loss(batch.rows(), a["action"], a["log_prob"], a["value"], advantage,
                                           a["returns"], a["cost_value"], a["cost_returns"], a["travel_value"],
                                           a["travel_returns"], normalizer, ent_coef)
        self.policy.zero_grad(set_to_none=False)
        loss.backward()
        sum_gradients(self.policy.parameters())
        return sum_scalars(parts)

    def update(self, batch: TensorBatch, progress: float = 0.0, measured: Measured = Measured()) -> dict[str, float]:
        """Epochs x minibatches over this rank's batch; `progress` in [0, 1] anneals the learning rate;
        `measured` (the buffer's measures on recent training episodes, the same on every rank) starts and moves
        the constraints' multipliers first."""
        cfg = self.cfg
        multiplier = self.multiplier.update(measured.cost, progress, measured.success)
        if self.travel is not None:
            self.travel.update(measured.travel, progress, measured.success)
        scheduled = cfg.lr * max(0.1, 1.0 - progress) if cfg.anneal_lr else cfg.lr
        for group in self.optimizer.param_groups:  # a factor restored from an adaptive run counts only while on
            group["lr"] = scheduled * (group.get("lr_factor", 1.0) if cfg.lr_kl_target > 0 else 1.0)
        totals: dict[str, float] = {}
        count = epochs = 0
        for _ in range(cfg.epochs):
            epoch_kl = 0.0
            for index in minibatches(batch, cfg.minibatches, self.generator, self.grouped):
                parts = self.compute_gradients(batch.take(index))
                parts["grad_norm"] = clip_and_step(self.optimizer, self.clip_groups, cfg.max_grad_norm)
                for k, v in parts.items():
                    totals[k] = totals.get(k, 0.0) + v
                count += 1
                epoch_kl += parts["approx_kl"] / cfg.minibatches
            epochs += 1
            # the KL is summed over ranks like every loss part, so all learners stop at the same epoch
            if cfg.target_kl > 0 and epoch_kl > cfg.target_kl:
                break
        out = {k: v / count for k, v in totals.items()}
        out["epochs"] = float(epochs)
        with torch.no_grad():
            out["explained_variance"] = explained_variance(batch.agent["returns"], batch.agent["value"])
            out["cost_explained_variance"] = explained_variance(batch.agent["cost_returns"],
                                                                batch.agent["cost_value"])
            if self.travel is not None:
                out["travel_explained_variance"] = explained_variance(batch.agent["travel_returns"],
                                                                      batch.agent["travel_value"])
            out["log_std"] = float(self.policy.log_std.mean())
        out["lr"] = self.optimizer.param_groups[0]["lr"]
        if cfg.lr_kl_target > 0:  # the next update's step; every rank saw the same summed KL
            for group in self.optimizer.param_groups:
                group["lr_factor"] = adapted_lr_factor(group.get("lr_factor", 1.0), out["approx_kl"],
                                                       cfg.lr_kl_target)
        out["cost_multiplier"] = multiplier
        out["cost_limit"] = self.multiplier.limit(progress)
        if self.travel is not None:
            out["travel_multiplier"], out["travel_limit"] = self.travel.lam, self.travel.limit(progress)
        start = self.multiplier.start  # reported from the update it acts at
        started = start if progress >= start else math.nan
        for name, value in (("episode_cost", measured.cost), ("episode_success", measured.success),
                            ("episode_travel", measured.travel), ("constraint_start", started)):
            if math.isfinite(value):
                out[name] = float(value)
        return out


Learner = PPOLearner
