"""Networks shared by every algorithm: the actor body (CTDE or CTCE) and centralized critics.

All of them take `Rows`: M agent rows, each pointing (`env_row`) at one of R environment rows that hold the
global state. The same structure serves inference (M = E x N of a request batch) and training (M sampled
agent-steps), so the CTCE pool is computed the same way at execution and in the update.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from optima.budget import Budget


@dataclass(frozen=True)
class PolicySpec:
    """Input sizes and architecture; stored with every checkpoint."""

    observation_size: int
    neighbour_size: int  # k * features, flattened
    global_size: int
    hidden: tuple[int, ...] = (256, 256)
    policy: str = "ctde"  # ctde | ctce
    action_size: int = 2

    @property
    def actor_input(self) -> int:
        return self.observation_size + self.neighbour_size

    @property
    def critic_input(self) -> int:
        return self.actor_input + self.global_size


@dataclass
class Rows:
    observation: torch.Tensor  # [M, O]
    neighbours: torch.Tensor  # [M, K, F]
    env_row: torch.Tensor  # [M] int64 into global_state
    active: torch.Tensor  # [M] bool: rows that take part in the CTCE pool
    global_state: torch.Tensor  # [R, G]

    def __len__(self) -> int:
        return int(self.observation.shape[0])

    @property
    def actor_input(self) -> torch.Tensor:
        return torch.cat([self.observation, self.neighbours.flatten(1)], dim=-1)

    def select(self, index: torch.Tensor) -> "Rows":
        """The agent rows at `index`, pointing at the same environment rows."""
        return Rows(self.observation.index_select(0, index), self.neighbours.index_select(0, index),
                    self.env_row.index_select(0, index), self.active.index_select(0, index), self.global_state)

    @property
    def critic_input(self) -> torch.Tensor:
        return torch.cat([self.actor_input, self.global_state[self.env_row]], dim=-1)


def rows_from_arrays(observation: np.ndarray, neighbours: np.ndarray, global_state: np.ndarray,
                     active: np.ndarray, device: torch.device | str = "cpu") -> Rows:
    """E environments x N agents as arrays ([E, N, O], [E, N, K, F], [E, G], [E, N]) -> M = E x N rows."""
    e, n = observation.shape[:2]
    t = lambda a, dtype: torch.as_tensor(np.ascontiguousarray(a), device=device).to(dtype)
    return Rows(observation=t(observation.reshape(e * n, -1), torch.float32),
                neighbours=t(neighbours.reshape(e * n, *neighbours.shape[2:]), torch.float32),
                env_row=torch.arange(e, device=device).repeat_interleave(n),
                active=t(active.reshape(e * n), torch.bool), global_state=t(global_state, torch.float32))


class _Tanh(torch.autograd.Function):
    """tanh evaluated in fp32 whatever the input's dtype, as 2 sigmoid(2x) - 1; the backward is tanh's own
    (1 - y^2) on the output. On an AVX2 EPYC torch's fp32 tanh of 2,048 x 256 took 1.67 ms and this 0.66 ms;
    it is within 1.8e-7 of tanh everywhere (tanh itself within 3e-8), and the learning test's setting learns
    the same with it on seeds 0-5 (docs/training.md)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(x.float() * 2).mul_(2).sub_(1).to(x.dtype)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


class Tanh(nn.Module):
    """nn.Tanh, faster: in fp32 (the sigmoid form), and under bf16 autocast, where bf16 tanh ran about 6x slower
    than fp32 tanh on AMX CPUs and the casts there and back cost less than the difference."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _Tanh.apply(x)


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int | None, last_gain: float = 1.0) -> nn.Sequential:
    """tanh MLP with orthogonal initialization (CleanRL); no output layer when outputs is None."""
    layers: list[nn.Module] = []
    size = inputs
    for h in hidden:
        linear = nn.Linear(size, h)
        nn.init.orthogonal_(linear.weight, math.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers += [linear, Tanh()]
        size = h
    if outputs is not None:
        head = nn.Linear(size, outputs)
        nn.init.orthogonal_(head.weight, last_gain)
        nn.init.zeros_(head.bias)
        layers.append(head)
    return nn.Sequential(*layers)


def pool(h: torch.Tensor, env_row: torch.Tensor, active: torch.Tensor, rows: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and max of `h` over the active rows of each environment row, given back to every row.

    Inactive rows go to a spare group, so they neither change the pool nor get a gradient through it.
    """
    group = torch.where(active, env_row, torch.full_like(env_row, rows))
    count = torch.zeros(rows + 1, device=h.device, dtype=h.dtype).index_add_(0, group, torch.ones_like(group,
                                                                                                      dtype=h.dtype))
    total = torch.zeros(rows + 1, h.shape[1], device=h.device, dtype=h.dtype).index_add(0, group, h)
    mean = total / count.clamp(min=1.0)[:, None]
    top = torch.full((rows + 1, h.shape[1]), -torch.inf, device=h.device, dtype=h.dtype)
    top = top.scatter_reduce(0, group[:, None].expand_as(h), h, reduce="amax", include_self=True)
    top = torch.where(count[:, None] > 0, top, torch.zeros_like(top))
    return mean.index_select(0, env_row), top.index_select(0, env_row)


