"""PPO for continuous actions (clipped surrogate, value clipping, entropy bonus), CleanRL style.

`ppo_loss` is the math, tested against hand-computed values; `ppo_update` runs epochs of minibatches over
one batch. With several learners each holds its share of the batch: every loss is a sum over its samples
divided by the global sample count, and gradients are summed across ranks, so two learners on two halves
step exactly like one learner on the whole batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist

from optima.config import LearnerConfig
from optima.rl.model import ActorCritic


@dataclass
class Batch:
    """Flattened agent-steps, all tensors on the learner's device."""

    observation: torch.Tensor  # [M, O]
    neighbours: torch.Tensor  # [M, K, F]
    global_state: torch.Tensor  # [M, G]
    action: torch.Tensor  # [M, 2]
    log_prob: torch.Tensor  # [M]
    value: torch.Tensor  # [M]
    advantage: torch.Tensor  # [M]
    returns: torch.Tensor  # [M]

    def __len__(self) -> int:
        return int(self.log_prob.shape[0])

    def take(self, index: torch.Tensor) -> "Batch":
        return Batch(*(getattr(self, f)[index] for f in self.__dataclass_fields__))


def ppo_loss(new_log_prob, entropy, new_value, old_log_prob, old_value, advantage, returns, cfg: LearnerConfig,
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
    return total, {"policy_loss": policy.detach(), "value_loss": value.detach(), "entropy": ent.detach(), "approx_kl": approx_kl,
                   "clip_fraction": clip_fraction}


def _global_count(n: int, device) -> float:
    count = torch.tensor([float(n)], device=device)
    if dist.is_available() and dist.is_initialized():
        dist.all_reduce(count)
    return float(count.item())


def compute_gradients(model: ActorCritic, batch: Batch, cfg: LearnerConfig) -> dict[str, float]:
    """Backward pass of one minibatch, gradients summed over ranks (no optimizer step)."""
    normalizer = max(_global_count(len(batch), batch.log_prob.device), 1.0)
    new_log_prob, entropy, new_value = model.evaluate(batch.observation, batch.neighbours, batch.global_state,
                                                      batch.action)
    loss, parts = ppo_loss(new_log_prob, entropy, new_value, batch.log_prob, batch.value, batch.advantage,
                           batch.returns, cfg, normalizer)
    model.zero_grad(set_to_none=False)
    loss.backward()
    if dist.is_available() and dist.is_initialized():
        for p in model.parameters():
            dist.all_reduce(p.grad)
        for v in parts.values():
            dist.all_reduce(v)
    return {k: float(v) for k, v in parts.items()}


def ppo_update(model: ActorCritic, optimizer: torch.optim.Optimizer, batch: Batch, cfg: LearnerConfig,
               generator: torch.Generator) -> dict[str, float]:
    """Epochs x minibatches over this rank's batch; returns the mean of each loss part."""
    totals: dict[str, float] = {}
    count = epochs = 0
    n = len(batch)
    for _ in range(cfg.epochs):
        order = torch.randperm(n, generator=generator).to(batch.log_prob.device)
        epoch_kl = 0.0
        for chunk in torch.tensor_split(order, cfg.minibatches):
            parts = compute_gradients(model, batch.take(chunk), cfg)
            grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
            optimizer.step()
            parts["grad_norm"] = float(grad_norm)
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
        var_returns = batch.returns.var()
        out["explained_variance"] = float(1 - (batch.returns - batch.value).var() / var_returns) \
            if var_returns > 0 else float("nan")
        out["log_std"] = float(model.log_std.mean())
    return out


def batch_from_arrays(arrays: dict[str, np.ndarray], device: torch.device) -> Batch:
    t = lambda name: torch.as_tensor(np.ascontiguousarray(arrays[name]), device=device)
    return Batch(observation=t("observation").float(), neighbours=t("neighbours").float(),
                 global_state=t("global_state").float(), action=t("action").float(), log_prob=t("log_prob").float(),
                 value=t("value").float(), advantage=t("advantage").float(), returns=t("returns").float())
