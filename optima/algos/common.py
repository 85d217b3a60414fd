"""What every algorithm's learner shares: the tensor batch, gradient sync across ranks, grouped minibatches.

Multi-learner rule (every algorithm): each rank holds its share of the global batch, every loss is a sum over
its samples divided by the global sample count, and gradients are summed across ranks, so two learners on two
halves step exactly like one learner on the whole batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist

from optima.rl.nets import Rows


@dataclass
class TensorBatch:
    """A decoded TrainingBatch on the learner's device: agent rows [M, ...] and environment rows [R, ...]."""

    agent: dict[str, torch.Tensor]
    env: dict[str, torch.Tensor]

    def __len__(self) -> int:
        return int(self.agent["env_row"].shape[0])

    def rows(self, prefix: str = "") -> Rows:
        """The policy's inputs; prefix "next_" gives the rows of the following step."""
        a = self.agent
        return Rows(observation=a[f"{prefix}observation"], neighbours=a[f"{prefix}neighbours"],
                    env_row=a[f"{prefix}env_row"], active=torch.ones_like(a["env_row"], dtype=torch.bool),
                    global_state=self.env["global_state"])

    def take(self, index: torch.Tensor) -> "TensorBatch":
        return TensorBatch({k: v.index_select(0, index) for k, v in self.agent.items()}, self.env)


def batch_from_arrays(agent: dict[str, np.ndarray], env: dict[str, np.ndarray], device) -> TensorBatch:
    def t(a: np.ndarray) -> torch.Tensor:
        # arrays decoded from a message view its read-only bytes; a tensor must own memory it may write
        x = torch.as_tensor(np.ascontiguousarray(a) if a.flags.writeable else np.array(a), device=device)
        return x.float() if x.is_floating_point() else x

    return TensorBatch({k: t(v) for k, v in agent.items()}, {k: t(v) for k, v in env.items()})


def distributed() -> bool:
    return dist.is_available() and dist.is_initialized()


def global_count(n: int, device) -> float:
    """Samples of this minibatch summed over ranks (the loss normalizer)."""
    count = torch.tensor([float(n)], device=device)
    if distributed():
        dist.all_reduce(count)
    return max(float(count.item()), 1.0)


def sum_gradients(parameters) -> None:
    if distributed():
        for p in parameters:
            if p.grad is not None:
                dist.all_reduce(p.grad)


def sum_scalars(parts: dict[str, torch.Tensor]) -> dict[str, float]:
    if distributed():
        for v in parts.values():
            dist.all_reduce(v)
    return {k: float(v) for k, v in parts.items()}


def broadcast_parameters(modules) -> None:
    """Rank 0's parameters and buffers to every rank (after init or resume)."""
    if distributed():
        for module in modules:
            for t in list(module.parameters()) + list(module.buffers()):
                dist.broadcast(t.data, src=0)


def minibatches(batch: TensorBatch, count: int, generator: torch.Generator, grouped: bool) -> list[torch.Tensor]:
    """Random row indices split in `count` parts; grouped (CTCE): whole environment rows stay together, so a
    minibatch pools over the same vehicles as execution did."""
    device = batch.agent["env_row"].device
    if not grouped:
        order = torch.randperm(len(batch), generator=generator).to(device)
        return list(torch.tensor_split(order, count))
    env_row = batch.agent["env_row"]
    rows = int(batch.env["global_state"].shape[0])
    order = torch.randperm(rows, generator=generator).to(device)
    part_of_row = torch.empty(rows, dtype=torch.long, device=device)
    for i, chunk in enumerate(torch.tensor_split(order, count)):
        part_of_row[chunk] = i
    part = part_of_row[env_row]
    return [torch.nonzero(part == i).squeeze(1) for i in range(count)]


def adam(parameters, lr: float, **options) -> torch.optim.Adam:
    """torch's Adam with its fused kernel, one pass over every parameter per step (for the PPO policy on an AVX2
    EPYC, one thread: 0.39 against 1.48 ms a step, 16 steps an update); the same update as the per-tensor one
    within float rounding (tests/test_rl_math.py)."""
    return torch.optim.Adam(parameters, lr=lr, fused=True, **options)


def clip_and_step(optimizer: torch.optim.Optimizer, groups: list[list[torch.Tensor]], max_norm: float) -> float:
    """Clip the gradient norm of each group of parameters to max_norm (> 0, as PPO's config requires), step;
    returns the joint norm before clipping."""
    norms = [torch.nn.utils.clip_grad_norm_(group, max_norm) for group in groups]
    optimizer.step()
    return float(torch.stack(norms).square().sum().sqrt())


def set_gradients(modules: dict, losses: dict[str, torch.Tensor]) -> None:
    """Each loss's gradient into the parameters of the module of the same name only, summed over ranks."""
    for name, loss in losses.items():
        params = list(modules[name].parameters())
        for p, g in zip(params, torch.autograd.grad(loss, params)):
            p.grad = g
        sum_gradients(params)


def step_optimizers(optimizers: dict, modules: dict, max_grad_norm: float, unclipped: tuple[str, ...] = ()) -> None:
    """Step every optimizer whose module got gradients this step (clipped unless named), then clear them."""
    for name, optimizer in optimizers.items():
        params = list(modules[name].parameters())
        if all(p.grad is not None for p in params):
            if max_grad_norm > 0 and name not in unclipped:
                torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
            optimizer.step()
        for p in params:
            p.grad = None


def gaussian(batch: TensorBatch, generator: torch.Generator) -> torch.Tensor:
    """Standard normal noise of the batch's action shape, drawn on the CPU generator (the same draws on any
    device, so ranks and runs reproduce)."""
    action = batch.agent["action"]
    return torch.randn(tuple(action.shape), generator=generator).to(action.device)


def replay_update(batch: TensorBatch, count: int, generator: torch.Generator, grouped: bool, step) -> dict[str, float]:
    """The replay algorithms' update: the batch in `count` random minibatches (grouped: whole environment
    rows), `step(minibatch)` on each (noise, gradients, optimizer and target steps; it returns the loss parts),
    and the parts' means over the minibatches."""
    means = Means()
    for index in minibatches(batch, count, generator, grouped):
        means.add(step(batch.take(index)))
    return means.result()


class Means:
    """Running means of the loss parts over an update's minibatches (parts may be missing in some)."""

    def __init__(self):
        self.totals: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, parts: dict[str, float]) -> None:
        for k, v in parts.items():
            self.totals[k] = self.totals.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1

    def result(self) -> dict[str, float]:
        return {k: v / self.counts[k] for k, v in self.totals.items()}