class ActorBody(nn.Module):
    """Actor features -> `outputs` per row.

    ctde: an MLP of the row's own observation and neighbours. ctce: the first hidden layer encodes each vehicle;
    its mean and max over the active vehicles of the same environment are concatenated to every vehicle's code
    and the remaining layers map that to the outputs. Mean and max: permutation-invariant, cheap, and max keeps
    the one nearby vehicle a mean over 40 would wash out (attention would cost O(N^2) per environment).
    """

    def __init__(self, spec: PolicySpec, outputs: int, last_gain: float = 0.01):
        super().__init__()
        self.spec = spec
        if spec.policy == "ctce":
            first = spec.hidden[0]
            self.encoder = mlp(spec.actor_input, spec.hidden[:1], None)
            self.head = mlp(3 * first, spec.hidden[1:], outputs, last_gain)
        else:
            self.head = mlp(spec.actor_input, spec.hidden, outputs, last_gain)

    def forward(self, rows: Rows) -> torch.Tensor:
        # .float(): under bf16 autocast the matrix products run in bf16; what follows them stays fp32
        if self.spec.policy != "ctce":
            return self.head(rows.actor_input).float()
        h = self.encoder(rows.actor_input)
        mean, top = pool(h, rows.env_row, rows.active, int(rows.global_state.shape[0]))
        return self.head(torch.cat([h, mean, top], dim=-1)).float()


class Critic(nn.Module):
    """Centralized critic: the row's observation, neighbours and its environment's global state (and an
    action for Q functions) -> one value per row ([M]), or `outputs` values per row ([M, outputs]) from one trunk.

    The first layer is one Linear over [own features, global state, action], computed in parts: the global
    state's share once per environment row, then given to each of that environment's agent rows (up to 40
    share one), which removes most of the layer's work. `reference` is the plain concatenated form."""

    def __init__(self, spec: PolicySpec, with_action: bool = False, outputs: int = 1):
        super().__init__()
        self.spec, self.with_action, self.outputs = spec, with_action, outputs
        self.net = mlp(spec.critic_input + (spec.action_size if with_action else 0), spec.hidden, outputs, 1.0)

    def forward(self, rows: Rows, action: torch.Tensor | None = None) -> torch.Tensor:
        first, own, glob = self.net[0], self.spec.actor_input, self.spec.global_size
        w = first.weight
        h = nn.functional.linear(rows.actor_input, w[:, :own], first.bias)
        # index_select, not [env_row]: on CPU its backward is an index_add, 6x faster than indexing's (bf16)
        h = h + nn.functional.linear(rows.global_state, w[:, own:own + glob]).index_select(0, rows.env_row)
        if self.with_action:
            h = h + nn.functional.linear(action, w[:, own + glob:])
        out = self.net[1:](h).float()
        return out.squeeze(-1) if self.outputs == 1 else out

    def reference(self, rows: Rows, action: torch.Tensor | None = None) -> torch.Tensor:
        x = rows.critic_input
        if self.with_action:
            x = torch.cat([x, action], dim=-1)
        out = self.net(x).float()
        return out.squeeze(-1) if self.outputs == 1 else out


