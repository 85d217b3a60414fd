"""PPO's update, CleanRL style: `ppo_loss` is the math (tested against hand-computed values), `PPOLearner.update`
runs epochs of minibatches over one batch with per-epoch KL early stopping and LR annealing."""

from __future__ import annotations

import torch

from optima.algos.common import TensorBatch, clip_and_step, global_count, minibatches, sum_gradients, sum_scalars
from optima.algos.ppo.config import PPOConfig
from optima.algos.ppo.policy import make_policy
from optima.rl.nets import matmul_precision, resolve_precision


def ppo_loss(new_log_prob, entropy, new_value, old_log_prob, old_value, advantage, returns, cfg: PPOConfig,
             normalizer: float):
    """Total loss and its parts; each part is a sum over samples divided by `normalizer`."""
    ratio = (new_log_prob - old_log_prob).exp()
    surrogate = torch.max(-advantage * ratio, -advantage * ratio.clamp(1 - cfg.clip, 1 + cfg.clip))
    clipped_value = old_value + (new_value - old_value).clamp(-cfg.value_clip, cfg.value_clip)
    value_loss = 0.5 * torch.max((new_value - returns) ** 2, (clipped_value - returns) ** 2)
    policy = surrogate.sum() / normalizer
    value = value_loss.sum() / normalizer
    ent = entropy.sum() / normalizer
    total = policy - cfg.ent_coef * ent + cfg.vf_coef * value
    with torch.no_grad():
        approx_kl = ((ratio - 1) - (new_log_prob - old_log_prob)).sum() / normalizer
        clip_fraction = ((ratio - 1).abs() > cfg.clip).float().sum() / normalizer
    return total, {"policy_loss": policy.detach(), "value_loss": value.detach(), "entropy": ent.detach(),
                   "approx_kl": approx_kl, "clip_fraction": clip_fraction}


class PPOLearner:
    """The policy, its optimizer and the update; `modules`/`optimizers` are what a checkpoint holds."""

    def __init__(self, config, spec, device, seed: int = 0):
        self.cfg: PPOConfig = config.ppo
        self.grouped = config.algo.policy == "ctce"
        self.precision = resolve_precision(config.learner.precision, torch.device(device), "ppo")
        self.policy = make_policy(config, spec).to(device)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=self.cfg.lr, eps=1e-5)
        self.modules = {"policy": self.policy}
        self.optimizers = {"policy": self.optimizer}
        self.generator = torch.Generator().manual_seed(seed)
        critic = list(self.policy.critic.parameters())
        actor = [p for p in self.policy.parameters() if all(p is not c for c in critic)]
        self.clip_groups = [actor, critic] if self.cfg.clip_per_network else [list(self.policy.parameters())]
        """the parameter groups whose gradient norms are clipped, each to max_grad_norm"""

    def compute_gradients(self, batch: TensorBatch) -> dict[str, float]:
        """Backward pass of one minibatch, gradients summed over ranks (no optimizer step)."""
        a = batch.agent
        normalizer = global_count(len(batch), a["log_prob"].device)
        with matmul_precision(self.precision, a["log_prob"].device):
            new_log_prob, entropy, new_value = self.policy.evaluate(batch.rows(), a["action"])
        loss, parts = ppo_loss(new_log_prob, entropy, new_value, a["log_prob"], a["value"], a["advantage"],
                               a["returns"], self.cfg, normalizer)
        self.policy.zero_grad(set_to_none=False)
        loss.backward()
        sum_gradients(self.policy.parameters())
        return sum_scalars(parts)

    def update(self, batch: TensorBatch, progress: float = 0.0) -> dict[str, float]:
        """Epochs x minibatches over this rank's batch; `progress` in [0, 1] anneals the learning rate."""
        cfg = self.cfg
        if cfg.anneal_lr:
            for group in self.optimizer.param_groups:
                group["lr"] = cfg.lr * max(0.1, 1.0 - progress)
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
            returns, value = batch.agent["returns"], batch.agent["value"]
            var_returns = returns.var()
            out["explained_variance"] = float(1 - (returns - value).var() / var_returns) \
                if var_returns > 0 else float("nan")
            out["log_std"] = float(self.policy.log_std.mean())
        out["lr"] = self.optimizer.param_groups[0]["lr"]
        return out


Learner = PPOLearner