class TwinQ(nn.Module):
    """Two Q critics of the same inputs (clipped double Q: SAC and TD3 bootstrap from the smaller)."""

    def __init__(self, spec: PolicySpec):
        super().__init__()
        self.q1, self.q2 = Critic(spec, with_action=True), Critic(spec, with_action=True)

    def forward(self, rows: Rows, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(rows, action), self.q2(rows, action)


def cpu_has_bf16_units() -> bool:
    """AMX or AVX-512 bf16 in this CPU's flags (Linux); where they are missing, bf16 matrix products are
    emulated and slower than fp32."""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def resolve_precision(precision: str, device: torch.device) -> str:
    """learner.precision (or inference.precision) as an algorithm that implements bf16 runs it: auto picks bf16
    on a device with bf16 matrix units (an algorithm without bf16 runs fp32, and its config refuses an explicit
    bf16)."""
    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if device.type == "cpu" and cpu_has_bf16_units() else "fp32"


COMPILE_MIN_BUDGET = Budget(seconds=20 * 60, samples=10e6)
"""learner.compile auto compiles for a budget of at least this much time or these many samples: a compile of
30-60 s at each learner start is then a few percent of the run, against an update 20-30 % faster"""


def resolve_compile(setting: str, implemented: bool, budget: Budget, device: torch.device) -> tuple[bool, str]:
    """learner.compile as (compile?, why): auto compiles an algorithm that implements it for a long budget, on
    CUDA or on a CPU where a C++ compiler is found (what torch.compile's CPU backend builds with)."""
    if setting != "auto":
        return setting == "on", f"learner.compile {setting}"
    if not implemented:
        return False, "auto: the algorithm has no compiled update"
    long_enough = budget.seconds >= COMPILE_MIN_BUDGET.seconds if not budget.in_samples \
        else budget.samples >= COMPILE_MIN_BUDGET.samples
    if not long_enough:
        return False, f"auto: a budget of {budget.describe()} is under {COMPILE_MIN_BUDGET.seconds / 60:g} minutes " \
                      f"or {COMPILE_MIN_BUDGET.samples:,.0f} samples"
    if device.type == "cpu" and not any(shutil.which(c) for c in (os.environ.get("CXX", ""), "g++", "clang++") if c):
        return False, "auto: no C++ compiler (g++, clang++ or $CXX) for torch.compile's CPU backend"
    if device.type not in ("cpu", "cuda"):
        return False, f"auto: not on {device.type}"
    return True, f"auto: a budget of {budget.describe()}"


def matmul_precision(precision: str, device: torch.device):
    """The context a learner's or an inference replica's forward pass runs in: fp32, or bf16 matrix products
    (AMX / AVX-512 bf16 on these CPUs, tensor cores on GPUs) with fp32 weights, optimizer state, losses and
    outputs (torch.autocast)."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16)


@torch.no_grad()
def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target, parameter by parameter."""
    for t, o in zip(target.parameters(), online.parameters()):
        t.mul_(1.0 - tau).add_(o, alpha=tau)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} requested but CUDA is not available")
    return device


def act_on_arrays(policy: nn.Module, observation: np.ndarray, neighbours: np.ndarray, global_state: np.ndarray,
                  active: np.ndarray, deterministic: bool = False) -> dict[str, np.ndarray]:
    """Any algorithm's policy on E environments x N agents given as arrays; outputs as [E, N, ...] numpy."""
    e, n = observation.shape[:2]
    device = next(policy.parameters()).device
    out = act_active(policy, rows_from_arrays(observation, neighbours, global_state, active, device), deterministic)
    return {k: v.float().cpu().numpy().reshape(e, n, *v.shape[1:]) for k, v in out.items()}


BF16_ROWS = 64
"""a forward pass under bf16 autocast runs on a multiple of this many rows: oneDNN builds its bf16 kernels per
shape, and an inference replica's passes come in every size from one vehicle to a batch of requests
(tools/forward_rows.py; docs/performance.md, 2026-12-25)"""


def act_rows(policy: nn.Module, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
    """`policy.act`; under bf16 autocast on rows padded to a multiple of BF16_ROWS, zero rows out of every pool
    (inactive) whose outputs are dropped."""
    device = rows.observation.device.type
    extra = -len(rows) % BF16_ROWS
    if not extra or not torch.is_autocast_enabled(device) or torch.get_autocast_dtype(device) != torch.bfloat16:
        return policy.act(rows, deterministic)
    pad = lambda t: torch.cat([t, t.new_zeros((extra, *t.shape[1:]))])
    out = policy.act(Rows(pad(rows.observation), pad(rows.neighbours), pad(rows.env_row), pad(rows.active),
                          rows.global_state), deterministic)
    return {k: v[:len(rows)] for k, v in out.items()}


def act_active(policy: nn.Module, rows: Rows, deterministic: bool = False) -> dict[str, torch.Tensor]:
    """`policy.act` on the active rows only; zeros in the others' places. A slot whose vehicle is not acting
    (not yet spawned, arrived, left the road) needs no action and none of its outputs is read (the buffer
    masks it), and late in an episode most slots are such: 60-70 % of them at 40 vehicles. The CTCE pool
    already reads only active rows, so every active row's outputs are those of the full pass."""
    index = rows.active.nonzero().squeeze(-1)
    if len(index) == len(rows):
        return act_rows(policy, rows, deterministic)
    out = act_rows(policy, rows.select(index), deterministic)
    return {k: v.new_zeros((len(rows), *v.shape[1:])).index_copy_(0, index, v) for k, v in out.items()}
